// `traqpoint eval stereo`: match precision on a rectified stereo pair with a ground-truth
// disparity map of the left image (Middlebury layout, e.g. opencv_samples' aloeL/aloeR/aloeGT).
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "traqpoint/eval/benchmark.h"

namespace traqpoint {

struct StereoBenchmarkOptions {
  std::filesystem::path left, right, disparity;  // disparity: PNG of the left image, 0 = unknown
  double disparity_scale = 1.0;  // pixels per stored unit (Middlebury 8-bit: 1; 16-bit: 1/256)
  std::vector<std::string> methods{"sift"};
  std::string matcher;  // "" = each method's default
  RefineOptions refine;  // match refinement of TraqPoint methods (off: radius 0)
  int max_keypoints = 4096;
  int resize = 0;       // > 0: long side in pixels (disparity scaled with it); 0 keeps the size
  std::filesystem::path out;
  bool Check() const;
  Json ToJson() const;
};

// A match (xl, yl) -> (xr, yr) is judged against the disparity d at the left keypoint's
// nearest pixel: its error is the distance of (xr, yr) from (xl - d, yl). Matches at pixels
// without a disparity are not judged. Metrics per method: prec@1px, prec@3px, prec@5px (% of
// the judged matches within the threshold), correct@3px (their count), mean_error (px, each
// error capped at 100), num_keypoints, num_matches, judged (% of matches with a disparity).
// Two more split a match's error between detector and matcher: repeat@1px / repeat@3px (% of
// the left keypoints with a disparity that have a right keypoint within 1 / 3 px of their
// true position) and near_miss_no_partner (% of the judged matches off by 1-3 px for which
// no right keypoint lay within 1 px of the truth: the detector's miss, not the matcher's).
// For dense methods (TraqPoint models), oracle_prec@1px / oracle_prec@3px / oracle_matches
// repeat the matching with a right keypoint added at the true position of every left keypoint
// with a disparity (described on the right image's dense map; the method's own right
// keypoints stay as distractors): what descriptor and matcher give if the detector repeated
// every point. NaN for the baselines.
// Writes out/<method>.png, the matches coloured by the 3 px threshold.
Json RunStereoBenchmark(const StereoBenchmarkOptions& options);

// Error of each match against the disparity map (CV_32F, pixels; NaN where unknown or the
// left keypoint is outside the map), in the order of mp.
std::vector<double> StereoMatchErrors(const MatchedPoints& mp, const cv::Mat& disparity);

// For each left keypoint (kp0 [N,2] CV_32F), the distance from its true right position
// (x - d, y) to the nearest right keypoint (kp1 [M,2]): NaN without a disparity (as
// StereoMatchErrors), +infinity when no right keypoint is within kPartnerSearchRadius.
constexpr double kPartnerSearchRadius = 5.0;
std::vector<double> StereoPartnerDistances(const cv::Mat& kp0, const cv::Mat& kp1,
                                           const cv::Mat& disparity);

// The true right positions (x - d, y) [K,2] CV_32F of the left keypoints kp0 [N,2] that have
// a disparity and land right of the right image's left border, in the order of kp0.
cv::Mat StereoTruePositions(const cv::Mat& kp0, const cv::Mat& disparity);

}  // namespace traqpoint
