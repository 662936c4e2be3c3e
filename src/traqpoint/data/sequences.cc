// Dataset loading into scenes, overlap matrices, star-shaped sequences, pairs, and the JSON
// training index.
#include "traqpoint/data/sequences.h"

#include <algorithm>
#include <atomic>
#include <map>
#include <mutex>
#include <numeric>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <set>

#include "traqpoint/data/readers.h"
#include "traqpoint/data/text_table.h"
#include "traqpoint/geometry/camera.h"
#include "traqpoint/geometry/projection.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"
#include "traqpoint/util/log.h"
#include "traqpoint/util/progress.h"

namespace traqpoint {
namespace fs = std::filesystem;
namespace {

const std::vector<std::string> kTypes = {"scenes", "megadepth", "scannet", "kitti", "tum",
                                         "colmap"};

cv::Size ImageSizeOf(const fs::path& p) {
  const cv::Mat m = cv::imread(p.string(), cv::IMREAD_UNCHANGED);
  if (m.empty()) THROW_USER_ERROR(p.string(), ": cannot decode image");
  return m.size();
}

// ScanNet export layout: ROOT/<scene>/{color/<id>.jpg, depth/<id>.png, pose/<id>.txt,
// intrinsic/intrinsic_color.txt}.
FrameList ReadScanNetScene(const fs::path& dir) {
  FrameList list;
  list.root = dir;
  list.name = dir.filename().string();
  list.png_depth_scale = 1000.0;
  const Eigen::Matrix4d K4 = ReadMatrix4Text(dir / "intrinsic" / "intrinsic_color.txt");
  std::map<long, fs::path> colors;
  for (const auto& e : fs::directory_iterator(dir / "color")) {
    try {
      colors[std::stol(e.path().stem().string())] = e.path();
    } catch (...) {
    }
  }
  if (colors.empty()) THROW_USER_ERROR("no color images in ", (dir / "color").string());
  const cv::Size size = ImageSizeOf(colors.begin()->second);
  for (const auto& [id, path] : colors) {
    const fs::path pose = dir / "pose" / (std::to_string(id) + ".txt");
    const Eigen::Matrix4d c2w = ReadMatrix4Text(pose);
    if (!c2w.allFinite()) continue;  // ScanNet marks lost tracking with -inf poses
    FrameRecord r;
    r.name = std::to_string(id);
    r.image = path;
    const fs::path depth = dir / "depth" / (std::to_string(id) + ".png");
    if (fs::exists(depth)) r.depth = depth;
    r.width = size.width;
    r.height = size.height;
    r.K = K4.topLeftCorner<3, 3>();
    r.cam_from_world = c2w.inverse();
    list.frames.push_back(r);
  }
  return list;
}

std::string BinOf(double mean_overlap, const SequenceOptions& o) {
  if (mean_overlap < 0) return "unknown";
  if (mean_overlap >= o.high_from) return "high";
  if (mean_overlap >= o.medium_from) return "medium";
  return "low";
}

Json DatasetToJson(const DatasetOptions& d) {
  Json j;
  j["type"] = d.type;
  j["root"] = fs::absolute(d.root).lexically_normal().string();
  j["scene_info_dir"] = d.scene_info_dir.string();
  j["colmap_model"] = d.colmap_model.string();
  j["colmap_images"] = d.colmap_images.string();
  j["colmap_depth"] = d.colmap_depth.string();
  j["kitti_sequences"] = d.kitti_sequences;
  return j;
}

}  // namespace

bool DatasetOptions::Check() const {
  if (std::find(kTypes.begin(), kTypes.end(), type) == kTypes.end())
    THROW_USER_ERROR("--dataset-type: unknown type '", type,
                     "' (scenes, megadepth, scannet, kitti, tum, colmap)");
  if (root.empty()) THROW_USER_ERROR("--root: no dataset root given");
  if (!fs::exists(root)) THROW_USER_ERROR("--root: not found: ", root.string());
  return true;
}

bool SequenceOptions::Check() const {
  if (seq_len < 2) THROW_USER_ERROR("--seq-len must be >= 2, got ", seq_len);
  if (!(min_overlap >= 0 && min_overlap < max_overlap && max_overlap <= 1))
    THROW_USER_ERROR("overlap range must satisfy 0 <= min < max <= 1, got [", min_overlap, ", ",
                     max_overlap, "]");
  if (!(pair_min_overlap >= 0 && pair_min_overlap < pair_max_overlap && pair_max_overlap <= 1))
    THROW_USER_ERROR("pair overlap range must satisfy 0 <= min < max <= 1");
  THROW_CHECK_GE(sequences_per_reference, 1);
  THROW_CHECK_GE(max_pairs_per_scene, 0);
  THROW_CHECK_GE(overlap_width, 8);
  THROW_CHECK_GE(grid_step, 1);
  THROW_CHECK_GE(frame_gap, 1);
  return true;
}

Json SequenceOptions::ToJson() const {
  return {{"seq_len", seq_len},
          {"min_overlap", min_overlap},
          {"max_overlap", max_overlap},
          {"sequences_per_reference", sequences_per_reference},
          {"medium_from", medium_from},
          {"high_from", high_from},
          {"pair_min_overlap", pair_min_overlap},
          {"pair_max_overlap", pair_max_overlap},
          {"max_pairs_per_scene", max_pairs_per_scene},
          {"overlap_width", overlap_width},
          {"grid_step", grid_step},
          {"frame_gap", frame_gap},
          {"seed", seed}};
}

std::vector<int> TrainingIndex::SequencesInBin(const std::string& bin) const {
  std::vector<int> out;
  for (size_t i = 0; i < sequences.size(); ++i)
    if (bin.empty() || sequences[i].bin == bin) out.push_back(static_cast<int>(i));
  return out;
}

std::vector<FrameList> LoadDatasetScenes(const DatasetOptions& o) {
  o.Check();
  std::vector<FrameList> scenes;
  if (o.type == "scenes") {
    for (const auto& dir : FindSceneDirs(o.root)) scenes.push_back(ReadFrameList(dir));
  } else if (o.type == "megadepth") {
    const fs::path info = o.scene_info_dir.empty() ? o.root / "scene_info" : o.scene_info_dir;
    if (!fs::is_directory(info)) THROW_USER_ERROR("MegaDepth scene_info folder not found: ", info.string());
    std::vector<fs::path> files;
    for (const auto& e : fs::directory_iterator(info))
      if (e.path().extension() == ".npz") files.push_back(e.path());
    std::sort(files.begin(), files.end());
    if (files.empty()) THROW_USER_ERROR("no .npz files in ", info.string());
    for (const auto& f : files) scenes.push_back(ReadMegaDepthSceneInfo(f, o.root, o.root).frames);
  } else if (o.type == "scannet") {
    std::vector<fs::path> dirs;
    for (const auto& e : fs::directory_iterator(o.root))
      if (e.is_directory() && fs::exists(e.path() / "pose")) dirs.push_back(e.path());
    std::sort(dirs.begin(), dirs.end());
    if (dirs.empty()) THROW_USER_ERROR("no ScanNet scene folders (with pose/) in ", o.root.string());
    for (const auto& d : dirs) scenes.push_back(ReadScanNetScene(d));
  } else if (o.type == "kitti") {
    std::vector<std::string> seqs = o.kitti_sequences;
    if (seqs.empty() && fs::is_directory(o.root / "poses")) {
      for (const auto& e : fs::directory_iterator(o.root / "poses"))
        if (e.path().extension() == ".txt" &&
            fs::is_directory(o.root / "sequences" / e.path().stem()))
          seqs.push_back(e.path().stem().string());
      std::sort(seqs.begin(), seqs.end());
    }
    if (seqs.empty()) THROW_USER_ERROR("no KITTI sequences with poses under ", o.root.string());
    for (const auto& s : seqs) scenes.push_back(ReadKitti(KittiOdometryLayout(o.root, s)));
  } else if (o.type == "tum") {
    if (fs::exists(o.root / "rgb.txt")) {
      scenes.push_back(ReadTum(o.root));
    } else {
      std::vector<fs::path> dirs;
      for (const auto& e : fs::directory_iterator(o.root))
        if (e.is_directory() && fs::exists(e.path() / "rgb.txt")) dirs.push_back(e.path());
      std::sort(dirs.begin(), dirs.end());
      if (dirs.empty()) THROW_USER_ERROR("no TUM sequence (rgb.txt) in ", o.root.string());
      for (const auto& d : dirs) scenes.push_back(ReadTum(d));
    }
  } else if (o.type == "colmap") {
    fs::path model = o.colmap_model;
    if (model.empty()) model = fs::exists(o.root / "sparse" / "0" / "images.txt")
                                   ? o.root / "sparse" / "0"
                                   : o.root / "sparse";
    const fs::path images = o.colmap_images.empty() ? o.root / "images" : o.colmap_images;
    fs::path depth = o.colmap_depth.empty() ? o.root / "stereo" / "depth_maps" : o.colmap_depth;
    if (!fs::exists(depth)) depth.clear();
    scenes.push_back(ReadColmapText(model, images, depth).frames);
  }
  return scenes;
}

std::vector<std::vector<double>> SceneOverlaps(const FrameList& scene,
                                               const SequenceOptions& options) {
  options.Check();
  const int n = static_cast<int>(scene.frames.size());
  std::vector<std::vector<double>> ov(n, std::vector<double>(n, -1.0));
  // Downsampled depth and matching cameras, loaded once per frame.
  std::vector<cv::Mat> depth(n);
  std::vector<Camera> cams(n);
  std::vector<Rigid3d> poses(n);
  cv::parallel_for_(cv::Range(0, n), [&](const cv::Range& r) {
    for (int i = r.start; i < r.end; ++i) {
      const FrameRecord& f = scene.frames[i];
      poses[i] = Rigid3d::FromMatrix(f.cam_from_world);
      if (f.depth.empty()) continue;
      const cv::Mat d = LoadDepthMap(f.depth, scene.png_depth_scale);
      // The camera belongs to the image; the depth map may have another size (ScanNet).
      const int w = f.width > 0 ? f.width : d.cols, h = f.height > 0 ? f.height : d.rows;
      const Camera cam = Camera::FromK(f.K, w, h);
      const int ow = std::min(options.overlap_width, w);
      const int oh = std::max(1, static_cast<int>(std::lround(static_cast<double>(h) * ow / w)));
      cv::resize(d, depth[i], cv::Size(ow, oh), 0, 0, cv::INTER_NEAREST);
      cams[i] = cam.Resized(ow, oh);
    }
  });
  OverlapOptions oo;
  oo.grid_step = options.grid_step;
  cv::parallel_for_(cv::Range(0, n), [&](const cv::Range& r) {
    for (int i = r.start; i < r.end; ++i) {
      if (depth[i].empty()) continue;
      for (int j = 0; j < n; ++j) {
        if (j == i || depth[j].empty()) continue;
        ov[i][j] = Overlap(depth[i], cams[i], depth[j], cams[j], Relative(poses[i], poses[j]), oo);
      }
    }
  });
  for (int i = 0; i < n; ++i)
    for (int j = i + 1; j < n; ++j)
      if (ov[i][j] >= 0 && ov[j][i] >= 0) ov[i][j] = ov[j][i] = std::min(ov[i][j], ov[j][i]);
  return ov;
}

TrainingIndex BuildTrainingIndex(const std::vector<FrameList>& scenes,
                                 const std::vector<std::vector<std::vector<double>>>& overlaps,
                                 const SequenceOptions& o) {
  o.Check();
  THROW_CHECK_EQ(scenes.size(), overlaps.size());
  TrainingIndex index;
  index.options = o.ToJson();
  index.scenes = scenes;
  for (size_t s = 0; s < scenes.size(); ++s) {
    const int n = static_cast<int>(scenes[s].frames.size());
    const auto& ov = overlaps[s];
    bool known = false;
    for (int i = 0; i < n && !known; ++i)
      for (int j = 0; j < n && !known; ++j) known = ov[i][j] >= 0;
    std::mt19937_64 rng(o.seed * 0x9E3779B97F4A7C15ull + s);
    if (!known) {
      // No depth: consecutive frames spaced by frame_gap (KITTI-style odometry data).
      const int span = (o.seq_len - 1) * o.frame_gap;
      for (int r = 0; r + span < n; ++r) {
        SequenceEntry e;
        e.scene = static_cast<int>(s);
        for (int k = 0; k < o.seq_len; ++k) e.frames.push_back(r + k * o.frame_gap);
        e.overlaps.assign(o.seq_len - 1, -1.0);
        e.bin = "unknown";
        index.sequences.push_back(e);
      }
      for (int r = 0; r + o.frame_gap < n; ++r)
        index.pairs.push_back({static_cast<int>(s), r, r + o.frame_gap, -1.0});
      continue;
    }
    for (int r = 0; r < n; ++r) {
      std::vector<int> partners;
      for (int j = 0; j < n; ++j)
        if (j != r && ov[r][j] >= o.min_overlap && ov[r][j] <= o.max_overlap) partners.push_back(j);
      if (static_cast<int>(partners.size()) < o.seq_len - 1) continue;
      std::set<std::vector<int>> seen;
      for (int k = 0, tries = 0; k < o.sequences_per_reference && tries < 20 * o.sequences_per_reference;
           ++tries) {
        std::vector<int> pick = partners;
        std::shuffle(pick.begin(), pick.end(), rng);
        pick.resize(o.seq_len - 1);
        std::sort(pick.begin(), pick.end());
        if (!seen.insert(pick).second) continue;
        SequenceEntry e;
        e.scene = static_cast<int>(s);
        e.frames.push_back(r);
        double mean = 0;
        for (int j : pick) {
          e.frames.push_back(j);
          e.overlaps.push_back(ov[r][j]);
          mean += ov[r][j];
        }
        e.bin = BinOf(mean / pick.size(), o);
        index.sequences.push_back(e);
        ++k;
      }
    }
    std::vector<PairEntry> pairs;
    for (int i = 0; i < n; ++i)
      for (int j = i + 1; j < n; ++j)
        if (ov[i][j] >= o.pair_min_overlap && ov[i][j] <= o.pair_max_overlap)
          pairs.push_back({static_cast<int>(s), i, j, ov[i][j]});
    if (o.max_pairs_per_scene > 0 && static_cast<int>(pairs.size()) > o.max_pairs_per_scene) {
      std::shuffle(pairs.begin(), pairs.end(), rng);
      pairs.resize(o.max_pairs_per_scene);
      std::sort(pairs.begin(), pairs.end(), [](const PairEntry& a, const PairEntry& b) {
        return std::make_pair(a.frame0, a.frame1) < std::make_pair(b.frame0, b.frame1);
      });
    }
    index.pairs.insert(index.pairs.end(), pairs.begin(), pairs.end());
  }
  return index;
}

TrainingIndex BuildTrainingIndex(const DatasetOptions& dataset, const SequenceOptions& options) {
  options.Check();
  std::vector<FrameList> scenes = LoadDatasetScenes(dataset);
  std::vector<std::vector<std::vector<double>>> overlaps;
  int64_t total = 0;
  for (const auto& s : scenes) total += static_cast<int64_t>(s.frames.size());
  ProgressBar bar("overlaps", total, "frames");
  if (dataset.type == "megadepth") {
    // MegaDepth's scene_info lists the pairs with their overlap: use them as given.
    const fs::path info =
        dataset.scene_info_dir.empty() ? dataset.root / "scene_info" : dataset.scene_info_dir;
    std::vector<fs::path> files;
    for (const auto& e : fs::directory_iterator(info))
      if (e.path().extension() == ".npz") files.push_back(e.path());
    std::sort(files.begin(), files.end());
    for (size_t s = 0; s < scenes.size(); ++s) {
      const MegaDepthScene md = ReadMegaDepthSceneInfo(files[s], dataset.root, dataset.root);
      const int n = static_cast<int>(md.frames.frames.size());
      std::map<std::string, int> by_image;
      for (int i = 0; i < n; ++i) by_image[md.frames.frames[i].image.string()] = i;
      std::vector<std::vector<double>> ov(n, std::vector<double>(n, -1.0));
      for (const auto& p : md.pairs) {
        const int a = by_image[p.image0.string()], b = by_image[p.image1.string()];
        ov[a][b] = ov[b][a] = p.overlap;
      }
      // Unlisted pairs are unknown, which would look like "no depth": mark them 0.
      for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j)
          if (ov[i][j] < 0) ov[i][j] = 0.0;
      overlaps.push_back(std::move(ov));
      bar.Tick(n);
    }
  } else {
    for (const auto& s : scenes) {
      overlaps.push_back(SceneOverlaps(s, options));
      bar.Tick(static_cast<int64_t>(s.frames.size()));
    }
  }
  bar.Finish();
  TrainingIndex index = BuildTrainingIndex(scenes, overlaps, options);
  index.dataset_type = dataset.type;
  index.root = fs::absolute(dataset.root).lexically_normal();
  index.options["dataset"] = DatasetToJson(dataset);
  return index;
}

