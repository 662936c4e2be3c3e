// Relative-pose benchmark: extract, match, essential matrix, AUC per method.
#include "traqpoint/eval/pose_benchmark.h"

#include <Eigen/LU>
#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "traqpoint/data/frames.h"
#include "traqpoint/data/readers.h"
#include "traqpoint/eval/keypoint_metrics.h"
#include "traqpoint/data/sequences.h"
#include "traqpoint/geometry/camera.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/log.h"
#include "traqpoint/util/progress.h"

namespace traqpoint {
namespace fs = std::filesystem;

ResizeRule ResizeRule::Parse(const std::string& text) {
  ResizeRule r;
  if (text.empty() || text == "none" || text == "0") return r;
  const auto x = text.find('x');
  try {
    if (x != std::string::npos) {
      r.width = std::stoi(text.substr(0, x));
      r.height = std::stoi(text.substr(x + 1));
      if (r.width < 32 || r.height < 32) throw std::invalid_argument("small");
    } else {
      r.long_side = std::stoi(text);
      if (r.long_side < 32) throw std::invalid_argument("small");
    }
  } catch (const std::exception&) {
    THROW_USER_ERROR("--resize '", text, "': expected WxH (e.g. 640x480), a long side (e.g. ",
                     "1600) or none; sizes >= 32");
  }
  return r;
}

std::string ResizeRule::ToString() const {
  if (width > 0) return std::to_string(width) + "x" + std::to_string(height);
  if (long_side > 0) return std::to_string(long_side);
  return "none";
}

cv::Size ResizeRule::Apply(const cv::Size& s) const {
  if (width > 0) return {width, height};
  if (long_side > 0) {
    const double f = double(long_side) / std::max(s.width, s.height);
    return {int(std::lround(s.width * f)), int(std::lround(s.height * f))};
  }
  return s;
}

bool PoseBenchmarkOptions::Check() const {
  if (layout != "text" && layout != "scannet1500" && layout != "megadepth1500" &&
      layout != "scenes")
    THROW_USER_ERROR("--layout '", layout,
                     "': expected text, scannet1500, megadepth1500 or scenes");
  if (dataset != "scannet" && dataset != "megadepth")
    THROW_USER_ERROR("--dataset '", dataset, "': expected scannet or megadepth");
  if (layout != "scenes") {
    if (pairs.empty()) THROW_USER_ERROR("--pairs is required");
    if (!fs::exists(pairs)) THROW_USER_ERROR("--pairs not found: ", pairs.string());
  } else if (pairs_per_scene <= 0) {
    THROW_USER_ERROR("--pairs-per-scene must be > 0, got ", pairs_per_scene);
  }
  if (images.empty() || !fs::is_directory(images))
    THROW_USER_ERROR("--images must be a folder: '", images.string(), "'");
  if (layout == "scannet1500" && !fs::exists(intrinsics))
    THROW_USER_ERROR("--intrinsics (intrinsics.npz) not found: '", intrinsics.string(), "'");
  if (methods.empty()) THROW_USER_ERROR("--methods is empty");
  if (max_keypoints <= 0) THROW_USER_ERROR("--max-keypoints must be > 0");
  if (out.empty()) THROW_USER_ERROR("--out is required");
  ResizeRule::Parse(resize);
  pose.Check();
  return true;
}

Json PoseBenchmarkOptions::ToJson() const {
  const bool md = dataset == "megadepth";
  Json j{
      {"benchmark", "pose"},
      {"layout", layout},
      {"pairs", layout == "scenes" ? Json(Json{{"per_scene", pairs_per_scene},
                                                {"min_overlap", pair_min_overlap},
                                                {"max_overlap", pair_max_overlap},
                                                {"seed", pair_seed}})
                                   : Json(fs::absolute(pairs).string())},
      {"images", fs::absolute(images).string()},
      {"dataset", dataset},
      {"resize", ResizeRule::Parse(resize.empty() ? (md ? "1600" : "640x480") : resize).ToString()},
      {"score_threshold", score_threshold >= 0 ? score_threshold : (md ? 0.2f : 0.0f)},
      {"matcher", matcher},
      {"min_probability", DefaultMinProbability()},
      {"max_keypoints", max_keypoints},
      {"max_pairs", max_pairs},
      {"ransac_threshold_px", pose.ransac_threshold_px},
      {"ransac_confidence", pose.confidence}};
  AddRefineConfig(refine, &j);
  return j;
}

namespace {

// Pairs of generated (or any frames.json) scenes, from the stage-1 pair index.
std::vector<PosePair> ScenePairs(const PoseBenchmarkOptions& o) {
  DatasetOptions data;
  data.type = "scenes";
  data.root = o.images;
  SequenceOptions seq;
  seq.pair_min_overlap = o.pair_min_overlap;
  seq.pair_max_overlap = o.pair_max_overlap;
  seq.max_pairs_per_scene = o.pairs_per_scene;
  seq.seed = o.pair_seed;
  const TrainingIndex index = BuildTrainingIndex(data, seq);
  std::vector<PosePair> pairs;
  for (const PairEntry& e : index.pairs) {
    const FrameList& scene = index.scenes[e.scene];
    const FrameRecord& f0 = scene.frames[e.frame0];
    const FrameRecord& f1 = scene.frames[e.frame1];
    PosePair p;
    p.image0 = f0.image, p.image1 = f1.image;
    p.depth0 = f0.depth, p.depth1 = f1.depth;
    p.K0 = f0.K, p.K1 = f1.K;
    p.T_0to1 = f1.cam_from_world * f0.cam_from_world.inverse();
    p.overlap = e.overlap;
    pairs.push_back(p);
  }
  return pairs;
}

std::vector<PosePair> LoadPairs(const PoseBenchmarkOptions& o) {
  std::vector<PosePair> pairs;
  if (o.layout == "text") {
    pairs = ReadPairsWithGt(o.pairs, o.images);
  } else if (o.layout == "scannet1500") {
    pairs = ReadScanNet1500(o.images, o.pairs, o.intrinsics);
  } else if (o.layout == "scenes") {
    pairs = ScenePairs(o);
  } else {
    std::vector<fs::path> files;
    if (fs::is_directory(o.pairs)) {
      for (const auto& e : fs::directory_iterator(o.pairs))
        if (e.path().extension() == ".npz") files.push_back(e.path());
      std::sort(files.begin(), files.end());
    } else {
      files.push_back(o.pairs);
    }
    for (const auto& f : files) {
      auto scene = ReadMegaDepthSceneInfo(f, o.images, o.images);
      pairs.insert(pairs.end(), scene.pairs.begin(), scene.pairs.end());
    }
  }
  for (const auto& p : pairs)
    if (p.rot0 != 0 || p.rot1 != 0)
      THROW_USER_ERROR("--pairs ", o.pairs.string(), ": pair ", p.image0.filename().string(),
                       " has a non-zero rotation flag, which is not supported");
  if (o.max_pairs > 0 && int(pairs.size()) > o.max_pairs) pairs.resize(o.max_pairs);
  if (pairs.empty()) THROW_USER_ERROR("--pairs ", o.pairs.string(), ": no pairs");
  return pairs;
}

// Loads and resizes an image; returns the intrinsics of the resized image.
cv::Mat LoadResized(const fs::path& path, const ResizeRule& rule, const Eigen::Matrix3d& K,
                    cv::Matx33d* K_out) {
  cv::Mat img = cv::imread(path.string(), cv::IMREAD_COLOR);
  if (img.empty()) THROW_USER_ERROR("cannot read image ", path.string());
  const cv::Size size = rule.Apply(img.size());
  Camera cam = Camera::FromK(K, img.cols, img.rows);
  if (size != img.size()) {
    cv::resize(img, img, size, 0, 0, cv::INTER_AREA);
    cam = cam.Resized(size.width, size.height);
  }
  const Eigen::Matrix3d k = cam.K();
  *K_out = cv::Matx33d(k(0, 0), k(0, 1), k(0, 2), k(1, 0), k(1, 1), k(1, 2), 0, 0, 1);
  return img;
}

}  // namespace

Json RunPoseBenchmark(const PoseBenchmarkOptions& options) {
  options.Check();
  const Json config = options.ToJson();
  PrepareRunDir(options.out, config);
  const auto pairs = LoadPairs(options);
  const ResizeRule rule = ResizeRule::Parse(config["resize"].get<std::string>());
  std::map<std::string, MetricRow> rows;
  for (const auto& spec : options.methods) {
    const std::string name = MethodName(spec);
    Json method_config = config;
    method_config["method"] = spec;
    method_config["gt_keypoint_metrics"] = 1;  // results cached before them are recomputed
    Json items;
    if (!LoadCachedResults(options.out, name, method_config, &items)) {
      ExtractorOptions eo;
      eo.max_keypoints = options.max_keypoints;
      options.refine.CopyDetectionOptionsTo(&eo);
      eo.score_threshold = config["score_threshold"].get<float>();
      Method method = CreateMethod(spec, eo, options.matcher);
      items = Json::array();
      ProgressBar bar("pose " + name, int64_t(pairs.size()), "pairs");
      for (const auto& p : pairs) {
        cv::Matx33d K0, K1;
        const cv::Mat im0 = LoadResized(p.image0, rule, p.K0, &K0);
        const cv::Mat im1 = LoadResized(p.image1, rule, p.K1, &K1);
        const Features f0 = method.extractor->Extract(im0);
        Features f1 = method.extractor->Extract(im1);
        const Matches m = MatchAndRefine(method, f0, f1, im0, im1, options.refine);
        const MatchedPoints mp = GatherMatches(f0, f1, m);
        const RelativePoseEstimate est =
            EstimateRelativePose(mp.pts0, mp.pts1, K0, K1, options.pose);
        const Eigen::Matrix4d& T = p.T_0to1;
        const cv::Matx33d R_gt(T(0, 0), T(0, 1), T(0, 2), T(1, 0), T(1, 1), T(1, 2), T(2, 0),
                               T(2, 1), T(2, 2));
        const cv::Vec3d t_gt(T(0, 3), T(1, 3), T(2, 3));
        const double err = RelativePoseErrorDeg(est, R_gt, t_gt);
        Json gt = Json::object();
        if (!p.depth0.empty() && !p.depth1.empty()) {
          // Detector and matcher against the true geometry (keypoint_metrics.h).
          const DepthView v0{LoadDepthMap(p.depth0), im0.size(),
                             Eigen::Map<const Eigen::Matrix3d>(K0.val).transpose()};
          const DepthView v1{LoadDepthMap(p.depth1), im1.size(),
                             Eigen::Map<const Eigen::Matrix3d>(K1.val).transpose()};
          const KeypointGtMetrics km = ComputeKeypointGtMetrics(f0, f1, m, v0, v1, T);
          auto opt = [](double v) { return v >= 0 ? Json(v) : Json(nullptr); };
          gt = {{"repeatability", opt(km.repeatability)},
                {"localization_error_px", opt(km.localization_error)},
                {"match_precision", opt(km.match_precision)}};
        }
        items.push_back({{"image0", p.image0.filename().string()},
                         {"image1", p.image1.filename().string()},
                         {"error_deg", std::isfinite(err) ? Json(err) : Json(nullptr)},
                         {"rotation_error_deg",
                          est.success ? Json(RotationErrorDeg(est.R, R_gt)) : Json(nullptr)},
                         {"translation_error_deg",
                          est.success ? Json(TranslationErrorDeg(est.t, t_gt)) : Json(nullptr)},
                         {"num_keypoints", 0.5 * (f0.size() + f1.size())},
                         {"num_matches", int(mp.pts0.size())},
                         {"num_inliers", est.num_inliers}});
        items.back().update(gt);
        bar.Tick();
      }
      bar.Finish();
      SaveCachedResults(options.out, name, method_config, items);
    } else {
      LogInfo("pose " + name + ": reusing cached results in " + options.out.string());
    }
    std::vector<double> errors;
    double matches = 0, inlier_ratio = 0, kpts = 0;
    int failures = 0;
    for (const auto& it : items) {
      const bool ok = !it["error_deg"].is_null();
      errors.push_back(ok ? it["error_deg"].get<double>() : INFINITY);
      failures += !ok;
      const int nm = it["num_matches"].get<int>();
      matches += nm;
      inlier_ratio += nm > 0 ? double(it["num_inliers"].get<int>()) / nm : 0.0;
      kpts += it["num_keypoints"].get<double>();
    }
    const auto auc = PoseAuc(errors, {5, 10, 20});
    const double n = double(items.size());
    // Means over the pairs where the ground-truth metric is defined (pairs with depth).
    MetricRow gt_means;
    for (const char* k : {"repeatability", "localization_error_px", "match_precision"}) {
      double sum = 0;
      int count = 0;
      for (const auto& it : items)
        if (it.contains(k) && it[k].is_number()) sum += it[k].get<double>(), ++count;
      if (count > 0) gt_means[k] = (std::string(k) == "localization_error_px" ? 1 : 100) * sum / count;
    }
    rows[name] = {{"auc@5", 100 * auc[0]},      {"auc@10", 100 * auc[1]},
                  {"auc@20", 100 * auc[2]},     {"num_keypoints", kpts / n},
                  {"num_matches", matches / n}, {"inlier_ratio", inlier_ratio / n},
                  {"failures", failures},       {"num_pairs", n}};
    rows[name].insert(gt_means.begin(), gt_means.end());
  }
  std::vector<std::string> keys{"auc@5",       "auc@10",       "auc@20",  "num_keypoints",
                                "num_matches", "inlier_ratio", "failures", "num_pairs"};
  bool with_depth = false;
  for (const auto& [name, row] : rows) with_depth = with_depth || row.count("repeatability");
  if (with_depth)
    for (const char* k : {"repeatability", "localization_error_px", "match_precision"})
      keys.push_back(k);
  return WriteSummary(
      options.out,
      "Relative pose (" + options.dataset + ", " + std::to_string(pairs.size()) + " pairs)", rows,
      keys);
}

}  // namespace traqpoint
