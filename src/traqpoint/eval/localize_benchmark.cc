// Localisation benchmark: COLMAP model from database images, 2D-3D matches, PnP RANSAC,
// similarity alignment of the model to the GT frame, pose-threshold accuracy.
#include "traqpoint/eval/localize_benchmark.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "traqpoint/eval/pose_metrics.h"
#include "traqpoint/eval/vo_benchmark.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/log.h"
#include "traqpoint/util/progress.h"
#include "traqpoint/util/timer.h"

namespace traqpoint {
namespace fs = std::filesystem;

Similarity3 AlignSimilarity(const std::vector<cv::Vec3d>& a, const std::vector<cv::Vec3d>& b) {
  THROW_CHECK_EQ(a.size(), b.size());
  THROW_CHECK_GE(a.size(), size_t(3), "similarity alignment needs >= 3 points");
  Eigen::Matrix3Xd A(3, a.size()), B(3, b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    A.col(i) << a[i][0], a[i][1], a[i][2];
    B.col(i) << b[i][0], b[i][1], b[i][2];
  }
  const Eigen::Matrix4d T = Eigen::umeyama(A, B, true);
  Similarity3 s;
  const Eigen::Matrix3d sR = T.block<3, 3>(0, 0);
  s.s = std::cbrt(sR.determinant());
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) s.R(r, c) = sR(r, c) / s.s;
    s.t[r] = T(r, 3);
  }
  return s;
}

bool LocalizeBenchmarkOptions::Check() const {
  if (query_every < 2) THROW_USER_ERROR("--query-every must be >= 2");
  if (methods.empty()) THROW_USER_ERROR("--methods is empty");
  if (max_keypoints <= 0) THROW_USER_ERROR("--max-keypoints must be > 0");
  if (!(pnp_threshold_px > 0)) THROW_USER_ERROR("--pnp-px must be > 0");
  if (min_inliers < 4) THROW_USER_ERROR("--min-inliers must be >= 4");
  if (out.empty()) THROW_USER_ERROR("--out is required");
  colmap.Check();
  return true;
}

Json LocalizeBenchmarkOptions::ToJson() const {
  auto abs = [](const fs::path& p) { return p.empty() ? "" : fs::absolute(p).string(); };
  Json j{{"benchmark", "localize"},
         {"layout", layout},
         {"images", abs(images)},
         {"poses", abs(poses)},
         {"calib", abs(calib)},
         {"frames", abs(frames)},
         {"tum_root", abs(tum_root)},
         {"intrinsics", {fx, fy, cx, cy}},
         {"query_every", query_every},
         {"max_frames", max_frames},
         {"db_window", db_window},
         {"matcher", matcher},
         {"min_probability", DefaultMinProbability()},
         {"max_keypoints", max_keypoints},
         {"score_threshold", score_threshold},
         {"pnp_threshold_px", pnp_threshold_px},
         {"min_inliers", min_inliers},
         {"colmap_init_min_num_inliers", colmap.init_min_num_inliers}};
  if (nms_radius != LocalizeBenchmarkOptions().nms_radius) j["nms_radius"] = nms_radius;
  return j;
}

namespace {

// images.txt of a COLMAP text model: per image name, the 3D point id of each 2D point (-1).
std::map<std::string, std::vector<int64_t>> ReadPoint3dIds(const fs::path& images_txt) {
  std::ifstream in(images_txt);
  if (!in) THROW_USER_ERROR("cannot read ", images_txt.string());
  std::map<std::string, std::vector<int64_t>> out;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream h(line);
    int64_t id, cam;
    double q[4], t[3];
    std::string name;
    if (!(h >> id >> q[0] >> q[1] >> q[2] >> q[3] >> t[0] >> t[1] >> t[2] >> cam >> name)) continue;
    std::string pts;
    std::getline(in, pts);
    std::istringstream p(pts);
    double x, y;
    int64_t pid;
    std::vector<int64_t> ids;
    while (p >> x >> y >> pid) ids.push_back(pid);
    out[name] = ids;
  }
  return out;
}

// points3D.txt: id -> xyz.
std::map<int64_t, cv::Vec3d> ReadPoints3d(const fs::path& points_txt) {
  std::ifstream in(points_txt);
  if (!in) THROW_USER_ERROR("cannot read ", points_txt.string());
  std::map<int64_t, cv::Vec3d> out;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream s(line);
    int64_t id;
    cv::Vec3d X;
    if (s >> id >> X[0] >> X[1] >> X[2]) out[id] = X;
  }
  return out;
}

// images.txt camera centres (world) per image name.
std::map<std::string, cv::Vec3d> ReadCentres(const fs::path& images_txt) {
  std::ifstream in(images_txt);
  std::map<std::string, cv::Vec3d> out;
  std::string line;
  bool header = true;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    if (header) {
      std::istringstream h(line);
      int64_t id, cam;
      double qw, qx, qy, qz, tx, ty, tz;
      std::string name;
      if (h >> id >> qw >> qx >> qy >> qz >> tx >> ty >> tz >> cam >> name) {
        const Eigen::Matrix3d R =
            Eigen::Quaterniond(qw, qx, qy, qz).normalized().toRotationMatrix();
        const Eigen::Vector3d c = -R.transpose() * Eigen::Vector3d(tx, ty, tz);
        out[name] = cv::Vec3d(c.x(), c.y(), c.z());
      }
    }
    header = !header;
  }
  return out;
}

