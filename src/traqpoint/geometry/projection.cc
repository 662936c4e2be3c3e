// Depth projection, visibility, overlap and ground-truth correspondences.
#include "traqpoint/geometry/projection.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>

#include "traqpoint/util/check.h"

namespace traqpoint {

double DepthAtNearest(const cv::Mat& depth, const Eigen::Vector2d& px) {
  if (depth.empty()) return 0.0;
  const int x = static_cast<int>(std::lround(px.x()));
  const int y = static_cast<int>(std::lround(px.y()));
  if (x < 0 || y < 0 || x >= depth.cols || y >= depth.rows) return 0.0;
  const float d = depth.at<float>(y, x);
  return std::isfinite(d) && d > 0.f ? d : 0.0;
}

double DepthAtBilinear(const cv::Mat& depth, const Eigen::Vector2d& px) {
  if (depth.empty()) return 0.0;
  const int x0 = static_cast<int>(std::floor(px.x()));
  const int y0 = static_cast<int>(std::floor(px.y()));
  const double ax = px.x() - x0, ay = px.y() - y0;
  double sum = 0, wsum = 0;
  for (int dy = 0; dy < 2; ++dy) {
    for (int dx = 0; dx < 2; ++dx) {
      const int x = x0 + dx, y = y0 + dy;
      if (x < 0 || y < 0 || x >= depth.cols || y >= depth.rows) continue;
      const float d = depth.at<float>(y, x);
      if (!(std::isfinite(d) && d > 0.f)) continue;
      const double w = (dx ? ax : 1 - ax) * (dy ? ay : 1 - ay);
      sum += w * d;
      wsum += w;
    }
  }
  return wsum > 1e-12 ? sum / wsum : 0.0;
}

bool ProjectToView(const Eigen::Vector2d& px_a, double depth_a, const Camera& cam_a,
                   const Camera& cam_b, const Rigid3d& b_from_a, Eigen::Vector2d* px_b,
                   double* z_b) {
  const Eigen::Vector3d p_b = b_from_a.Apply(cam_a.Unproject(px_a, depth_a));
  *z_b = p_b.z();
  if (p_b.z() <= 1e-9) return false;
  *px_b = cam_b.Project(p_b);
  return true;
}

bool VisibilityOptions::Check() const {
  THROW_CHECK_GT(max_relative_depth_error, 0.0);
  return true;
}

bool OverlapOptions::Check() const {
  visibility.Check();
  THROW_CHECK_GE(grid_step, 1);
  return true;
}

bool CorrespondenceOptions::Check() const {
  visibility.Check();
  THROW_CHECK_GE(stride, 1);
  THROW_CHECK_GT(max_error_coarse, 0.0);
  THROW_CHECK_GE(max_count, 1);
  return true;
}

Visibility CheckVisibility(const Eigen::Vector2d& px_ref, const cv::Mat& depth_ref,
                           const Camera& cam_ref, const cv::Mat& depth_tgt,
                           const Camera& cam_tgt, const Rigid3d& tgt_from_ref,
                           const VisibilityOptions& options) {
  Visibility v;
  double d_ref = DepthAtNearest(depth_ref, px_ref);
  if (d_ref <= 0) {
    if (!options.pass_when_reference_depth_missing) return v;
    // Reference quirk: a zero depth unprojects to the camera centre, which projects to the
    // principal point of the target (translation ignored) and counts as visible.
    v.px_target = {cam_tgt.cx, cam_tgt.cy};
    v.in_bounds = v.depth_consistent = v.visible = true;
    return v;
  }
  if (!ProjectToView(px_ref, d_ref, cam_ref, cam_tgt, tgt_from_ref, &v.px_target,
                     &v.z_projected))
    return v;
  v.in_bounds = cam_tgt.InBounds(v.px_target, options.border_margin);
  if (!v.in_bounds) return v;
  v.z_target = DepthAtNearest(depth_tgt, v.px_target);
  if (v.z_target <= 0) {
    v.depth_consistent = options.pass_when_target_depth_missing;
  } else {
    v.depth_consistent = std::abs(v.z_projected - v.z_target) / v.z_target <
                         options.max_relative_depth_error;
  }
  v.visible = v.in_bounds && v.depth_consistent;
  return v;
}

double Overlap(const cv::Mat& depth_a, const Camera& cam_a, const cv::Mat& depth_b,
               const Camera& cam_b, const Rigid3d& b_from_a, const OverlapOptions& options) {
  options.Check();
  VisibilityOptions vis = options.visibility;
  vis.pass_when_reference_depth_missing = false;  // overlap counts valid pixels only
  int64_t valid = 0, visible = 0;
  const int off = options.grid_step / 2;
  for (int y = off; y < depth_a.rows; y += options.grid_step) {
    for (int x = off; x < depth_a.cols; x += options.grid_step) {
      const float d = depth_a.at<float>(y, x);
      if (!(std::isfinite(d) && d > 0.f)) continue;
      ++valid;
      visible += CheckVisibility({x, y}, depth_a, cam_a, depth_b, cam_b, b_from_a, vis).visible;
    }
  }
  return valid ? static_cast<double>(visible) / valid : 0.0;
}

double SymmetricOverlap(const cv::Mat& depth_a, const Camera& cam_a, const cv::Mat& depth_b,
                        const Camera& cam_b, const Rigid3d& b_from_a,
                        const OverlapOptions& options) {
  return std::min(Overlap(depth_a, cam_a, depth_b, cam_b, b_from_a, options),
                  Overlap(depth_b, cam_b, depth_a, cam_a, b_from_a.Inverse(), options));
}

std::vector<Correspondence> GroundTruthCorrespondences(const cv::Mat& depth0, const Camera& cam0,
                                                       const cv::Mat& depth1, const Camera& cam1,
                                                       const Rigid3d& cam1_from_cam0,
                                                       const CorrespondenceOptions& options) {
  options.Check();
  const int s = options.stride;
  const int gw0 = cam0.width / s, gh0 = cam0.height / s;
  const int gw1 = cam1.width / s, gh1 = cam1.height / s;
  const Rigid3d cam0_from_cam1 = cam1_from_cam0.Inverse();
  const double max_err = options.max_error_coarse * s;
  VisibilityOptions vis = options.visibility;
  vis.pass_when_reference_depth_missing = false;
  std::vector<Correspondence> out;
  for (int i = 0; i < gh0; ++i) {
    for (int j = 0; j < gw0; ++j) {
      const Eigen::Vector2d px0(s * j + s / 2, s * i + s / 2);
      const Visibility v = CheckVisibility(px0, depth0, cam0, depth1, cam1, cam1_from_cam0, vis);
      if (!v.visible || v.z_target <= 0) continue;  // mutual check needs view-1 depth
      Eigen::Vector2d back;
      double z0;
      if (!ProjectToView(v.px_target, v.z_target, cam1, cam0, cam0_from_cam1, &back, &z0))
        continue;
      const double err = (back - px0).norm();
      if (err >= max_err) continue;
      const int cx = std::clamp(static_cast<int>(std::floor((v.px_target.x() + 0.5) / s)), 0, gw1 - 1);
      const int cy = std::clamp(static_cast<int>(std::floor((v.px_target.y() + 0.5) / s)), 0, gh1 - 1);
      out.push_back({px0, v.px_target, i * gw0 + j, cy * gw1 + cx, err});
    }
  }
  if (static_cast<int>(out.size()) > options.max_count) {
    std::vector<size_t> idx(out.size());
    std::iota(idx.begin(), idx.end(), 0);
    std::mt19937_64 rng(options.seed);
    std::shuffle(idx.begin(), idx.end(), rng);
    idx.resize(options.max_count);
    std::sort(idx.begin(), idx.end());
    std::vector<Correspondence> kept;
    kept.reserve(idx.size());
    for (size_t k : idx) kept.push_back(out[k]);
    out.swap(kept);
  }
  return out;
}

}  // namespace traqpoint
