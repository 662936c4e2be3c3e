// Relative-pose metrics: essential-matrix pose from matches, angular errors, AUC (torch-free).
#pragma once

#include <opencv2/core.hpp>
#include <vector>

namespace traqpoint {

struct RelativePoseOptions {
  double ransac_threshold_px = 0.5;  // RANSAC threshold in pixels, divided by the mean focal
  double confidence = 0.99999;       // RANSAC confidence
  bool Check() const;                // throws naming the bad field
};

struct RelativePoseEstimate {
  bool success = false;                // false when < 5 matches or no essential matrix was found
  cv::Matx33d R = cv::Matx33d::eye();  // x1 = R x0 + t (camera 0 -> camera 1)
  cv::Vec3d t{0, 0, 0};                // unit direction
  std::vector<uchar> inliers;          // per input match (RANSAC and cheirality)
  int num_inliers = 0;
};

// Essential matrix with OpenCV RANSAC on K-normalised points (threshold = px / mean focal of
// both cameras), then recoverPose; with several E candidates keeps the one with most points in
// front (the LoFTR/SuperGlue protocol). pts0[i] <-> pts1[i] are pixel coordinates.
RelativePoseEstimate EstimateRelativePose(const std::vector<cv::Point2d>& pts0,
                                          const std::vector<cv::Point2d>& pts1,
                                          const cv::Matx33d& K0, const cv::Matx33d& K1,
                                          const RelativePoseOptions& options = {});

// Angle of R_est^T R_gt in degrees, in [0, 180].
double RotationErrorDeg(const cv::Matx33d& R_est, const cv::Matx33d& R_gt);
// Angle between translation directions in degrees, folded as min(e, 180 - e) because the
// essential matrix fixes t only up to sign. 0 when either vector is zero.
double TranslationErrorDeg(const cv::Vec3d& t_est, const cv::Vec3d& t_gt);

// max(rotation error, translation error) in degrees; +inf when the estimate failed.
double RelativePoseErrorDeg(const RelativePoseEstimate& est, const cv::Matx33d& R_gt,
                            const cv::Vec3d& t_gt);

// Area under the recall-vs-error curve up to each threshold, normalised to [0, 1]: errors are
// sorted, recall(e_i) = i / n, the curve starts at (0, 0), is integrated with the trapezoidal
// rule up to the threshold (the last recall value held to the threshold) and divided by it.
// Infinite errors count as failures. Empty input gives 0.
std::vector<double> PoseAuc(const std::vector<double>& errors,
                            const std::vector<double>& thresholds);

}  // namespace traqpoint
