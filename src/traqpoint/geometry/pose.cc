// Rigid transform construction and angular pose errors.
#include "traqpoint/geometry/pose.h"

#include <algorithm>
#include <cmath>

namespace traqpoint {
namespace {
constexpr double kRadToDeg = 180.0 / M_PI;
}

Rigid3d Rigid3d::FromMatrix(const Eigen::Matrix4d& m) {
  return {m.topLeftCorner<3, 3>(), m.topRightCorner<3, 1>()};
}

Rigid3d Rigid3d::FromMatrix34(const Eigen::Matrix<double, 3, 4>& m) {
  return {m.leftCols<3>(), m.col(3)};
}

Rigid3d Rigid3d::FromQuaternion(const Eigen::Quaterniond& q, const Eigen::Vector3d& t) {
  return {q.normalized().toRotationMatrix(), t};
}

Eigen::Matrix4d Rigid3d::Matrix() const {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = R;
  m.topRightCorner<3, 1>() = t;
  return m;
}

double RotationErrorDeg(const Eigen::Matrix3d& R_a, const Eigen::Matrix3d& R_b) {
  const double c = std::clamp(((R_a.transpose() * R_b).trace() - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c) * kRadToDeg;
}

double TranslationAngleErrorDeg(const Eigen::Vector3d& t_a, const Eigen::Vector3d& t_b,
                                bool ignore_sign) {
  const double na = t_a.norm(), nb = t_b.norm();
  if (na == 0.0 || nb == 0.0) return 180.0;
  const double c = std::clamp(t_a.dot(t_b) / (na * nb), -1.0, 1.0);
  const double e = std::acos(c) * kRadToDeg;
  return ignore_sign ? std::min(e, 180.0 - e) : e;
}

double PoseErrorDeg(const Rigid3d& estimate, const Rigid3d& truth, bool ignore_sign) {
  return std::max(RotationErrorDeg(estimate.R, truth.R),
                  TranslationAngleErrorDeg(estimate.t, truth.t, ignore_sign));
}

}  // namespace traqpoint
