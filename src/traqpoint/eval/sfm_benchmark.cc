// SfM benchmark: extract, match pairs, COLMAP verification + mapper, model statistics.
#include "traqpoint/eval/sfm_benchmark.h"

#include <algorithm>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "traqpoint/util/check.h"
#include "traqpoint/util/log.h"
#include "traqpoint/util/progress.h"

namespace traqpoint {
namespace fs = std::filesystem;

std::vector<std::string> ListImages(const fs::path& dir) {
  if (!fs::is_directory(dir)) THROW_USER_ERROR("--images must be a folder: '", dir.string(), "'");
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) {
    std::string ext = e.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
    if (e.is_regular_file() &&
        (ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".ppm" || ext == ".bmp"))
      names.push_back(e.path().filename().string());
  }
  std::sort(names.begin(), names.end());
  if (names.empty()) THROW_USER_ERROR("--images ", dir.string(), ": no images");
  return names;
}

bool SfmBenchmarkOptions::Check() const {
  if (images.empty()) THROW_USER_ERROR("--images is required");
  if (!pairs.empty() && !fs::exists(pairs)) THROW_USER_ERROR("--pairs not found: ", pairs.string());
  if (methods.empty()) THROW_USER_ERROR("--methods is empty");
  if (max_keypoints <= 0) THROW_USER_ERROR("--max-keypoints must be > 0");
  if (max_images < 0 || max_images == 1) THROW_USER_ERROR("--max-images must be 0 or >= 2");
  if (min_matches < 0) THROW_USER_ERROR("--min-matches must be >= 0");
  if (out.empty()) THROW_USER_ERROR("--out is required");
  flow.Check();
  colmap.Check();
  return true;
}

Json SfmBenchmarkOptions::ToJson() const {
  Json j{{"benchmark", "sfm"},
         {"images", fs::absolute(images).string()},
         {"pairs", pairs.empty() ? "" : fs::absolute(pairs).string()},
         {"max_images", max_images},
         {"matcher", matcher},
         {"min_probability", DefaultMinProbability()},
         {"max_keypoints", max_keypoints},
         {"score_threshold", score_threshold},
         {"resize", resize},
         {"min_matches", min_matches},
         {"camera", {camera.fx, camera.fy, camera.cx, camera.cy}},
         {"colmap_max_num_trials", colmap.max_num_trials},
         {"colmap_min_inlier_ratio", colmap.min_inlier_ratio},
         {"colmap_init_min_num_inliers", colmap.init_min_num_inliers}};
  if (nms_radius != SfmBenchmarkOptions().nms_radius) j["nms_radius"] = nms_radius;
  AddFlowConfig(flow, &j);
  return j;
}

std::vector<std::pair<int, int>> SfmPairList(const std::vector<std::string>& names,
                                             const fs::path& pairs_file, int sequential) {
  std::map<std::string, int> index;
  for (size_t i = 0; i < names.size(); ++i) index[names[i]] = int(i);
  std::vector<std::pair<int, int>> pair_list;
  if (!pairs_file.empty()) {
    std::ifstream in(pairs_file);
    if (!in) THROW_USER_ERROR("cannot read pair list ", pairs_file.string());
    std::string line;
    int ln = 0;
    while (std::getline(in, line)) {
      ++ln;
      std::istringstream ss(line);
      std::string a, b;
      if (!(ss >> a) || a[0] == '#') continue;
      if (!(ss >> b) || !index.count(a) || !index.count(b))
        THROW_USER_ERROR(pairs_file.string(), ":", ln, ": expected two names of the images");
      if (a != b) pair_list.emplace_back(index[a], index[b]);
    }
  } else {
    const int n = int(names.size());
    for (int i = 0; i < n; ++i)
      for (int j = i + 1; j < n && (sequential <= 0 || j <= i + sequential); ++j)
        pair_list.emplace_back(i, j);
  }
  return pair_list;
}