double MedianOrNan(std::vector<double> v) { return v.empty() ? NAN : Median(std::move(v)); }

}  // namespace

Json RunLocalizeBenchmark(const LocalizeBenchmarkOptions& options) {
  options.Check();
  const Json config = options.ToJson();
  PrepareRunDir(options.out, config);
  VoBenchmarkOptions seq_opts;
  seq_opts.layout = options.layout;
  seq_opts.images = options.images;
  seq_opts.poses = options.poses;
  seq_opts.calib = options.calib;
  seq_opts.frames = options.frames;
  seq_opts.tum_root = options.tum_root;
  seq_opts.fx = options.fx;
  seq_opts.fy = options.fy;
  seq_opts.cx = options.cx;
  seq_opts.cy = options.cy;
  seq_opts.max_frames = options.max_frames;
  const FrameList seq = LoadVoSequence(seq_opts);
  const std::vector<CameraToWorld> gt = CameraToWorldPoses(seq);
  std::vector<int> db_idx, query_idx;
  for (int i = 0; i < int(seq.frames.size()); ++i)
    (i % options.query_every == 1 ? query_idx : db_idx).push_back(i);
  if (db_idx.size() < 3 || query_idx.empty())
    THROW_USER_ERROR("localize: need >= 3 database frames and >= 1 query");
  // Database images are referenced by their path relative to a common folder.
  const fs::path image_dir = seq.frames[0].image.parent_path();
  std::map<std::string, MetricRow> rows;
  for (const auto& spec : options.methods) {
    const std::string name = MethodName(spec);
    Json method_config = config;
    method_config["method"] = spec;
    Json res;
    if (!LoadCachedResults(options.out, name, method_config, &res)) {
      ExtractorOptions eo;
      eo.max_keypoints = options.max_keypoints;
      eo.score_threshold = options.score_threshold;
      eo.nms_radius = options.nms_radius;
      Method method = CreateMethod(spec, eo, options.matcher);
      std::vector<Features> feats(seq.frames.size());
      {
        ProgressBar bar("localize extract " + name, int64_t(seq.frames.size()), "images");
        for (size_t i = 0; i < seq.frames.size(); ++i) {
          const cv::Mat img = cv::imread(seq.frames[i].image.string(), cv::IMREAD_COLOR);
          if (img.empty()) THROW_USER_ERROR("cannot read image ", seq.frames[i].image.string());
          feats[i] = method.extractor->Extract(img);
          bar.Tick();
        }
      }
      // Database model.
      std::vector<SfmImage> images;
      for (int i : db_idx)
        images.push_back({fs::relative(seq.frames[i].image, image_dir).string(),
                          feats[i].image_size, feats[i].keypoints});
      std::vector<SfmPairMatches> pairs;
      for (int a = 0; a < int(db_idx.size()); ++a)
        for (int b = a + 1; b < int(db_idx.size()); ++b) {
          if (options.db_window > 0 && b - a > options.db_window) continue;
          const Matches m = MatchDescriptors(feats[db_idx[a]].descriptors,
                                             feats[db_idx[b]].descriptors, method.matcher);
          SfmPairMatches pm{a, b, {}};
          for (size_t k = 0; k < m.matches0.size(); ++k)
            if (m.matches0[k] >= 0) pm.matches.emplace_back(int(k), m.matches0[k]);
          if (pm.matches.size() >= 15) pairs.push_back(std::move(pm));
        }
      const Eigen::Matrix3d& K0 = seq.frames[0].K;
      ColmapCameraOptions cam{K0(0, 0), K0(1, 1), K0(0, 2), K0(1, 2)};
      const fs::path work = options.out / name;
      const SfmStats stats = RunColmapSfm(work, image_dir, images, pairs, cam, options.colmap);
      // The largest model as text (model_converter), for the 2D-3D lookup.
      fs::path best_model;
      size_t best_n = 0;
      for (const auto& e : fs::directory_iterator(work / "sparse")) {
        if (!e.is_directory()) continue;
        const fs::path txt = work / "text" / e.path().filename();
        fs::create_directories(txt);
        const std::string cmd = "QT_QPA_PLATFORM=offscreen '" + options.colmap.executable +
                                "' model_converter --input_path '" + e.path().string() +
                                "' --output_path '" + txt.string() + "' --output_type TXT > '" +
                                (work / "logs" / "model_converter.log").string() + "' 2>&1";
        if (std::system(cmd.c_str()) != 0)
          THROW_USER_ERROR("colmap model_converter failed; log kept in ",
                           (work / "logs" / "model_converter.log").string());
        const size_t n = ReadCentres(txt / "images.txt").size();
        if (n > best_n) {
          best_n = n;
          best_model = txt;
        }
      }
      if (best_model.empty() || best_n < 3)
        THROW_USER_ERROR("localize ", name, ": the database model registered fewer than 3 ",
                         "images; logs in ", (work / "logs").string());
      const auto point_ids = ReadPoint3dIds(best_model / "images.txt");
      const auto points = ReadPoints3d(best_model / "points3D.txt");
      const auto centres = ReadCentres(best_model / "images.txt");
      // Align the model to the GT frame with the registered database cameras' centres.
      std::vector<cv::Vec3d> model_c, gt_c;
      for (size_t k = 0; k < db_idx.size(); ++k) {
        const auto it = centres.find(images[k].name);
        if (it == centres.end()) continue;
        model_c.push_back(it->second);
        gt_c.push_back(gt[db_idx[k]].c);
      }
      const Similarity3 sim = AlignSimilarity(model_c, gt_c);
      Json queries = Json::array();
      const cv::Matx33d K(K0(0, 0), 0, K0(0, 2), 0, K0(1, 1), K0(1, 2), 0, 0, 1);
      for (int q : query_idx) {
        // 2D-3D: the first 3D point found for each query keypoint over the database images.
        std::vector<int64_t> p3d(feats[q].size(), -1);
        for (size_t k = 0; k < db_idx.size(); ++k) {
          const auto it = point_ids.find(images[k].name);
          if (it == point_ids.end()) continue;
          const Matches m =
              MatchDescriptors(feats[q].descriptors, feats[db_idx[k]].descriptors, method.matcher);
          for (size_t i = 0; i < m.matches0.size(); ++i) {
            const int j = m.matches0[i];
            if (j >= 0 && j < int(it->second.size()) && it->second[j] >= 0 && p3d[i] < 0)
              p3d[i] = it->second[j];
          }
        }
        std::vector<cv::Point3d> obj;
        std::vector<cv::Point2d> img;
        for (size_t i = 0; i < p3d.size(); ++i) {
          if (p3d[i] < 0 || !points.count(p3d[i])) continue;
          const cv::Vec3d X = points.at(p3d[i]);
          obj.emplace_back(X[0], X[1], X[2]);
          img.emplace_back(feats[q].keypoints.at<float>(int(i), 0),
                           feats[q].keypoints.at<float>(int(i), 1));
        }
        Json item = {{"frame", seq.frames[q].name}, {"num_2d3d", int(obj.size())}};
        bool ok = false;
        if (obj.size() >= 6) {
          cv::Mat rvec, tvec, inliers;
          ok = cv::solvePnPRansac(obj, img, K, cv::noArray(), rvec, tvec, false, 10000,
                                  float(options.pnp_threshold_px), 0.9999, inliers,
                                  cv::SOLVEPNP_EPNP);
          const int ni = inliers.rows;
          ok = ok && ni >= options.min_inliers;
          item["num_inliers"] = ni;
          if (ok) {
            cv::Matx33d R;
            cv::Rodrigues(rvec, R);
            const cv::Vec3d t(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2));
            // Model camera-to-world, then into the GT frame.
            const cv::Matx33d R_wc_model = R.t();
            const cv::Vec3d c_model = -(R.t() * t);
            const cv::Vec3d c = sim.Apply(c_model);
            const cv::Matx33d R_wc = sim.R * R_wc_model;
            item["t_err"] = cv::norm(c - gt[q].c);
            item["r_err"] = RotationErrorDeg(R_wc, gt[q].R);
          }
        }
        item["localized"] = ok;
        queries.push_back(item);
      }
      res = {{"queries", queries},
             {"registered_db", stats.registered_images},
             {"num_db", int(db_idx.size())},
             {"model_points", int(points.size())}};
      SaveCachedResults(options.out, name, method_config, res);
    }
    const Json& qs = res["queries"];
    int loc = 0, a1 = 0, a2 = 0, a3 = 0;
    double inl = 0;
    std::vector<double> te, re;
    for (const auto& q : qs) {
      if (!q["localized"].get<bool>()) continue;
      ++loc;
      const double t = q["t_err"].get<double>(), r = q["r_err"].get<double>();
      te.push_back(t);
      re.push_back(r);
      a1 += t <= 0.25 && r <= 2;
      a2 += t <= 0.5 && r <= 5;
      a3 += t <= 1.0 && r <= 10;
      inl += q["num_inliers"].get<int>();
    }
    const double n = double(qs.size());
    rows[name] = MetricRow{{"localized", 100.0 * loc / n},
                           {"acc@0.25m,2deg", 100.0 * a1 / n},
                           {"acc@0.5m,5deg", 100.0 * a2 / n},
                           {"acc@1m,10deg", 100.0 * a3 / n},
                           {"median_t_err", MedianOrNan(te)},
                           {"median_r_err", MedianOrNan(re)},
                           {"mean_inliers", loc ? inl / loc : 0.0},
                           {"registered_db", res["registered_db"].get<double>()},
                           {"num_queries", n}};
  }
  return WriteSummary(
      options.out, "Localisation (PnP against a COLMAP model)", rows,
      {"localized", "acc@0.25m,2deg", "acc@0.5m,5deg", "acc@1m,10deg", "median_t_err",
       "median_r_err", "mean_inliers", "registered_db", "num_queries"});
}

}  // namespace traqpoint
