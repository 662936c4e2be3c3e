// HPatches-like homography sequences from single photos: 6 images, H_1_k files mapping image 1
// pixels to image k, with viewpoint (v_) or illumination (i_) changes.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "traqpoint/data/render_texture.h"

namespace traqpoint {

struct HomographyGenOptions {
  int width = 640, height = 480;  // size of every image of a sequence
  uint64_t seed = 0;
  int images = 6;                 // HPatches: 6 (the reference + 5)
  // Viewpoint: image-1 corners move by up to this fraction of the image size in image 6
  // (linearly less for images 2..5), plus rotation and scale.
  double max_corner_shift = 0.22;
  double max_rotation_deg = 25.0;
  double max_log_scale = 0.35;    // |log(scale)| in image 6
  // Illumination: exposure range (log-uniform), gamma range, and a smooth light field.
  double exposure_min = 0.35, exposure_max = 2.2;
  double gamma_min = 0.6, gamma_max = 1.6;
  double noise_sigma = 1.5;       // Gaussian noise (8-bit levels) on every image
  PhotoLibraryOptions photos;
  bool Check() const;
};

struct HomographySequence {
  std::string name;              // "v_synth_0000" (viewpoint) or "i_synth_0001"
  bool illumination = false;     // i_ sequence: H = identity, lighting changes
  std::vector<cv::Mat> images;   // CV_8UC3 BGR, images[0] = "1.png"
  std::vector<Eigen::Matrix3d> H;  // H[k] maps image-1 pixels to image k+1 (H[0] = I)
  PhotoInfo photo;
};

// Sequence `index` (even = viewpoint, odd = illumination). Deterministic.
HomographySequence MakeHomographySequence(const HomographyGenOptions& options,
                                          const std::vector<PhotoInfo>& photos, int index);

// A stage-1 training pair from one photo (`train-descriptor --homography-fraction`): image 0
// is a crop of the photo, image 1 a view of it under a random viewpoint change of difficulty
// `level` in (0, 1] (HomographyGenOptions' ranges scaled by it) and, when `relight`, the
// lighting changes of the i_ sequences; both get noise. H maps image-0 pixels to image 1.
// Deterministic in (options, photos, seed). Image 1's pixels outside the photo are black.
struct WarpedPhotoPair {
  cv::Mat image0, image1;  // CV_8UC3 BGR, options.width x options.height
  Eigen::Matrix3d H = Eigen::Matrix3d::Identity();
  PhotoInfo photo;
};
WarpedPhotoPair MakeWarpedPhotoPair(const HomographyGenOptions& options,
                                    const std::vector<PhotoInfo>& photos, uint64_t seed,
                                    double level = 1.0, bool relight = true);

// Writes DIR/1.png..N.png and DIR/H_1_2..H_1_N (3 rows of 3 numbers, HPatches format).
void WriteHomographySequence(const std::filesystem::path& dir, const HomographySequence& seq);
// Reads an HPatches H file (3x3 text); throws naming the file when malformed.
Eigen::Matrix3d ReadHomographyFile(const std::filesystem::path& path);

// `traqpoint make-homographies`: OUT/<name>/ for sequences 0..n-1 plus OUT/manifest.json.
void MakeHomographySequences(const std::filesystem::path& out, const HomographyGenOptions& options,
                             int num_sequences, int threads);

}  // namespace traqpoint