SfmInputs ExtractAndMatchForSfm(const fs::path& image_dir, const std::vector<std::string>& names,
                                const std::vector<std::pair<int, int>>& pair_list,
                                Method& method, int min_matches, bool keep_descriptors) {
  SfmInputs out;
  std::vector<Features> feats;
  const std::string label = method.extractor->name();
  {
    ProgressBar bar("sfm extract " + label, int64_t(names.size()), "images");
    for (const auto& n : names) {
      const cv::Mat img = cv::imread((image_dir / n).string(), cv::IMREAD_COLOR);
      if (img.empty()) THROW_USER_ERROR("cannot read image ", (image_dir / n).string());
      feats.push_back(method.extractor->Extract(img));
      SfmImage im{n, img.size(), feats.back().keypoints, {}};
      if (keep_descriptors) im.descriptors = feats.back().descriptors;
      out.images.push_back(std::move(im));
      out.mean_keypoints += feats.back().size();
      bar.Tick();
    }
  }
  if (!names.empty()) out.mean_keypoints /= names.size();
  double nmatch = 0;
  {
    ProgressBar bar("sfm match " + label, int64_t(pair_list.size()), "pairs");
    for (const auto& [i, j] : pair_list) {
      const Matches m = MatchDescriptors(feats[i].descriptors, feats[j].descriptors,
                                         method.matcher);
      SfmPairMatches pm{i, j, {}};
      for (size_t k = 0; k < m.matches0.size(); ++k)
        if (m.matches0[k] >= 0) pm.matches.emplace_back(int(k), m.matches0[k]);
      if (int(pm.matches.size()) >= min_matches) {
        nmatch += pm.matches.size();
        out.pairs.push_back(std::move(pm));
      }
      bar.Tick();
    }
  }
  out.mean_matches = out.pairs.empty() ? 0.0 : nmatch / out.pairs.size();
  return out;
}

int PlaceKeypointsByFlow(const fs::path& image_dir, SfmInputs* in, const RefineOptions& options) {
  options.Check();
  if (options.flow_window <= 0) return 0;
  const int n = int(in->images.size());
  // source[j][k] = (i, keypoint of i) for keypoint k of image j: its match in the latest
  // earlier image.
  std::vector<std::vector<std::pair<int, int>>> source(static_cast<size_t>(n));
  for (int j = 0; j < n; ++j)
    source[size_t(j)].assign(size_t(in->images[size_t(j)].keypoints.rows), {-1, -1});
  for (const auto& p : in->pairs)
    for (const auto& [k0, k1] : p.matches) {
      const bool forward = p.image0 < p.image1;
      const int i = forward ? p.image0 : p.image1, j = forward ? p.image1 : p.image0;
      const int ki = forward ? k0 : k1, kj = forward ? k1 : k0;
      auto& s = source[size_t(j)][size_t(kj)];
      if (s.first < i) s = {i, ki};
    }
  const auto read = [&](int i) {
    const fs::path path = image_dir / in->images[size_t(i)].name;
    cv::Mat img = cv::imread(path.string(), cv::IMREAD_GRAYSCALE);
    if (img.empty()) THROW_USER_ERROR("cannot read image ", path.string());
    return img;
  };
  int moved = 0;
  ProgressBar bar("sfm flow placement", int64_t(n), "images");
  // last_use[i]: the last image placed from image i (-1: none), so its grey copy is dropped then.
  std::vector<int> last_use(size_t(n), -1);
  for (int j = 0; j < n; ++j)
    for (const auto& s : source[size_t(j)])
      if (s.first >= 0) last_use[size_t(s.first)] = j;
  std::map<int, cv::Mat> cache;  // the grey images still needed as sources
  for (int j = 0; j < n; ++j) {
    SfmImage& im = in->images[size_t(j)];
    std::map<int, std::vector<std::pair<int, int>>> by_source;  // i -> (keypoint of i, of j)
    for (int k = 0; k < im.keypoints.rows; ++k) {
      const auto [i, ki] = source[size_t(j)][size_t(k)];
      if (i >= 0) by_source[i].emplace_back(ki, k);
    }
    if (!by_source.empty()) {
      const cv::Mat img_j = read(j);
      Features fj;
      fj.keypoints = im.keypoints;
      fj.image_size = img_j.size();
      for (const auto& [i, links] : by_source) {
        if (!cache.count(i)) cache[i] = read(i);
        Features fi;
        fi.keypoints = in->images[size_t(i)].keypoints;
        fi.image_size = cache[i].size();
        Matches m;
        m.matches0.assign(size_t(fi.keypoints.rows), -1);
        for (const auto& [ki, kj] : links) m.matches0[size_t(ki)] = kj;
        m.scores0.assign(m.matches0.size(), 1.0f);
        const cv::Mat placed = RefineMatchesByFlow(cache[i], img_j, fi, fj, m, options);
        for (const auto& [ki, kj] : links)
          moved += placed.at<float>(kj, 0) != fj.keypoints.at<float>(kj, 0) ||
                   placed.at<float>(kj, 1) != fj.keypoints.at<float>(kj, 1);
        fj.keypoints = placed;
      }
      im.keypoints = fj.keypoints;
      if (last_use[size_t(j)] > j) cache[j] = img_j;  // read once, a source later
    }
    // Drop the sources no later image uses.
    for (auto it = cache.begin(); it != cache.end();)
      it = last_use[size_t(it->first)] > j ? std::next(it) : cache.erase(it);
    bar.Tick();
  }
  bar.Finish();
  return moved;
}