void WriteTrainingIndex(const fs::path& path, const TrainingIndex& index) {
  Json j;
  j["format"] = "traqpoint-index";
  j["version"] = 1;
  j["dataset_type"] = index.dataset_type;
  j["root"] = index.root.string();
  j["options"] = index.options;
  j["scenes"] = Json::array();
  for (const auto& s : index.scenes) {
    Json sj = FrameListToJson(s);
    sj["root"] = fs::absolute(s.root).lexically_normal().string();
    j["scenes"].push_back(sj);
  }
  j["sequences"] = Json::array();
  for (const auto& e : index.sequences)
    j["sequences"].push_back(
        {{"scene", e.scene}, {"frames", e.frames}, {"overlaps", e.overlaps}, {"bin", e.bin}});
  j["pairs"] = Json::array();
  for (const auto& p : index.pairs)
    j["pairs"].push_back({{"scene", p.scene}, {"frames", {p.frame0, p.frame1}}, {"overlap", p.overlap}});
  Json counts;
  for (const std::string b : {"low", "medium", "high", "unknown"})
    counts[b] = index.SequencesInBin(b).size();
  j["sequence_bins"] = counts;
  WriteJsonFile(path, j);
}

TrainingIndex ReadTrainingIndex(const fs::path& path) {
  const Json j = ReadJsonFile(path);
  if (j.value("format", std::string()) != "traqpoint-index")
    THROW_USER_ERROR(path.string(), ": not a traqpoint training index (format != traqpoint-index)");
  TrainingIndex index;
  try {
    index.dataset_type = j.at("dataset_type").get<std::string>();
    index.root = j.at("root").get<std::string>();
    index.options = j.at("options");
    int k = 0;
    for (const auto& sj : j.at("scenes")) {
      index.scenes.push_back(FrameListFromJson(sj, sj.at("root").get<std::string>(),
                                               path.string() + " scene " + std::to_string(k++),
                                               /*require_size=*/false));
    }
    const int ns = static_cast<int>(index.scenes.size());
    for (const auto& e : j.at("sequences")) {
      SequenceEntry s;
      s.scene = int(JsonInteger(e.at("scene"), 0, ns - 1, path.string() + ": sequence scene"));
      s.frames = JsonIntegers(e.at("frames"), 0, INT32_MAX, path.string() + ": sequence frames");
      s.overlaps = e.at("overlaps").get<std::vector<double>>();
      s.bin = e.at("bin").get<std::string>();
      THROW_CHECK(s.scene >= 0 && s.scene < ns, path.string(), ": bad scene index");
      for (int f : s.frames)
        THROW_CHECK(f >= 0 && f < static_cast<int>(index.scenes[s.scene].frames.size()),
                    path.string(), ": bad frame index");
      index.sequences.push_back(s);
    }
    for (const auto& e : j.at("pairs")) {
      PairEntry p;
      p.scene = int(JsonInteger(e.at("scene"), 0, ns - 1, path.string() + ": pair scene"));
      p.frame0 = int(JsonInteger(e.at("frames").at(0), 0, INT32_MAX, path.string() + ": pair"));
      p.frame1 = int(JsonInteger(e.at("frames").at(1), 0, INT32_MAX, path.string() + ": pair"));
      p.overlap = e.at("overlap").get<double>();
      THROW_CHECK(p.scene >= 0 && p.scene < ns, path.string(), ": bad scene index");
      index.pairs.push_back(p);
    }
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    THROW_USER_ERROR(path.string(), ": malformed training index: ", e.what());
  }
  return index;
}

TrainingIndex LoadOrBuildTrainingIndex(const fs::path& index_file, const DatasetOptions& dataset,
                                       const SequenceOptions& options, bool force, bool* reused) {
  if (reused) *reused = false;
  if (!force && fs::exists(index_file)) {
    TrainingIndex index = ReadTrainingIndex(index_file);
    Json want = options.ToJson();
    want["dataset"] = DatasetToJson(dataset);
    if (index.options == want) {
      if (reused) *reused = true;
      LogInfo("reusing training index " + index_file.string());
      return index;
    }
    LogWarn(index_file.string() + " was built with other options: rebuilding it");
  }
  TrainingIndex index = BuildTrainingIndex(dataset, options);
  WriteTrainingIndex(index_file, index);
  return index;
}

}  // namespace traqpoint
