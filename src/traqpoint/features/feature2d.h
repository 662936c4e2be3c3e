// TraqPoint as a cv::Feature2D: code written for cv::SIFT::create() works unchanged
// (detect, compute, detectAndCompute; cv::BFMatcher with NORM_L2; cv::findHomography).
//
//   cv::Ptr<cv::Feature2D> f = traqpoint::TraqPointFeature2D::create();  // the shipped model
//   f->detectAndCompute(image, cv::noArray(), keypoints, descriptors);
#pragma once

#include <memory>
#include <opencv2/features2d.hpp>
#include <string>

#include "traqpoint/features/extractor.h"

namespace traqpoint {

class TraqPointExtractor;

class TraqPointFeature2D : public cv::Feature2D {
 public:
  // options.model: "auto" (the shipped model), a model file, a preset or a .pth checkpoint.
  static cv::Ptr<TraqPointFeature2D> create(const ExtractorOptions& options = {});
  explicit TraqPointFeature2D(const ExtractorOptions& options);
  ~TraqPointFeature2D() override;

  // Keypoints: pt (pixels, OpenCV convention), response = detection score, size 2r+1 (the
  // NMS window, r = options.nms_radius: 5 by default), angle -1, octave 0. A mask drops
  // keypoints where it is 0. With useProvidedKeypoints the descriptors are sampled at the
  // given keypoints.
  void detectAndCompute(cv::InputArray image, cv::InputArray mask,
                        std::vector<cv::KeyPoint>& keypoints, cv::OutputArray descriptors,
                        bool useProvidedKeypoints = false) override;
  int descriptorSize() const override;
  int descriptorType() const override { return CV_32F; }
  int defaultNorm() const override { return cv::NORM_L2; }
  bool empty() const override { return false; }
  cv::String getDefaultName() const override { return "Feature2D.TraqPoint"; }

 private:
  std::unique_ptr<TraqPointExtractor> extractor_;
  float keypoint_size_ = 5.0f;  // the NMS window's side
};

}  // namespace traqpoint
