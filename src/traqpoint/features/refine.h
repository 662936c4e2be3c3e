// Match refinement on a dense descriptor map (torch-free): each matched keypoint of image 1
// moves to the point near it whose descriptor is most similar to its match's in image 0.
#pragma once

#include <functional>
#include <string>

#include "traqpoint/features/types.h"

namespace traqpoint {

struct ExtractorOptions;

struct RefineOptions {
  float radius = 0.0f;  // px around the matched keypoint of image 1; 0 = off
  float step = 1.0f;    // px between candidate points (a square grid of them)
  // Photometric refinement (any method, after the one above): each matched keypoint of image
  // 1 moves to where pyramidal Lucas-Kanade tracks its match of image 0, starting from where
  // it is. flow_window is the side of the square LK window in px (odd, 0 = off).
  int flow_window = 0;
  int flow_levels = 2;           // pyramid levels above the full image
  float flow_max_shift = 4.0f;   // px: a keypoint that LK moves further keeps its place
  // px: LK tracks the moved point back into image 0; a keypoint whose round trip ends further
  // than this from where it started keeps its place (the forward-backward check; 0 = off).
  float flow_fb_max = 0.0f;
  // Ours: LK on locally normalised images ((I - local mean) / local std, Gaussian sigma 5 px)
  // instead of the raw ones, so that exposure and gain changes between the images do not
  // break brightness constancy.
  bool flow_normalize = false;
  // Not match refinements but the keypoints' own, at detection: the commands that take the
  // options above copy them into ExtractorOptions::subpixel ("softargmax" | "parabola") and
  // ExtractorOptions::nms_radius.
  std::string subpixel = "softargmax";
  int nms_radius = 2;   // likewise copied into ExtractorOptions::nms_radius
  bool Check() const;   // throws naming the bad option
  // Copies the two detection options (subpixel, nms_radius) into the extractor's options.
  void CopyDetectionOptionsTo(ExtractorOptions* extractor) const;
};

// Descriptors [K,D] CV_32F (L2-normalised rows) of image 1 at points [K,2] CV_32F, pixels of
// image 1: TraqPointExtractor::DescribeAt bound to the image, or a test function.
using DescribeFn = std::function<cv::Mat(const cv::Mat& points)>;

// Returns image 1's keypoints [N1,2] with every matched one moved. Candidates form the
// (2r/step + 1)^2 grid around the keypoint, clipped to the image; the most similar one
// (dot product with f0's descriptor of the match) is then refined to sub-grid precision by a
// parabola through it and its two neighbours along x and along y. Unmatched keypoints are
// unchanged. One call of `describe` with the candidates of all matches at once (M x grid
// points). f0 needs float descriptors: binary ones throw.
cv::Mat RefineMatchedKeypoints(const Features& f0, const Features& f1, const Matches& matches,
                               const DescribeFn& describe, const RefineOptions& options);

// Ours, at detection (DetectorConfig::corner_window): each keypoint [N,2] CV_32F (pixels of
// `image`, 8-bit BGR or grey) moves to the corner point of the image's gradients in the
// (2w+1)^2 window around it (cv::cornerSubPix: the point q that minimises, over the window,
// the squared projections of each gradient onto the offset from q). A keypoint stays where it
// is when the gradients do not fix a point (a flat patch or a straight edge) or when the
// solution leaves the window. window = 0 returns the keypoints unchanged.
cv::Mat RefineKeypointsAtCorners(const cv::Mat& image, const cv::Mat& keypoints, int window);
inline constexpr int kMaxCornerWindow = 8;  // the largest window half-size accepted (px)

// Photometric match refinement (options.flow_*): returns image 1's keypoints [N1,2] with each
// matched one moved to where cv::calcOpticalFlowPyrLK tracks its match's point of image 0,
// LK starting at the matched keypoint. A keypoint keeps its place where LK loses the point,
// its error is not finite, the move exceeds flow_max_shift px, or (flow_fb_max > 0) LK from
// the moved point back into image 0 ends more than flow_fb_max px from the match's point. Needs the two images (8-bit,
// grey or BGR, sizes those of f0 and f1); works for every method's keypoints.
cv::Mat RefineMatchesByFlow(const cv::Mat& image0, const cv::Mat& image1, const Features& f0,
                            const Features& f1, const Matches& matches,
                            const RefineOptions& options);
inline constexpr int kMaxFlowWindow = 63;  // the largest LK window side accepted (px)

class Extractor;
// The same with `extractor`'s dense map of image1 (Extractor::DescribeAt): what every command
// and the Python module call. With the refinement on, an extractor without a dense map (the
// baselines) throws, naming it.
cv::Mat RefineMatchedKeypoints(Extractor& extractor, const cv::Mat& image1, const Features& f0,
                               const Features& f1, const Matches& matches,
                               const RefineOptions& options);

// Both refinements in their order, as every command runs them: the descriptor one where
// options.radius > 0 (and `extractor` has a dense map; a baseline's keypoints skip it), then
// the photometric one where options.flow_window > 0. Returns image 1's keypoints.
cv::Mat RefineMatches(Extractor& extractor, const cv::Mat& image0, const cv::Mat& image1,
                      const Features& f0, const Features& f1, const Matches& matches,
                      const RefineOptions& options);

}  // namespace traqpoint
