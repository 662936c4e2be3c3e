// TraqPoint behind the cv::Feature2D interface (see feature2d.h).
#include "traqpoint/features/feature2d.h"

#include "traqpoint/features/traqpoint_extractor.h"
#include "traqpoint/model/model_io.h"
#include "traqpoint/util/check.h"

namespace traqpoint {

cv::Ptr<TraqPointFeature2D> TraqPointFeature2D::create(const ExtractorOptions& options) {
  return cv::makePtr<TraqPointFeature2D>(options);
}

TraqPointFeature2D::TraqPointFeature2D(const ExtractorOptions& options) {
  options.Check();
  if (IsBaselineName(options.model))
    THROW_USER_ERROR("TraqPointFeature2D: '", options.model, "' is an OpenCV baseline; use "
                     "cv::SIFT::create() or cv::ORB::create() for it");
  extractor_ = std::make_unique<TraqPointExtractor>(ResolveModel(options.model), options);
  keypoint_size_ = float(2 * options.nms_radius + 1);
}

TraqPointFeature2D::~TraqPointFeature2D() = default;

int TraqPointFeature2D::descriptorSize() const { return extractor_->descriptor_dim(); }

void TraqPointFeature2D::detectAndCompute(cv::InputArray image_in, cv::InputArray mask_in,
                                          std::vector<cv::KeyPoint>& keypoints,
                                          cv::OutputArray descriptors,
                                          bool use_provided) {
  const cv::Mat image = image_in.getMat();
  if (image.empty()) THROW_USER_ERROR("TraqPointFeature2D: empty image");
  const cv::Mat mask = mask_in.getMat();
  if (!mask.empty() && (mask.type() != CV_8U || mask.size() != image.size()))
    THROW_USER_ERROR("TraqPointFeature2D: the mask must be 8-bit and the image's size");
  if (use_provided) {
    cv::Mat pts(int(keypoints.size()), 2, CV_32F);
    for (int i = 0; i < pts.rows; ++i) {
      pts.at<float>(i, 0) = keypoints[i].pt.x;
      pts.at<float>(i, 1) = keypoints[i].pt.y;
    }
    if (descriptors.needed()) extractor_->DescribeAt(image, pts).copyTo(descriptors);
    return;
  }
  const Features f = extractor_->Extract(image);
  keypoints.clear();
  std::vector<int> kept;
  for (int i = 0; i < f.size(); ++i) {
    const float x = f.keypoints.at<float>(i, 0), y = f.keypoints.at<float>(i, 1);
    if (!mask.empty()) {
      const int xi = std::clamp(int(std::lround(x)), 0, mask.cols - 1);
      const int yi = std::clamp(int(std::lround(y)), 0, mask.rows - 1);
      if (mask.at<uchar>(yi, xi) == 0) continue;
    }
    keypoints.emplace_back(cv::Point2f(x, y), keypoint_size_, -1.0f, f.scores.at<float>(i, 0), 0,
                           -1);
    kept.push_back(i);
  }
  if (!descriptors.needed()) return;
  cv::Mat d(int(kept.size()), f.descriptors.cols, CV_32F);
  for (size_t k = 0; k < kept.size(); ++k) f.descriptors.row(kept[k]).copyTo(d.row(int(k)));
  d.copyTo(descriptors);
}

}  // namespace traqpoint
