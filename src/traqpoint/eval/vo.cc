// Monocular VO integration (essential matrix + GT scale) and x-z trajectory errors.
#include "traqpoint/eval/vo.h"

#include <algorithm>
#include <cmath>

#include "traqpoint/util/check.h"

namespace traqpoint {

bool VoOptions::Check() const {
  pose.Check();
  if (min_inliers < 5) THROW_USER_ERROR("vo min_inliers must be >= 5, got ", min_inliers);
  return true;
}

VoResult RunMonoVo(
    const std::vector<std::pair<std::vector<cv::Point2d>, std::vector<cv::Point2d>>>& matches,
    const cv::Matx33d& K, const std::vector<CameraToWorld>& gt, const VoOptions& options) {
  options.Check();
  THROW_CHECK_EQ(matches.size() + 1, gt.size(), "one match set per consecutive frame pair");
  VoResult out;
  out.poses.push_back(gt[0]);
  // Relative motion cam_{k-1} -> cam_k: x_k = R x_{k-1} + t (t unit length).
  cv::Matx33d R_prev = cv::Matx33d::eye();
  cv::Vec3d t_prev(0, 0, 0);
  for (size_t k = 1; k < gt.size(); ++k) {
    const auto& [p0, p1] = matches[k - 1];
    const RelativePoseEstimate est = EstimateRelativePose(p0, p1, K, K, options.pose);
    cv::Matx33d R = R_prev;
    cv::Vec3d t = t_prev;
    if (est.success && est.num_inliers >= options.min_inliers) {
      R = est.R;
      t = est.t;
    } else {
      ++out.failed_steps;
    }
    out.step_inliers.push_back(est.success ? est.num_inliers : 0);
    const double scale = cv::norm(gt[k].c - gt[k - 1].c);
    const CameraToWorld& prev = out.poses.back();
    // Camera k's centre in camera k-1's frame is -R^T t.
    CameraToWorld cur;
    cur.R = prev.R * R.t();
    const cv::Vec3d dir = -(R.t() * t);
    const double n = cv::norm(dir);
    cur.c = prev.c + (n > 0 ? scale / n : 0.0) * (prev.R * dir);
    out.poses.push_back(cur);
    R_prev = R;
    t_prev = t;
  }
  return out;
}

TrajectoryErrors CompareTrajectories(const std::vector<CameraToWorld>& est,
                                     const std::vector<CameraToWorld>& gt) {
  THROW_CHECK_EQ(est.size(), gt.size());
  THROW_CHECK_GE(est.size(), size_t(1));
  TrajectoryErrors e;
  for (size_t i = 0; i < est.size(); ++i) {
    const double d = std::hypot(est[i].c[0] - gt[i].c[0], est[i].c[2] - gt[i].c[2]);
    e.position_errors.push_back(d);
    e.rotation_errors_deg.push_back(RotationErrorDeg(est[i].R, gt[i].R));
    e.ate += d;
    e.mte = std::max(e.mte, d);
    e.rotation_error_deg += e.rotation_errors_deg.back();
    if (i > 0) {
      const cv::Matx33d rel_est = est[i - 1].R.t() * est[i].R;
      const cv::Matx33d rel_gt = gt[i - 1].R.t() * gt[i].R;
      e.rel_rotation_error_deg += RotationErrorDeg(rel_est, rel_gt);
    }
  }
  e.ate /= est.size();
  e.rotation_error_deg /= est.size();
  if (est.size() > 1) e.rel_rotation_error_deg /= (est.size() - 1);
  return e;
}

}  // namespace traqpoint
