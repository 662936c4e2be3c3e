// The TraqPoint extractor: model inference + soft detection + descriptor sampling.
#pragma once

#include <memory>

#include "traqpoint/features/detect.h"
#include "traqpoint/features/extractor.h"
#include "traqpoint/model/traqpoint.h"

namespace traqpoint {

// Runs `model` (eval mode) on an 8-bit BGR/gray image: RGB in [0,1], optional long-side
// resize (options.resize), bilinear resize to a multiple of 32, sigmoid of the detector
// logits -> SoftDetect, descriptors sampled from the dense map; keypoints mapped back to the
// input image (geometrically, or with the reference quirk). The edge test of the detection
// is the model file's (DetectorConfig::edge_ratio) unless `detect.edge_ratio` is set.
class TraqPointExtractor : public Extractor {
 public:
  TraqPointExtractor(TraqPoint model, const ExtractorOptions& options,
                     DetectOptions detect = DetectOptions());
  Features Extract(const cv::Mat& image) override;
  // Descriptors [N,D] CV_32F sampled from the dense map at given keypoints [N,2] CV_32F
  // (pixels of `image`, the convention of Extract's output): cv::Feature2D::compute.
  cv::Mat DescribeAt(const cv::Mat& image, const cv::Mat& keypoints) override;
  bool dense() const override { return true; }
  int descriptor_dim() const { return model_->config().descriptor_dim; }
  std::string name() const override;
  std::string default_matcher() const override { return "dual-softmax"; }
  TraqPoint model() { return model_; }

 private:
  TraqPoint model_;
  ExtractorOptions options_;
  torch::Device device_{torch::kCPU};
  DetectOptions detect_;
};

// cv::Mat (8-bit BGR/BGRA/gray) -> [1,3,H,W] float RGB in [0,1], NCHW-contiguous or
// channels-last (format).
torch::Tensor ImageToTensor(const cv::Mat& image,
                            torch::MemoryFormat format = torch::MemoryFormat::Contiguous);

}  // namespace traqpoint
