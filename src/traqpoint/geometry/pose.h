// Rigid transforms with one convention (cam_from_world) and pose-error metrics.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace traqpoint {

// A rigid transform b_from_a: x_b = R * x_a + t. Camera poses are always cam_from_world
// (x_cam = R * x_world + t), so the camera centre in world coordinates is -R^T t.
struct Rigid3d {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();

  Rigid3d() = default;
  Rigid3d(const Eigen::Matrix3d& R_, const Eigen::Vector3d& t_) : R(R_), t(t_) {}
  // From a 4x4 (or the top 3x4 of it) matrix. Re-orthonormalises nothing: callers pass
  // rigid matrices (the readers check).
  static Rigid3d FromMatrix(const Eigen::Matrix4d& m);
  static Rigid3d FromMatrix34(const Eigen::Matrix<double, 3, 4>& m);
  // From a unit quaternion (w, x, y, z) and a translation.
  static Rigid3d FromQuaternion(const Eigen::Quaterniond& q, const Eigen::Vector3d& t);

  Eigen::Matrix4d Matrix() const;
  Eigen::Vector3d Apply(const Eigen::Vector3d& x) const { return R * x + t; }
  Rigid3d Inverse() const { return {R.transpose(), -R.transpose() * t}; }
  // Camera centre in the source frame (world for a cam_from_world pose).
  Eigen::Vector3d center() const { return -R.transpose() * t; }
};

// Composition: (c_from_b * b_from_a) = c_from_a.
inline Rigid3d operator*(const Rigid3d& c_from_b, const Rigid3d& b_from_a) {
  return {c_from_b.R * b_from_a.R, c_from_b.R * b_from_a.t + c_from_b.t};
}
inline Rigid3d Compose(const Rigid3d& c_from_b, const Rigid3d& b_from_a) {
  return c_from_b * b_from_a;
}

// Relative pose b_from_a from two cam_from_world poses: maps camera-a coordinates to
// camera-b coordinates (= T_0to1 of ScanNet/LoFTR with a = 0, b = 1).
inline Rigid3d Relative(const Rigid3d& a_cam_from_world, const Rigid3d& b_cam_from_world) {
  return b_cam_from_world * a_cam_from_world.Inverse();
}

// Angle of R_a^T R_b in degrees (in [0, 180]).
double RotationErrorDeg(const Eigen::Matrix3d& R_a, const Eigen::Matrix3d& R_b);
// Angle between two translation directions in degrees. With ignore_sign (the benchmark
// convention for essential-matrix poses, whose scale and sign are unknown) returns
// min(e, 180 - e). Returns 180 when either vector is zero.
double TranslationAngleErrorDeg(const Eigen::Vector3d& t_a, const Eigen::Vector3d& t_b,
                                bool ignore_sign = true);
// max(rotation error, translation-direction error), the relative-pose benchmark error.
double PoseErrorDeg(const Rigid3d& estimate, const Rigid3d& truth, bool ignore_sign = true);

}  // namespace traqpoint
