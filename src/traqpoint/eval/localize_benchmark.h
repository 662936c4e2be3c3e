// `traqpoint eval localize`: PnP localisation of query images against a COLMAP model built
// from the database images with the same features (the C++ stand-in for hloc/Aachen).
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "traqpoint/eval/benchmark.h"
#include "traqpoint/eval/colmap_sfm.h"
#include "traqpoint/eval/vo.h"

namespace traqpoint {

// Similarity X_b = s R X_a + t (Umeyama) mapping points a onto points b; needs >= 3 points.
struct Similarity3 {
  double s = 1;
  cv::Matx33d R = cv::Matx33d::eye();
  cv::Vec3d t{0, 0, 0};
  cv::Vec3d Apply(const cv::Vec3d& x) const { return s * (R * x) + t; }
};
Similarity3 AlignSimilarity(const std::vector<cv::Vec3d>& a, const std::vector<cv::Vec3d>& b);

struct LocalizeBenchmarkOptions {
  // The sequence (same layouts as eval vo: kitti / tum / frames, with GT poses). Every
  // query_every-th frame (offset 1) is a query, the others are database images.
  std::string layout = "kitti";
  std::filesystem::path images, poses, calib, frames, tum_root;
  double fx = 0, fy = 0, cx = 0, cy = 0;
  int query_every = 2;
  int max_frames = 0;
  int db_window = 0;  // > 0: database pairs only between images at most this far apart
  std::vector<std::string> methods{"sift"};
  std::string matcher;
  int max_keypoints = 4096;
  float score_threshold = 0.0f;
  int nms_radius = 2;  // TraqPoint's NMS window radius (ExtractorOptions::nms_radius)
  double pnp_threshold_px = 8.0;  // solvePnPRansac reprojection threshold
  int min_inliers = 12;           // fewer: the query is not localised
  ColmapRunOptions colmap;
  std::filesystem::path out;
  bool Check() const;
  Json ToJson() const;
};

// Metrics: localized (%), acc@0.25m,2deg / acc@0.5m,5deg / acc@1m,10deg (% of queries),
// median_t_err (m), median_r_err (deg), mean_inliers, registered_db, num_queries.
Json RunLocalizeBenchmark(const LocalizeBenchmarkOptions& options);

}  // namespace traqpoint
