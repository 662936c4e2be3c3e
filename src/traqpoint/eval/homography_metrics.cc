// Homography estimation (OpenCV RANSAC), corner error and matching accuracy.
#include "traqpoint/eval/homography_metrics.h"

#include <cmath>
#include <limits>
#include <opencv2/calib3d.hpp>

#include "traqpoint/util/check.h"

namespace traqpoint {

bool HomographyOptions::Check() const {
  if (!(ransac_threshold_px > 0))
    THROW_USER_ERROR("homography ransac threshold must be > 0, got ", ransac_threshold_px);
  if (!(confidence > 0 && confidence < 1))
    THROW_USER_ERROR("homography confidence must be in (0, 1), got ", confidence);
  if (max_iterations < 1) THROW_USER_ERROR("max_iterations must be >= 1");
  return true;
}

HomographyEstimate EstimateHomography(const std::vector<cv::Point2d>& pts0,
                                      const std::vector<cv::Point2d>& pts1,
                                      const HomographyOptions& options) {
  options.Check();
  THROW_CHECK_EQ(pts0.size(), pts1.size());
  HomographyEstimate out;
  if (pts0.size() < 4) return out;
  cv::Mat mask;
  const cv::Mat H = cv::findHomography(pts0, pts1, cv::RANSAC, options.ransac_threshold_px, mask,
                                       options.max_iterations, options.confidence);
  if (H.empty()) return out;
  out.success = true;
  out.H = cv::Matx33d(H);
  out.num_inliers = cv::countNonZero(mask);
  return out;
}

cv::Point2d WarpPoint(const cv::Matx33d& H, const cv::Point2d& p) {
  const cv::Vec3d q = H * cv::Vec3d(p.x, p.y, 1.0);
  return {q[0] / q[2], q[1] / q[2]};
}

double MeanCornerError(const HomographyEstimate& est, const cv::Matx33d& H_gt,
                       const cv::Size& image0_size) {
  if (!est.success) return std::numeric_limits<double>::infinity();
  const double w = image0_size.width - 1.0, h = image0_size.height - 1.0;
  const cv::Point2d corners[4] = {{0, 0}, {w, 0}, {w, h}, {0, h}};
  double sum = 0;
  for (const auto& c : corners) sum += cv::norm(WarpPoint(est.H, c) - WarpPoint(H_gt, c));
  const double e = sum / 4.0;
  return std::isfinite(e) ? e : std::numeric_limits<double>::infinity();
}

std::vector<double> MatchingAccuracy(const std::vector<cv::Point2d>& pts0,
                                     const std::vector<cv::Point2d>& pts1, const cv::Matx33d& H_gt,
                                     const std::vector<double>& thresholds) {
  THROW_CHECK_EQ(pts0.size(), pts1.size());
  std::vector<double> acc(thresholds.size(), 0.0);
  if (pts0.empty()) return acc;
  for (size_t i = 0; i < pts0.size(); ++i) {
    const double d = cv::norm(WarpPoint(H_gt, pts0[i]) - pts1[i]);
    for (size_t k = 0; k < thresholds.size(); ++k) acc[k] += d <= thresholds[k];
  }
  for (double& a : acc) a /= double(pts0.size());
  return acc;
}

}  // namespace traqpoint
