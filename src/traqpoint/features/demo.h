// The demo (main job): image pairs related by a known homography, extracted and matched with
// the best TraqPoint model available and with SIFT; match drawings and a summary. Torch-free.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "traqpoint/features/refine.h"

namespace traqpoint {

struct DemoOptions {
  std::filesystem::path out;         // output folder (required)
  std::string model = "auto";        // "auto": models/traqpoint-s.tqp (ResolveAutoModel)
  std::vector<std::string> baselines{"sift"};  // always compared against
  int max_keypoints = 2048;          // per image
  float score_threshold = 0.0f;      // TraqPoint: drop keypoints scoring <= this (after top-k)
  int num_pairs = 2;                 // image pairs (photos if found, else procedural)
  int width = 640, height = 480;     // demo image size
  float inlier_threshold = 3.0f;     // px, reprojection error under the true homography
  RefineOptions refine;              // match refinement of the TraqPoint rows (off: radius 0)
  uint64_t seed = 0;                 // homographies and procedural images
  std::filesystem::path image_dir = "/usr/share/backgrounds";  // photos from Debian packages
  // Also write each pair's images and homography (<pair>_0.png, <pair>_1.png, <pair>_H.txt:
  // the 3x3 matrix mapping image 0 pixels to image 1, row-major), to rerun them elsewhere.
  bool save_pairs = false;
  bool Check() const;
};

struct DemoResult {
  std::string pair, method;
  int keypoints0 = 0, keypoints1 = 0, matches = 0, inliers = 0;
  double inlier_ratio = 0, mean_error_px = 0, extract_ms = 0;
};

// Runs the demo, writes <out>/<pair>_<method>.png, <out>/summary.txt and summary.json, and
// returns the per-pair, per-method results.
std::vector<DemoResult> RunDemo(const DemoOptions& options);


// A textured, deterministic test image (gradients, shapes, noise): the fallback when no
// photo is installed, and the benchmark image.
cv::Mat ProceduralImage(int width, int height, uint64_t seed);

// A random but moderate homography (rotation, scale, perspective) mapping an image of this
// size onto itself with most of it still in view.
cv::Matx33d RandomHomography(int width, int height, uint64_t seed);

}  // namespace traqpoint
