// Homography-benchmark metrics: corner error of an estimated homography, matching accuracy.
#pragma once

#include <opencv2/core.hpp>
#include <vector>

namespace traqpoint {

struct HomographyOptions {
  double ransac_threshold_px = 3.0;  // cv::findHomography RANSAC reprojection threshold
  double confidence = 0.99999;
  int max_iterations = 10000;
  bool Check() const;
};

struct HomographyEstimate {
  bool success = false;                // false with < 4 matches or when RANSAC fails
  cv::Matx33d H = cv::Matx33d::eye();  // maps image-0 pixels to image-1 pixels
  int num_inliers = 0;
};

HomographyEstimate EstimateHomography(const std::vector<cv::Point2d>& pts0,
                                      const std::vector<cv::Point2d>& pts1,
                                      const HomographyOptions& options = {});

// Applies H to a pixel (homogeneous division).
cv::Point2d WarpPoint(const cv::Matx33d& H, const cv::Point2d& p);

// Mean distance in pixels between the four corners of image 0, (0,0), (w-1,0), (w-1,h-1),
// (0,h-1), warped by H_est and by H_gt. +inf when the estimate failed.
double MeanCornerError(const HomographyEstimate& est, const cv::Matx33d& H_gt,
                       const cv::Size& image0_size);

// Fraction of matches whose point in image 0, warped by H_gt, lands within t pixels of its
// match in image 1, for each t in thresholds (D2-Net's "mean matching accuracy" per pair).
// No matches gives 0 for every threshold.
std::vector<double> MatchingAccuracy(const std::vector<cv::Point2d>& pts0,
                                     const std::vector<cv::Point2d>& pts1, const cv::Matx33d& H_gt,
                                     const std::vector<double>& thresholds);

}  // namespace traqpoint
