// `traqpoint eval pose`: relative-pose benchmark (ScanNet-1500, MegaDepth-1500, pairs text).
#pragma once

#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "traqpoint/eval/benchmark.h"
#include "traqpoint/eval/pose_metrics.h"

namespace traqpoint {

// How images are resized before extraction ("640x480" exact size, "1600" long side, "none").
struct ResizeRule {
  int width = 0, height = 0;                         // exact size when both > 0
  int long_side = 0;                                 // else: long side, aspect kept
  static ResizeRule Parse(const std::string& text);  // throws naming the text
  std::string ToString() const;
  cv::Size Apply(const cv::Size& s) const;  // the output size (s unchanged for "none")
};

struct PoseBenchmarkOptions {
  // "text": --pairs is a pairs-with-GT text file, images in --images.
  // "scannet1500": --pairs test.npz, --intrinsics intrinsics.npz, --images the ScanNet root.
  // "megadepth1500": --pairs a scene_info .npz file or a folder of them, --images the root.
  // "scenes": --images a root of SCENE/frames.json folders (make-scenes output); pairs with
  //           overlap in [pair_min_overlap, pair_max_overlap], at most pairs_per_scene per
  //           scene (seeded), ground truth from the frames' K and poses; --pairs unused.
  std::string layout = "text";
  int pairs_per_scene = 25;
  double pair_min_overlap = 0.1, pair_max_overlap = 0.7;
  uint64_t pair_seed = 0;
  std::filesystem::path pairs, images, intrinsics;
  // "scannet" (640x480, TraqPoint score threshold 0.0) or "megadepth" (long side 1600,
  // threshold 0.2); sets the defaults of resize and score_threshold.
  std::string dataset = "scannet";
  std::string resize;          // "" = the dataset's rule
  float score_threshold = -1;  // < 0 = the dataset's
  std::vector<std::string> methods{"sift"};
  std::string matcher;  // "" = each method's default
  RefineOptions refine;  // match refinement of TraqPoint methods (off: radius 0)
  int max_keypoints = 4096;
  int max_pairs = 0;  // > 0: only the first max_pairs pairs
  RelativePoseOptions pose;
  std::filesystem::path out;
  bool Check() const;
  Json ToJson() const;  // the config saved with the results (without the method list)
};

// Runs every method, writes out/{config.json, summary.json, summary.md, <method>/results.json}
// and returns the summary: auc@5, auc@10, auc@20 (percent), num_matches, inlier_ratio,
// num_keypoints, failures, num_pairs.
Json RunPoseBenchmark(const PoseBenchmarkOptions& options);

}  // namespace traqpoint
