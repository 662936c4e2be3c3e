// Monocular visual odometry with GT scale, and trajectory metrics on the x-z plane (torch-free).
#pragma once

#include <opencv2/core.hpp>
#include <vector>

#include "traqpoint/eval/pose_metrics.h"

namespace traqpoint {

// Camera-to-world pose: X_world = R * X_cam + c (c = camera centre), as KITTI/TUM GT files.
struct CameraToWorld {
  cv::Matx33d R = cv::Matx33d::eye();
  cv::Vec3d c{0, 0, 0};
};

struct VoOptions {
  RelativePoseOptions pose{1.0, 0.999};  // essential matrix between consecutive frames (px)
  int min_inliers = 8;  // fewer inliers: the step fails and the previous motion is repeated
  bool Check() const;
};

struct VoResult {
  std::vector<CameraToWorld> poses;  // one per frame; poses[0] = gt[0]
  std::vector<int> step_inliers;     // per step k (frame k-1 -> k), index k-1
  int failed_steps = 0;
};

// Integrates frame-to-frame essential-matrix motion: step k uses matches[k-1] (pixels in frame
// k-1, pixels in frame k), the rotation and translation direction from recoverPose, and the
// length of the step from the GT (|c_gt[k] - c_gt[k-1]|, the classic monocular-VO protocol),
// starting from gt[0]. Failed steps repeat the previous relative motion (scaled by the GT).
VoResult RunMonoVo(
    const std::vector<std::pair<std::vector<cv::Point2d>, std::vector<cv::Point2d>>>& matches,
    const cv::Matx33d& K, const std::vector<CameraToWorld>& gt, const VoOptions& options = {});

struct TrajectoryErrors {
  double ate = 0;                           // mean over frames of |(x, z)_est - (x, z)_gt| (metres)
  double mte = 0;                           // max over frames of the same distance
  double rotation_error_deg = 0;            // mean over frames of angle(R_est^T R_gt)
  double rel_rotation_error_deg = 0;        // mean over steps of the relative-rotation error
  std::vector<double> position_errors;      // per frame, x-z plane
  std::vector<double> rotation_errors_deg;  // per frame, absolute
};

// est and gt must have the same length (>= 1).
TrajectoryErrors CompareTrajectories(const std::vector<CameraToWorld>& est,
                                     const std::vector<CameraToWorld>& gt);

}  // namespace traqpoint