Json RunSfmBenchmark(const SfmBenchmarkOptions& options) {
  options.Check();
  const Json config = options.ToJson();
  PrepareRunDir(options.out, config);
  std::vector<std::string> names = ListImages(options.images);
  if (options.max_images > 0 && int(names.size()) > options.max_images)
    names.resize(options.max_images);
  const std::vector<std::pair<int, int>> pair_list = SfmPairList(names, options.pairs);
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
      eo.resize = options.resize;
      eo.nms_radius = options.nms_radius;
      Method method = CreateMethod(spec, eo, options.matcher);
      SfmInputs in = ExtractAndMatchForSfm(options.images, names, pair_list, method,
                                           options.min_matches, /*keep_descriptors=*/false);
      const int placed = PlaceKeypointsByFlow(options.images, &in, options.flow);
      const auto& images = in.images;
      const auto& pairs = in.pairs;
      LogInfo("sfm " + name + ": running colmap on " + std::to_string(pairs.size()) + " pairs");
      const SfmStats s = RunColmapSfm(options.out / name, options.images, images, pairs,
                                      options.camera, options.colmap);
      res = {{"registered_images", s.registered_images},
             {"num_images", s.num_images},
             {"num_points", s.num_points},
             {"mean_track_length", s.mean_track_length},
             {"mean_reproj_error", s.mean_reprojection_error},
             {"num_observations", s.num_observations},
             {"num_models", s.num_models},
             {"num_keypoints", in.mean_keypoints},
             {"num_matches", in.mean_matches},
             {"num_pairs", int(pairs.size())}};
      if (options.flow.flow_window > 0) res["flow_placed_keypoints"] = placed;
      SaveCachedResults(options.out, name, method_config, res);
    } else {
      LogInfo("sfm " + name + ": reusing cached results");
    }
    MetricRow row;
    for (auto it = res.begin(); it != res.end(); ++it) row[it.key()] = it.value().get<double>();
    rows[name] = row;
  }
  return WriteSummary(
      options.out, "SfM (COLMAP, " + std::to_string(names.size()) + " images)", rows,
      {"registered_images", "num_images", "num_points", "mean_track_length", "mean_reproj_error",
       "num_observations", "num_keypoints", "num_matches", "num_pairs"});
}

}  // namespace traqpoint
