// Repeatability, localisation error and match precision against depth + pose.
#include "traqpoint/eval/keypoint_metrics.h"

#include <Eigen/LU>
#include <cmath>
#include <limits>
#include <vector>

#include "traqpoint/geometry/point_grid.h"
#include "traqpoint/util/check.h"

namespace traqpoint {
namespace {

// Depth at image pixel (x, y) of a view whose depth map may have another size; <= 0 missing.
float DepthAt(const DepthView& v, double x, double y) {
  if (v.depth.empty()) return 0.f;
  const double sx = double(v.depth.cols) / v.image.width;
  const double sy = double(v.depth.rows) / v.image.height;
  const int c = int(std::lround(x * sx - 0.5 + 0.5 * sx));
  const int r = int(std::lround(y * sy - 0.5 + 0.5 * sy));
  if (c < 0 || r < 0 || c >= v.depth.cols || r >= v.depth.rows) return 0.f;
  const float d = v.depth.at<float>(r, c);
  return std::isfinite(d) && d > 0 ? d : 0.f;
}

bool Inside(const cv::Size& s, const cv::Point2f& p) {
  return p.x >= 0 && p.y >= 0 && p.x <= s.width - 1 && p.y <= s.height - 1;
}

// The nearest keypoint of a set within `radius` px of a point, searched on a PointGrid of
// cell `radius` (3 x 3 cells around the point instead of every keypoint).
struct Nearest {
  int index = -1;
  double distance = std::numeric_limits<double>::infinity();
};
class NearestWithin {
 public:
  NearestWithin(const cv::Mat& kpts, double radius)
      : kpts_(kpts), radius_(radius), grid_(kpts, radius) {}
  Nearest Find(const cv::Point2f& p) const {
    Nearest n;
    grid_.ForEachNear(p.x, p.y, [&](int j) {
      const double ex = kpts_.at<float>(j, 0) - p.x, ey = kpts_.at<float>(j, 1) - p.y;
      const double d = std::sqrt(ex * ex + ey * ey);
      if (d < n.distance) n = {j, d};
    });
    if (n.distance > radius_) n = Nearest();
    return n;
  }

 private:
  const cv::Mat& kpts_;
  double radius_;
  PointGrid grid_;
};

}  // namespace

std::vector<GtProjection> ProjectKeypoints(const cv::Mat& keypoints, const DepthView& a,
                                           const DepthView& b, const Eigen::Matrix4d& b_from_a,
                                           double depth_tolerance) {
  THROW_CHECK(keypoints.empty() || (keypoints.cols == 2 && keypoints.type() == CV_32F),
              "keypoints must be [N,2] CV_32F");
  THROW_CHECK(a.image.area() > 0 && b.image.area() > 0, "DepthView without an image size");
  THROW_CHECK(a.depth.empty() || a.depth.type() == CV_32F, "depth maps must be CV_32F");
  THROW_CHECK(b.depth.empty() || b.depth.type() == CV_32F, "depth maps must be CV_32F");
  const Eigen::Matrix3d Ka_inv = a.K.inverse();
  std::vector<GtProjection> out(keypoints.rows);
  for (int i = 0; i < keypoints.rows; ++i) {
    const double x = keypoints.at<float>(i, 0), y = keypoints.at<float>(i, 1);
    const float z = DepthAt(a, x, y);
    if (z <= 0) continue;  // kNoDepth
    const Eigen::Vector3d pa = Ka_inv * Eigen::Vector3d(x, y, 1.0) * double(z);
    const Eigen::Vector3d pb = b_from_a.topLeftCorner<3, 3>() * pa + b_from_a.topRightCorner<3, 1>();
    GtProjection& g = out[i];
    g.status = GtStatus::kOutside;
    if (pb.z() <= 1e-6) continue;
    const Eigen::Vector3d q = b.K * pb;
    g.uv = cv::Point2f(float(q.x() / q.z()), float(q.y() / q.z()));
    if (!Inside(b.image, g.uv)) continue;
    const float zb = DepthAt(b, g.uv.x, g.uv.y);
    g.status = zb > 0 && std::abs(pb.z() - zb) / zb > depth_tolerance ? GtStatus::kOccluded
                                                                      : GtStatus::kVisible;
  }
  return out;
}

KeypointGtMetrics ComputeKeypointGtMetrics(const Features& f0, const Features& f1,
                                           const Matches& matches, const DepthView& v0,
                                           const DepthView& v1, const Eigen::Matrix4d& T_0to1,
                                           double threshold) {
  THROW_CHECK_GT(threshold, 0.0, "threshold");
  THROW_CHECK(matches.matches0.size() == size_t(f0.size()),
              "matches0 must have one entry per keypoint of image 0");
  const auto p01 = ProjectKeypoints(f0.keypoints, v0, v1, T_0to1);
  const Eigen::Matrix4d T_1to0 = T_0to1.inverse();
  const auto p10 = ProjectKeypoints(f1.keypoints, v1, v0, T_1to0);
  KeypointGtMetrics m;
  int repeated = 0;
  double dist_sum = 0;
  auto repeat = [&](const std::vector<GtProjection>& proj, const cv::Mat& other) {
    const NearestWithin nearest(other, threshold);
    for (const auto& g : proj) {
      if (g.status != GtStatus::kVisible) continue;
      ++m.visible;
      const Nearest n = nearest.Find(g.uv);
      if (n.index >= 0) {
        ++repeated;
        dist_sum += n.distance;
      }
    }
  };
  repeat(p01, f1.keypoints);
  repeat(p10, f0.keypoints);
  if (m.visible > 0) m.repeatability = double(repeated) / m.visible;
  if (repeated > 0) m.localization_error = dist_sum / repeated;
  int correct = 0;
  for (size_t i = 0; i < matches.matches0.size(); ++i) {
    const int j = matches.matches0[i];
    if (j < 0) continue;
    const GtProjection& g = p01[i];
    if (g.status == GtStatus::kOutside) {
      ++m.judged_matches;  // its true position is not in image 1: the match is wrong
    } else if (g.status == GtStatus::kVisible) {
      ++m.judged_matches;
      const double dx = f1.keypoints.at<float>(j, 0) - g.uv.x;
      const double dy = f1.keypoints.at<float>(j, 1) - g.uv.y;
      correct += std::sqrt(dx * dx + dy * dy) <= threshold;
    }
  }
  if (m.judged_matches > 0) m.match_precision = double(correct) / m.judged_matches;
  return m;
}

}  // namespace traqpoint
