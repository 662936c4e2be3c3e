// `traqpoint eval sfm`: COLMAP reconstruction from each method's features and matches.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "traqpoint/eval/benchmark.h"
#include "traqpoint/eval/colmap_sfm.h"

namespace traqpoint {

struct SfmBenchmarkOptions {
  std::filesystem::path images;  // folder of images (png, jpg, jpeg, ppm, bmp; sorted)
  std::filesystem::path pairs;   // optional "name0 name1" per line; empty = all pairs
  int max_images = 0;            // > 0: only the first N images
  std::vector<std::string> methods{"sift"};
  std::string matcher;  // "" = each method's default (ratio 0.8 + mutual for SIFT)
  int max_keypoints = 20000;
  float score_threshold = 0.3f;  // TraqPoint detection threshold for SfM (reference value)
  int resize = 0;                // > 0: extract at this long side (keypoints mapped back)
  int min_matches = 15;          // pairs with fewer matches are not imported
  ColmapCameraOptions camera;
  ColmapRunOptions colmap;
  std::filesystem::path out;
  bool Check() const;
  Json ToJson() const;
};

// Image names (relative to `dir`) of the supported extensions, sorted.
std::vector<std::string> ListImages(const std::filesystem::path& dir);

// Metrics per method: registered_images, num_images, num_points, mean_track_length,
// mean_reproj_error (px), num_observations, num_keypoints (mean per image), num_matches (mean
// per imported pair), num_pairs. COLMAP's files and logs stay in out/<method>/.
Json RunSfmBenchmark(const SfmBenchmarkOptions& options);

}  // namespace traqpoint
