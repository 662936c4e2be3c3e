// Detector and matcher quality against ground-truth geometry (depth + pose), for pairs whose
// depth is known (generated scenes, MegaDepth): the classic repeatability and localisation
// error of a detector, and the precision of its matches. A keypoint's ground-truth position in
// the other image is its depth back-projected and reprojected with the relative pose.
#pragma once

#include <opencv2/core.hpp>

#include <Eigen/Core>
#include <vector>

#include "traqpoint/features/types.h"

namespace traqpoint {

// One image of a pair as the metrics see it.
struct DepthView {
  cv::Mat depth;      // CV_32F metres, <= 0 = missing; any size (scaled to the image)
  cv::Size image;     // the size the keypoints live in
  Eigen::Matrix3d K;  // intrinsics of that image
};

// Where a keypoint of view a lands in view b.
enum class GtStatus {
  kNoDepth,   // no depth in view a: unknown
  kOutside,   // projects behind b's camera or outside b's image: it cannot be seen in b
  kOccluded,  // b's depth there disagrees (relative difference > depth_tolerance): unknown
  kVisible,   // `uv` is its true position in b
};
struct GtProjection {
  GtStatus status = GtStatus::kNoDepth;
  cv::Point2f uv;
};
// keypoints [N,2] CV_32F of view a; b_from_a maps a-camera to b-camera coordinates. Depth is
// read at the nearest depth pixel; b's depth missing at the projection counts as visible.
std::vector<GtProjection> ProjectKeypoints(const cv::Mat& keypoints, const DepthView& a,
                                           const DepthView& b, const Eigen::Matrix4d& b_from_a,
                                           double depth_tolerance = 0.1);

struct KeypointGtMetrics {
  // Repeatability at `threshold` px (SuperPoint's definition, both directions pooled): the
  // fraction of keypoints visible in the other view that have a keypoint of that view within
  // the threshold. -1 when no keypoint is visible in the other view.
  double repeatability = -1;
  // Mean distance to that nearest keypoint, over the repeated ones (px). -1 when none.
  double localization_error = -1;
  // Matches whose keypoint 0 has a known fate (visible or outside): the fraction that land
  // within the threshold of the true position. A match of a keypoint that leaves image 1 is
  // wrong. -1 when there is no such match.
  double match_precision = -1;
  int visible = 0;        // keypoints visible in the other view (both directions)
  int judged_matches = 0; // matches that entered match_precision
};
KeypointGtMetrics ComputeKeypointGtMetrics(const Features& f0, const Features& f1,
                                           const Matches& matches, const DepthView& v0,
                                           const DepthView& v1, const Eigen::Matrix4d& T_0to1,
                                           double threshold = 3.0);

}  // namespace traqpoint
