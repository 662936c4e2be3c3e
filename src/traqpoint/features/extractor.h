// Extractor interface: TraqPoint models and the OpenCV baselines behind one factory.
#pragma once

#include <filesystem>
#include <memory>
#include <string>

#include "traqpoint/features/types.h"

namespace traqpoint {

inline constexpr int kMaxNmsRadius = 16;  // --nms-radius: the largest window radius accepted

struct ExtractorOptions {
  // A preset ("traqpoint-s", "traqpoint-b", ...), a model file (ours or a PyTorch .pth),
  // or a baseline: "sift", "rootsift", "orb", "akaze".
  // "auto" = the shipped trained model (models/traqpoint-s.tqp; model/model_io.h).
  std::string model = "auto";
  int max_keypoints = 4096;      // top-k; must be > 0
  float score_threshold = 0.0f;  // applied after top-k (TraqPoint only)
  int resize = 0;                // > 0: resize so the long side is this many pixels, then
                                 // keypoints are mapped back to the original image
  bool reference_coordinate_quirk = false;  // reproduce the reference's (w-1)/w mapping
  // TraqPoint keypoints below the pixel (features/detect.h DetectOptions::Subpixel):
  // "softargmax" (the reference's 5x5 soft-argmax of the scores) or "parabola" (a parabola
  // per axis on the logits).
  std::string subpixel = "softargmax";
  // TraqPoint's NMS window is (2r+1)^2 px (features/detect.h; the reference's r = 2). A
  // larger r spreads the keypoints: a peak suppresses every other within r px in x and y.
  int nms_radius = 2;
  // Where the network runs: "cpu", "cuda" or "cuda:N" (TraqPoint models; the OpenCV
  // baselines always run on the CPU). "" = DefaultDevice() (util/runtime.h; "cpu" unless the
  // CLI's --device set it). "cuda" on a libtorch without CUDA throws.
  std::string device;
  bool Check() const;  // throws naming the bad option
};

class Extractor {
 public:
  virtual ~Extractor() = default;
  // `image` is 8-bit BGR or grayscale as cv::imread returns it. Throws on an empty image.
  virtual Features Extract(const cv::Mat& image) = 0;
  virtual std::string name() const = 0;
  // Name of the matcher this method uses by default ("dual-softmax", "ratio", "hamming-ratio").
  virtual std::string default_matcher() const = 0;
  // True when DescribeAt works: the method has a dense descriptor map (TraqPoint models).
  virtual bool dense() const { return false; }
  // Descriptors [N,D] CV_32F at any points [N,2] CV_32F (pixels of `image`, as Extract's
  // keypoints). Throws unless dense().
  virtual cv::Mat DescribeAt(const cv::Mat& image, const cv::Mat& keypoints);
};

// Creates the extractor named by options.model. Throws a clear error for an unknown name,
// a missing or malformed model file, or a checkpoint of another architecture.
std::unique_ptr<Extractor> CreateExtractor(const ExtractorOptions& options);

// The TraqPoint branch of CreateExtractor: options.model goes to ResolveModel
// (model/model_io.h); defined in traqpoint_extractor.cc.
std::unique_ptr<Extractor> CreateTraqPointExtractor(const ExtractorOptions& options);

// True when `name` is one of the OpenCV baselines.
bool IsBaselineName(const std::string& name);

}  // namespace traqpoint
