// `traqpoint eval sfm`: COLMAP reconstruction from each method's features and matches.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "traqpoint/eval/benchmark.h"
#include "traqpoint/eval/colmap_sfm.h"
#include "traqpoint/features/refine.h"

namespace traqpoint {

struct SfmBenchmarkOptions {
  std::filesystem::path images;  // folder of images (png, jpg, jpeg, ppm, bmp; sorted)
  std::filesystem::path pairs;   // optional "name0 name1" per line; empty = all pairs
  int max_images = 0;            // > 0: only the first N images
  std::vector<std::string> methods{"sift"};
  std::string matcher;  // "" = each method's default (ratio 0.8 + mutual for SIFT)
  int max_keypoints = 20000;
  // TraqPoint detection threshold. The reference uses 0.3 with its own model. The shipped
  // model's scores are calibrated differently: since session 16 only a few hundred of its
  // points per small image pass 0.3, too few for the mapper. So the default keeps the top-k.
  float score_threshold = 0.0f;
  int nms_radius = 2;  // TraqPoint's NMS window radius (ExtractorOptions::nms_radius)
  int resize = 0;                // > 0: extract at this long side (keypoints mapped back)
  int min_matches = 15;          // pairs with fewer matches are not imported
  // Ours: flow.flow_window > 0 places the matched keypoints by Lucas-Kanade, one position per
  // keypoint (PlaceKeypointsByFlow); the other fields of `flow` are not used here.
  RefineOptions flow;
  ColmapCameraOptions camera;
  ColmapRunOptions colmap;
  std::filesystem::path out;
  bool Check() const;
  Json ToJson() const;
};

// Image names (relative to `dir`) of the supported extensions, sorted.
std::vector<std::string> ListImages(const std::filesystem::path& dir);

// Image pairs to match, as indices into `names`: those of `pairs_file` ("name0 name1" per
// line; throws naming the file and line for an unknown name), else each image with the next
// `sequential` ones (> 0; for video-like sequences), else all pairs.
std::vector<std::pair<int, int>> SfmPairList(const std::vector<std::string>& names,
                                             const std::filesystem::path& pairs_file,
                                             int sequential = 0);

struct SfmInputs {
  std::vector<SfmImage> images;        // with keypoints (and descriptors when asked for)
  std::vector<SfmPairMatches> pairs;   // those with >= min_matches matches
  double mean_keypoints = 0;           // per image
  double mean_matches = 0;             // per kept pair
};

// Extracts every image of image_dir/names with method.extractor (progress bar) and matches
// every pair of the list with method.matcher. Shared by `eval sfm` and `traqpoint colmap`.
SfmInputs ExtractAndMatchForSfm(const std::filesystem::path& image_dir,
                                const std::vector<std::string>& names,
                                const std::vector<std::pair<int, int>>& pair_list,
                                Method& method, int min_matches, bool keep_descriptors);

// Ours: COLMAP needs one position per keypoint, so the pairwise --flow-window refinement
// cannot be used as it is. This places each keypoint once instead: images in order, and each
// keypoint of image j that is matched to an earlier image moves to where Lucas-Kanade
// (options.flow_*) tracks it from the latest such image i < j, whose keypoints are final by
// then. A track is thus placed frame to frame along the sequence. Reads the images from
// image_dir again; moves in->images[j].keypoints. Returns how many keypoints moved.
int PlaceKeypointsByFlow(const std::filesystem::path& image_dir, SfmInputs* in,
                         const RefineOptions& options);

// Metrics per method: registered_images, num_images, num_points, mean_track_length,
// mean_reproj_error (px), num_observations, num_keypoints (mean per image), num_matches (mean
// per imported pair), num_pairs. COLMAP's files and logs stay in out/<method>/.
Json RunSfmBenchmark(const SfmBenchmarkOptions& options);

}  // namespace traqpoint
