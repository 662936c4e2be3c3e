// `traqpoint eval homography`: HPatches-layout folders or a single pair with a homography.
#pragma once

#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "traqpoint/eval/benchmark.h"
#include "traqpoint/eval/homography_metrics.h"

namespace traqpoint {

// Reads a 3x3 homography: OpenCV FileStorage (.xml/.yml/.yaml/.json, the first matrix node)
// or 9 whitespace-separated numbers (HPatches H_1_k). Throws naming the file.
cv::Matx33d LoadHomography(const std::filesystem::path& path);

struct HomographyPair {
  std::string name;  // "<sequence>/1-k" or the image names
  std::filesystem::path image0, image1;
  cv::Matx33d H = cv::Matx33d::eye();  // image0 pixels -> image1 pixels
};

// HPatches: `root` is one sequence folder (1.ppm..6.ppm, H_1_2..H_1_6) or a folder of them;
// images may be .ppm, .png or .jpg. Throws when no sequence is found.
std::vector<HomographyPair> FindHPatchesPairs(const std::filesystem::path& root);

struct HomographyBenchmarkOptions {
  std::filesystem::path hpatches;  // HPatches root or sequence; or the single pair below
  std::filesystem::path image0, image1, homography;
  std::vector<std::string> methods{"sift"};
  std::string matcher;  // "" = each method's default
  RefineOptions refine;  // match refinement of TraqPoint methods (off: radius 0)
  int max_keypoints = 4096;
  int resize = 0;  // > 0: long side in pixels (homography adjusted); 0 keeps the size
  HomographyOptions homography_options;
  std::filesystem::path out;
  bool Check() const;
  Json ToJson() const;
};

// Metrics per method: mean_corner_error (px, over pairs with an estimate), acc@1px, acc@3px,
// acc@5px (% of pairs with corner error <= t), auc@3px, auc@5px, auc@10px (PoseAuc on corner
// errors, %), mma@1..mma@10 (% mean matching accuracy), num_matches, num_pairs.
Json RunHomographyBenchmark(const HomographyBenchmarkOptions& options);

}  // namespace traqpoint
