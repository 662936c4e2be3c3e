// Relative-pose estimation and error metrics following the LoFTR/SuperGlue evaluation protocol.
#include "traqpoint/eval/pose_metrics.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/calib3d.hpp>

#include "traqpoint/util/check.h"

namespace traqpoint {
namespace {

constexpr double kRadToDeg = 180.0 / M_PI;

cv::Point2d Normalise(const cv::Point2d& p, const cv::Matx33d& K) {
  return {(p.x - K(0, 2)) / K(0, 0), (p.y - K(1, 2)) / K(1, 1)};
}

}  // namespace

bool RelativePoseOptions::Check() const {
  if (!(ransac_threshold_px > 0))
    THROW_USER_ERROR("ransac threshold must be > 0, got ", ransac_threshold_px);
  if (!(confidence > 0 && confidence < 1))
    THROW_USER_ERROR("ransac confidence must be in (0, 1), got ", confidence);
  return true;
}

RelativePoseEstimate EstimateRelativePose(const std::vector<cv::Point2d>& pts0,
                                          const std::vector<cv::Point2d>& pts1,
                                          const cv::Matx33d& K0, const cv::Matx33d& K1,
                                          const RelativePoseOptions& options) {
  options.Check();
  THROW_CHECK_EQ(pts0.size(), pts1.size());
  RelativePoseEstimate out;
  out.inliers.assign(pts0.size(), 0);
  if (pts0.size() < 5) return out;
  std::vector<cv::Point2d> n0(pts0.size()), n1(pts1.size());
  for (size_t i = 0; i < pts0.size(); ++i) {
    n0[i] = Normalise(pts0[i], K0);
    n1[i] = Normalise(pts1[i], K1);
  }
  const double mean_focal = 0.25 * (K0(0, 0) + K0(1, 1) + K1(0, 0) + K1(1, 1));
  const double thr = options.ransac_threshold_px / mean_focal;
  cv::Mat mask;
  cv::Mat E = cv::findEssentialMat(n0, n1, cv::Mat::eye(3, 3, CV_64F), cv::RANSAC,
                                   options.confidence, thr, mask);
  if (E.empty() || E.rows % 3 != 0) return out;
  int best = 0;
  for (int k = 0; k + 3 <= E.rows; k += 3) {
    cv::Mat R, t, m = mask.clone();
    const int n =
        cv::recoverPose(E.rowRange(k, k + 3), n0, n1, cv::Mat::eye(3, 3, CV_64F), R, t, 1e9, m);
    if (n > best) {
      best = n;
      out.success = true;
      out.R = cv::Matx33d(R);
      out.t = cv::Vec3d(t.at<double>(0), t.at<double>(1), t.at<double>(2));
      for (size_t i = 0; i < pts0.size(); ++i) out.inliers[i] = m.at<uchar>(int(i)) ? 1 : 0;
    }
  }
  out.num_inliers = best;
  return out;
}

double RotationErrorDeg(const cv::Matx33d& R_est, const cv::Matx33d& R_gt) {
  const double c = 0.5 * (cv::trace(R_est.t() * R_gt) - 1.0);
  return std::acos(std::clamp(c, -1.0, 1.0)) * kRadToDeg;
}

double TranslationErrorDeg(const cv::Vec3d& t_est, const cv::Vec3d& t_gt) {
  const double n = cv::norm(t_est) * cv::norm(t_gt);
  if (n <= 0) return 0.0;
  const double e = std::acos(std::clamp(t_est.dot(t_gt) / n, -1.0, 1.0)) * kRadToDeg;
  return std::min(e, 180.0 - e);
}

double RelativePoseErrorDeg(const RelativePoseEstimate& est, const cv::Matx33d& R_gt,
                            const cv::Vec3d& t_gt) {
  if (!est.success) return std::numeric_limits<double>::infinity();
  return std::max(RotationErrorDeg(est.R, R_gt), TranslationErrorDeg(est.t, t_gt));
}

std::vector<double> PoseAuc(const std::vector<double>& errors,
                            const std::vector<double>& thresholds) {
  std::vector<double> e = errors;
  for (double& v : e)
    if (std::isnan(v)) v = std::numeric_limits<double>::infinity();
  std::sort(e.begin(), e.end());
  const size_t n = e.size();
  std::vector<double> aucs;
  for (double thr : thresholds) {
    THROW_CHECK_GT(thr, 0.0);
    if (n == 0) {
      aucs.push_back(0.0);
      continue;
    }
    // Curve points (0, 0), (e_i, (i+1)/n) for e_i < thr, then (thr, last recall).
    double area = 0, prev_e = 0, prev_r = 0;
    for (size_t i = 0; i < n && e[i] < thr; ++i) {
      const double r = double(i + 1) / n;
      area += 0.5 * (prev_r + r) * (e[i] - prev_e);
      prev_e = e[i];
      prev_r = r;
    }
    area += prev_r * (thr - prev_e);
    aucs.push_back(area / thr);
  }
  return aucs;
}

}  // namespace traqpoint
