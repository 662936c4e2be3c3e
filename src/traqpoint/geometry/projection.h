// Depth-based geometry between two views: projection, visibility, co-visibility overlap and
// ground-truth correspondences for stage-1 training (torch-free, doubles).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "traqpoint/geometry/camera.h"
#include "traqpoint/geometry/pose.h"

namespace traqpoint {

// Depth at the nearest pixel of `px` (0 outside the map or invalid). depth is CV_32F metres.
double DepthAtNearest(const cv::Mat& depth, const Eigen::Vector2d& px);
// Bilinear depth, using only valid (> 0) neighbours; 0 if none is valid.
double DepthAtBilinear(const cv::Mat& depth, const Eigen::Vector2d& px);

// Pixel in view b of pixel `px_a` of view a with z-depth `depth_a`; returns false when the
// point lies behind camera b. *z_b receives the point's depth in view b.
bool ProjectToView(const Eigen::Vector2d& px_a, double depth_a, const Camera& cam_a,
                   const Camera& cam_b, const Rigid3d& b_from_a, Eigen::Vector2d* px_b,
                   double* z_b);

struct VisibilityOptions {
  // Relative depth consistency: visible only if |z_proj - z_t| / z_t < this (DESIGN.md §4).
  double max_relative_depth_error = 0.2;
  // A projected point whose target depth is missing (0) passes (the reference's choice).
  bool pass_when_target_depth_missing = true;
  // A reference pixel without valid depth is treated as not visible. The reference code
  // lets such points through (they project to the principal point): parity mode only.
  bool pass_when_reference_depth_missing = false;
  // Projected point must lie at least this far inside the target image (px; 0 = pixel
  // centres in [0, w-1]).
  double border_margin = 0.0;
  bool Check() const;
};

struct Visibility {
  bool visible = false;
  bool in_bounds = false;
  bool depth_consistent = false;
  Eigen::Vector2d px_target{0, 0};  // projected pixel in the target view
  double z_projected = 0;           // depth of the point in the target camera
  double z_target = 0;              // target depth map at the projected pixel (nearest)
};

// Visibility of reference pixel `px_ref` (integer pixel; its depth is read at the nearest
// pixel of depth_ref) in the target view.
Visibility CheckVisibility(const Eigen::Vector2d& px_ref, const cv::Mat& depth_ref,
                           const Camera& cam_ref, const cv::Mat& depth_tgt,
                           const Camera& cam_tgt, const Rigid3d& tgt_from_ref,
                           const VisibilityOptions& options = {});

struct OverlapOptions {
  VisibilityOptions visibility;
  int grid_step = 8;  // sample every grid_step-th pixel in x and y
  bool Check() const;
};

// Co-visibility overlap a -> b: fraction of valid-depth pixels of view a (sampled on a grid)
// that are visible in view b. 0 when view a has no valid depth.
double Overlap(const cv::Mat& depth_a, const Camera& cam_a, const cv::Mat& depth_b,
               const Camera& cam_b, const Rigid3d& b_from_a, const OverlapOptions& options = {});
// min(Overlap(a->b), Overlap(b->a)): a pair is only as co-visible as its weaker direction.
double SymmetricOverlap(const cv::Mat& depth_a, const Camera& cam_a, const cv::Mat& depth_b,
                        const Camera& cam_b, const Rigid3d& b_from_a,
                        const OverlapOptions& options = {});

struct CorrespondenceOptions {
  int stride = 4;                  // coarse grid stride in px (descriptor map at stride 4)
  double max_error_coarse = 1.5;   // mutual reprojection error bound, in coarse px
  int max_count = 10000;           // cap: random subsample (seeded) beyond it
  uint64_t seed = 0;               // subsample seed
  VisibilityOptions visibility;    // also require depth consistency and bounds in view 1
  bool Check() const;
};

// A ground-truth match: pixel in view 0 (a stride grid point) and its exact projection in
// view 1 (sub-pixel), plus their coarse-grid cell indices (row-major y * grid_w + x).
struct Correspondence {
  Eigen::Vector2d px0, px1;
  int cell0 = 0, cell1 = 0;
  double error = 0;  // mutual reprojection error in full-resolution px
};

// Stage-1 ground truth: view-0 grid points at (stride * j + stride / 2, stride * i +
// stride / 2) (integer pixels, so their depth is exact) with valid depth are projected into
// view 1; the match is kept when the point is visible there and, unprojecting view 1's
// depth at the projection (nearest pixel) back into view 0, lands within
// max_error_coarse * stride px of the start. Order is by cell0; capped by random subsample.
std::vector<Correspondence> GroundTruthCorrespondences(const cv::Mat& depth0, const Camera& cam0,
                                                       const cv::Mat& depth1, const Camera& cam1,
                                                       const Rigid3d& cam1_from_cam0,
                                                       const CorrespondenceOptions& options = {});

}  // namespace traqpoint
