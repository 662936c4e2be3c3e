// Homography benchmark: corner error, accuracy/AUC thresholds and mean matching accuracy.
#include "traqpoint/eval/homography_benchmark.h"

#include <cmath>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "traqpoint/data/homography_gen.h"
#include "traqpoint/eval/pose_metrics.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/log.h"
#include "traqpoint/util/progress.h"

namespace traqpoint {
namespace fs = std::filesystem;

cv::Matx33d LoadHomography(const fs::path& path) {
  if (!fs::exists(path)) THROW_USER_ERROR("homography file not found: ", path.string());
  const std::string ext = path.extension().string();
  if (ext != ".xml" && ext != ".yml" && ext != ".yaml" && ext != ".json") {
    const Eigen::Matrix3d H = ReadHomographyFile(path);  // HPatches text (data layer)
    cv::Matx33d out;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) out(r, c) = H(r, c);
    return out;
  }
  cv::Mat H;
  try {
    cv::FileStorage fs(path.string(), cv::FileStorage::READ);
    for (auto it = fs.root().begin(); it != fs.root().end(); ++it) {
      if ((*it).isMap()) {
        (*it) >> H;
        if (!H.empty()) break;
      }
    }
  } catch (const cv::Exception& e) {
    THROW_USER_ERROR("cannot parse homography file ", path.string(), ": ", e.what());
  }
  if (H.rows != 3 || H.cols != 3)
    THROW_USER_ERROR("homography file ", path.string(), ": expected a 3x3 matrix");
  H.convertTo(H, CV_64F);
  return cv::Matx33d(H);
}

namespace {

fs::path FindImage(const fs::path& dir, int k) {
  for (const char* ext : {".ppm", ".png", ".jpg", ".jpeg", ".pgm"}) {
    const fs::path p = dir / (std::to_string(k) + ext);
    if (fs::exists(p)) return p;
  }
  return {};
}

bool IsSequence(const fs::path& dir) {
  return !FindImage(dir, 1).empty() && fs::exists(dir / "H_1_2");
}

}  // namespace

std::vector<HomographyPair> FindHPatchesPairs(const fs::path& root) {
  if (!fs::is_directory(root)) THROW_USER_ERROR("--hpatches must be a folder: ", root.string());
  std::vector<fs::path> seqs;
  if (IsSequence(root)) {
    seqs.push_back(root);
  } else {
    for (const auto& e : fs::directory_iterator(root))
      if (e.is_directory() && IsSequence(e.path())) seqs.push_back(e.path());
    std::sort(seqs.begin(), seqs.end());
  }
  std::vector<HomographyPair> pairs;
  for (const auto& s : seqs) {
    for (int k = 2; k <= 6; ++k) {
      const fs::path img = FindImage(s, k), h = s / ("H_1_" + std::to_string(k));
      if (img.empty() || !fs::exists(h)) continue;
      pairs.push_back({s.filename().string() + "/1-" + std::to_string(k), FindImage(s, 1), img,
                       LoadHomography(h)});
    }
  }
  if (pairs.empty())
    THROW_USER_ERROR("--hpatches ", root.string(),
                     ": no sequence folder with 1.ppm ... 6.ppm and H_1_2 ... H_1_6");
  return pairs;
}

bool HomographyBenchmarkOptions::Check() const {
  const bool single = !image0.empty() || !image1.empty() || !homography.empty();
  if (single == !hpatches.empty())
    THROW_USER_ERROR("give either --hpatches DIR or --image0, --image1 and --homography");
  if (single) {
    for (const auto& p : {image0, image1, homography})
      if (p.empty() || !fs::exists(p))
        THROW_USER_ERROR("--image0/--image1/--homography: not found: '", p.string(), "'");
  }
  if (methods.empty()) THROW_USER_ERROR("--methods is empty");
  if (max_keypoints <= 0) THROW_USER_ERROR("--max-keypoints must be > 0");
  if (resize < 0 || (resize > 0 && resize < 32)) THROW_USER_ERROR("--resize must be 0 or >= 32");
  if (out.empty()) THROW_USER_ERROR("--out is required");
  homography_options.Check();
  return true;
}

Json HomographyBenchmarkOptions::ToJson() const {
  auto abs = [](const fs::path& p) { return p.empty() ? "" : fs::absolute(p).string(); };
  Json j{{"benchmark", "homography"},
              {"hpatches", abs(hpatches)},
              {"image0", abs(image0)},
              {"image1", abs(image1)},
              {"homography", abs(homography)},
              {"matcher", matcher},
              {"min_probability", DefaultMinProbability()},
              {"max_keypoints", max_keypoints},
              {"resize", resize},
              {"ransac_threshold_px", homography_options.ransac_threshold_px},
              {"ransac_confidence", homography_options.confidence}};
  AddRefineConfig(refine, &j);
  return j;
}

