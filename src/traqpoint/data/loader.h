// Training data loading (torch-free): pairs or sequences from a TrainingIndex, resized with
// K/depth adjusted, photometrically augmented, prefetched by background threads, in an order
// that depends only on (seed, step) so a resumed run sees the same data.
#pragma once

#include <Eigen/Core>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <mutex>
#include <opencv2/core.hpp>
#include <string>
#include <thread>
#include <vector>

#include "traqpoint/data/sequences.h"
#include "traqpoint/geometry/camera.h"

namespace traqpoint {

struct FrameData {
  cv::Mat rgb;    // CV_8UC3, RGB order
  cv::Mat depth;  // CV_32F metres, same size as rgb, 0 = invalid (empty when none)
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  Eigen::Matrix4d cam_from_world = Eigen::Matrix4d::Identity();
  std::string name;  // "<scene>/<frame>"
};

// One training sample: 2 frames (pair) or L frames (sequence, frames[0] = reference).
struct Sample {
  int64_t index = 0;  // entry in the index's pairs or sequences
  std::vector<FrameData> frames;
};

struct Batch {
  int64_t step = 0;
  int64_t epoch = 0;
  std::vector<Sample> samples;
};

struct ResizeOptions {
  enum class Mode {
    kMultipleOf32,  // default: long side -> `size` (0 = keep), each side rounded to a multiple
                    // of `multiple`, aspect kept up to the rounding
    kSquare,        // the reference's stage 2: size x size, aspect not kept
  };
  Mode mode = Mode::kMultipleOf32;
  int size = 640;      // target long side (kMultipleOf32) or side (kSquare)
  int multiple = 32;   // rounding of kMultipleOf32
  bool depth_bilinear = false;  // nearest (default, no mixed depths at edges) or bilinear
                                // (the reference; validity-weighted so holes do not bleed)
  ResizeConvention k_convention = ResizeConvention::kPixelCentres;
  bool Check() const;
};

// Output size for an input of w x h.
cv::Size ResizedSize(int w, int h, const ResizeOptions& options);
// Resizes a frame in place (image bilinear/area, depth per options, K via Camera::Resized).
void ResizeFrame(FrameData* frame, const ResizeOptions& options);

struct AugmentOptions {
  bool enabled = true;
  double brightness = 0.15;   // additive shift, uniform in [-b, b] (fraction of 255)
  double contrast = 0.2;      // gain, uniform in [1 - c, 1 + c]
  double gamma = 0.2;         // gamma exponent = exp(uniform(-g, g))
  double hue_degrees = 8;     // hue rotation, uniform in [-h, h] degrees
  double noise_sigma = 4;     // Gaussian noise sigma (0-255 units), uniform in [0, s]
  double blur_probability = 0.2;
  double blur_sigma_max = 1.2;  // Gaussian blur sigma, uniform in [0.3, max] when applied
  bool Check() const;
};
// Applies the photometric changes drawn from `seed` to an RGB image (in place).
void AugmentImage(cv::Mat* rgb, const AugmentOptions& options, uint64_t seed);

struct LoaderOptions {
  enum class Kind { kPairs, kSequences };
  Kind kind = Kind::kSequences;
  int batch_size = 4;
  uint64_t seed = 0;
  bool shuffle = true;            // a new permutation per epoch (seeded)
  std::vector<std::string> bins;  // sequences only: keep these overlap bins (empty = all)
  int num_workers = 2;            // background threads (0 = load in the caller)
  int prefetch = 4;               // batches kept ahead
  ResizeOptions resize;
  AugmentOptions augment;
  bool load_depth = true;
  bool Check() const;
};

class DataLoader {
 public:
  DataLoader(TrainingIndex index, LoaderOptions options);
  ~DataLoader();
  DataLoader(const DataLoader&) = delete;
  DataLoader& operator=(const DataLoader&) = delete;

  int64_t NumSamples() const { return static_cast<int64_t>(entries_.size()); }
  int64_t StepsPerEpoch() const;
  // The batch of `step` (any step, any order): a pure function of (index, options, step).
  Batch At(int64_t step) const;
  // Loads one entry (pair or sequence) with the augmentation stream `aug_seed`.
  Sample LoadSample(int64_t entry, uint64_t aug_seed) const;

  // Sequential access with background prefetching: Next() returns At(s), At(s+1), ...
  // starting at Seek(s) (default 0).
  void Seek(int64_t step);
  Batch Next();

  const TrainingIndex& index() const { return index_; }

 private:
  void Worker();
  void Schedule();  // requests steps [next_, next_ + prefetch) (lock held)

  TrainingIndex index_;
  LoaderOptions options_;
  std::vector<int> entries_;  // indices into index_.pairs or index_.sequences

  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<int64_t> todo_;
  std::map<int64_t, Batch> done_;
  std::map<int64_t, std::string> failed_;
  int64_t next_ = 0, scheduled_until_ = 0, generation_ = 0;
  bool stop_ = false;
  std::vector<std::thread> workers_;
};

}  // namespace traqpoint
