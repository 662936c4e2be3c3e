// Checks of the geometry conventions on real data: GT relative poses vs essential matrices
// from SIFT matches (KITTI), and depth reprojection vs SIFT matches (RGB-D with poses).
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "traqpoint/data/readers.h"
#include "traqpoint/util/json.h"

namespace traqpoint {

struct SiftMatchOptions {
  int max_features = 4000;
  double ratio = 0.8;  // Lowe's ratio test
  bool Check() const;
};

struct KittiCheckOptions {
  KittiOptions kitti;       // images, poses, intrinsics
  int gap = 5;              // frame i vs frame i + gap
  double ransac_px = 1.0;   // essential-matrix RANSAC threshold in pixels
  SiftMatchOptions sift;
  bool Check() const;
};

struct RelativePoseCheck {
  std::string frame0, frame1;
  int matches = 0, inliers = 0;
  double rotation_error_deg = 0;      // GT relative rotation vs recovered R
  double translation_error_deg = 0;   // direction, sign-agnostic
  double gt_rotation_deg = 0;         // magnitude of the GT relative rotation
};

struct KittiCheckResult {
  std::vector<RelativePoseCheck> pairs;
  double max_rotation_error_deg = 0, median_rotation_error_deg = 0;
  double median_translation_error_deg = 0;
  Json ToJson() const;
};

// For each frame i with a frame i + gap: SIFT + ratio test, essential matrix (RANSAC) and
// recoverPose, compared with Relative(T_i, T_{i+gap}) of the GT trajectory.
KittiCheckResult CheckKittiRelativePoses(const KittiCheckOptions& options);

// An RGB-D folder with color/<k>.png, depth/<k>.pgm|png (16-bit), pose.txt (one line
// "tx ty tz qx qy qz qw" camera-to-world per frame, k = 1..N), e.g. slambook2 ch5/rgbd.
struct RgbdCheckOptions {
  std::filesystem::path dir;
  double depth_scale = 1000.0;  // raw units per metre
  double fx = 518.0, fy = 519.0, cx = 325.5, cy = 253.5;  // slambook2 joinMap.cpp
  bool all_pairs = true;        // every pair i < j (else consecutive only)
  double inlier_px = 5.0;       // matches with error below this count as consistent
  SiftMatchOptions sift;
  bool Check() const;
};

struct ReprojectionCheck {
  std::string frame0, frame1;
  int matches = 0, with_depth = 0;
  double median_error_px = 0;
  double fraction_below_inlier_px = 0;
  // Diagnostics: the same errors with the poses read as world-to-camera (the other
  // convention), and with the relative pose re-estimated by PnP-RANSAC from the matches
  // (how far the given poses are from the best rigid motion of this data).
  double median_error_px_inverted_poses = 0;
  double median_error_px_pnp = 0;
  double pnp_rotation_diff_deg = 0, pnp_translation_diff_m = 0;
  int pnp_inliers = 0;
};

struct RgbdCheckResult {
  std::vector<ReprojectionCheck> pairs;
  double median_error_px = 0;  // median over all matches with depth of all pairs
  Json ToJson() const;
};

// Unprojects frame-i SIFT keypoints with frame-i depth, moves them with the given poses into
// frame j and measures the distance to the matched frame-j keypoints.
RgbdCheckResult CheckRgbdReprojection(const RgbdCheckOptions& options);

}  // namespace traqpoint