Json RunHomographyBenchmark(const HomographyBenchmarkOptions& options) {
  options.Check();
  const Json config = options.ToJson();
  PrepareRunDir(options.out, config);
  std::vector<HomographyPair> pairs;
  if (!options.hpatches.empty()) {
    pairs = FindHPatchesPairs(options.hpatches);
  } else {
    pairs.push_back({options.image0.filename().string() + "-" + options.image1.filename().string(),
                     options.image0, options.image1, LoadHomography(options.homography)});
  }
  const std::vector<double> mma_thr = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10};
  std::map<std::string, MetricRow> rows;
  for (const auto& spec : options.methods) {
    const std::string name = MethodName(spec);
    Json method_config = config;
    method_config["method"] = spec;
    Json items;
    if (!LoadCachedResults(options.out, name, method_config, &items)) {
      ExtractorOptions eo;
      eo.max_keypoints = options.max_keypoints;
      options.refine.CopyDetectionOptionsTo(&eo);
      Method method = CreateMethod(spec, eo, options.matcher);
      items = Json::array();
      ProgressBar bar("homography " + name, int64_t(pairs.size()), "pairs");
      for (const auto& p : pairs) {
        cv::Mat im[2] = {cv::imread(p.image0.string(), cv::IMREAD_COLOR),
                         cv::imread(p.image1.string(), cv::IMREAD_COLOR)};
        cv::Matx33d S[2] = {cv::Matx33d::eye(), cv::Matx33d::eye()};
        for (int k = 0; k < 2; ++k) {
          if (im[k].empty())
            THROW_USER_ERROR("cannot read image ", (k ? p.image1 : p.image0).string());
          if (options.resize > 0) {
            const double f = double(options.resize) / std::max(im[k].cols, im[k].rows);
            const cv::Size sz(int(std::lround(im[k].cols * f)), int(std::lround(im[k].rows * f)));
            const double sx = double(sz.width) / im[k].cols, sy = double(sz.height) / im[k].rows;
            // Pixel centres at integers: x' = (x + 0.5) s - 0.5.
            S[k] = cv::Matx33d(sx, 0, 0.5 * sx - 0.5, 0, sy, 0.5 * sy - 0.5, 0, 0, 1);
            cv::resize(im[k], im[k], sz, 0, 0, cv::INTER_AREA);
          }
        }
        const cv::Matx33d H = S[1] * p.H * S[0].inv();
        const Features f0 = method.extractor->Extract(im[0]);
        Features f1 = method.extractor->Extract(im[1]);
        const Matches m = MatchAndRefine(method, f0, f1, im[0], im[1], options.refine);
        const MatchedPoints mp = GatherMatches(f0, f1, m);
        const HomographyEstimate est =
            EstimateHomography(mp.pts0, mp.pts1, options.homography_options);
        // Corner error in the original image-1 pixels, so that thresholds keep their meaning.
        HomographyEstimate est_orig = est;
        est_orig.H = S[1].inv() * est.H * S[0];
        const cv::Size size0(int(std::lround(im[0].cols / S[0](0, 0))),
                             int(std::lround(im[0].rows / S[0](1, 1))));
        const double ce = MeanCornerError(est_orig, p.H, size0);
        items.push_back({{"pair", p.name},
                         {"corner_error", std::isfinite(ce) ? Json(ce) : Json(nullptr)},
                         {"mma", MatchingAccuracy(mp.pts0, mp.pts1, H, mma_thr)},
                         {"num_keypoints", 0.5 * (f0.size() + f1.size())},
                         {"num_matches", int(mp.pts0.size())},
                         {"num_inliers", est.num_inliers}});
        bar.Tick();
      }
      bar.Finish();
      SaveCachedResults(options.out, name, method_config, items);
    } else {
      LogInfo("homography " + name + ": reusing cached results");
    }
    std::vector<double> errors, mma(mma_thr.size(), 0.0);
    double sum_ce = 0, matches = 0, kpts = 0;
    int n_ok = 0;
    for (const auto& it : items) {
      const bool ok = !it["corner_error"].is_null();
      errors.push_back(ok ? it["corner_error"].get<double>() : INFINITY);
      if (ok) {
        sum_ce += errors.back();
        ++n_ok;
      }
      for (size_t k = 0; k < mma.size(); ++k) mma[k] += it["mma"][k].get<double>();
      matches += it["num_matches"].get<int>();
      kpts += it["num_keypoints"].get<double>();
    }
    const double n = double(items.size());
    MetricRow row;
    row["mean_corner_error"] = n_ok ? sum_ce / n_ok : INFINITY;
    for (double t : {1.0, 3.0, 5.0}) {
      int c = 0;
      for (double e : errors) c += e <= t;
      row["acc@" + std::to_string(int(t)) + "px"] = 100.0 * c / n;
    }
    const auto auc = PoseAuc(errors, {3, 5, 10});
    row["auc@3px"] = 100 * auc[0];
    row["auc@5px"] = 100 * auc[1];
    row["auc@10px"] = 100 * auc[2];
    for (size_t k = 0; k < mma.size(); ++k)
      row["mma@" + std::to_string(int(mma_thr[k]))] = 100 * mma[k] / n;
    row["num_keypoints"] = kpts / n;
    row["num_matches"] = matches / n;
    row["num_pairs"] = n;
    rows[name] = row;
  }
  return WriteSummary(
      options.out, "Homography (" + std::to_string(pairs.size()) + " pairs)", rows,
      {"mean_corner_error", "acc@1px", "acc@3px", "acc@5px", "auc@3px", "auc@5px", "auc@10px",
       "mma@1", "mma@3", "mma@5", "mma@10", "num_keypoints", "num_matches", "num_pairs"});
}

}  // namespace traqpoint
