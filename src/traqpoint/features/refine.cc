// Match refinement: argmax of the descriptor similarity on a grid, then a parabola per axis.
#include "traqpoint/features/refine.h"

#include <algorithm>
#include <cmath>
#include <tuple>
#include <vector>

#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include "traqpoint/features/extractor.h"
#include "traqpoint/util/check.h"

namespace traqpoint {

bool RefineOptions::Check() const {
  if (!(radius >= 0) || !std::isfinite(radius))
    THROW_USER_ERROR("--refine-radius must be >= 0 px, got ", radius);
  if (!(step > 0) || !std::isfinite(step))
    THROW_USER_ERROR("--refine-step must be > 0 px, got ", step);
  if (subpixel != "softargmax" && subpixel != "parabola")
    THROW_USER_ERROR("--subpixel must be softargmax or parabola, got '", subpixel, "'");
  if (nms_radius < 1 || nms_radius > kMaxNmsRadius)
    THROW_USER_ERROR("--nms-radius must be in [1, ", kMaxNmsRadius, "] px, got ", nms_radius);
  if (flow_window != 0 && (flow_window < 3 || flow_window > kMaxFlowWindow || flow_window % 2 == 0))
    THROW_USER_ERROR("--flow-window must be 0 (off) or odd in [3, ", kMaxFlowWindow, "] px, got ",
                     flow_window);
  if (flow_levels < 0 || flow_levels > 6)
    THROW_USER_ERROR("--flow-levels must be in [0, 6], got ", flow_levels);
  if (!(flow_max_shift > 0) || !std::isfinite(flow_max_shift))
    THROW_USER_ERROR("--flow-max-shift must be > 0 px, got ", flow_max_shift);
  if (!(flow_fb_max >= 0) || !std::isfinite(flow_fb_max))
    THROW_USER_ERROR("--flow-fb-max must be >= 0 px (0 = off), got ", flow_fb_max);
  if (radius > 0 && radius / step > 32)
    THROW_USER_ERROR("--refine-radius / --refine-step must be <= 32 (", radius / step,
                     " asks for too many candidates per match)");
  return true;
}

void RefineOptions::CopyDetectionOptionsTo(ExtractorOptions* extractor) const {
  extractor->subpixel = subpixel;
  extractor->nms_radius = nms_radius;
}

cv::Mat RefineKeypointsAtCorners(const cv::Mat& image, const cv::Mat& keypoints, int window) {
  if (window < 0 || window > kMaxCornerWindow)
    THROW_USER_ERROR("corner window must be in [0, ", kMaxCornerWindow, "] px, got ", window);
  if (keypoints.empty() || window == 0) return keypoints.clone();
  if (keypoints.type() != CV_32F || keypoints.cols != 2)
    THROW_USER_ERROR("keypoints must be [N,2] float32, got ", keypoints.rows, "x",
                     keypoints.cols, " of type ", keypoints.type());
  if (image.empty()) THROW_USER_ERROR("corner refinement: empty image");
  cv::Mat grey;
  if (image.channels() == 3) {
    cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  } else if (image.channels() == 1) {
    grey = image;
  } else {
    THROW_USER_ERROR("corner refinement: expected a grey or BGR image, got ", image.channels(),
                     " channels");
  }
  if (grey.depth() != CV_8U) grey.convertTo(grey, CV_32F);
  if (grey.cols < 2 * window + 5 || grey.rows < 2 * window + 5) return keypoints.clone();
  std::vector<cv::Point2f> points(size_t(keypoints.rows));
  for (int i = 0; i < keypoints.rows; ++i)
    points[size_t(i)] = {keypoints.at<float>(i, 0), keypoints.at<float>(i, 1)};
  // cornerSubPix keeps a point whose solution moves further than the window, and one whose
  // 2x2 gradient matrix is singular (flat patch) where it is.
  cv::cornerSubPix(grey, points, cv::Size(window, window), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS | cv::TermCriteria::COUNT, 20, 0.01));
  cv::Mat out(keypoints.rows, 2, CV_32F);
  const float max_x = float(grey.cols - 1), max_y = float(grey.rows - 1);
  for (int i = 0; i < keypoints.rows; ++i) {
    const cv::Point2f& p = points[size_t(i)];
    const bool ok = std::isfinite(p.x) && std::isfinite(p.y);
    out.at<float>(i, 0) = ok ? std::clamp(p.x, 0.0f, max_x) : keypoints.at<float>(i, 0);
    out.at<float>(i, 1) = ok ? std::clamp(p.y, 0.0f, max_y) : keypoints.at<float>(i, 1);
  }
  return out;
}

namespace {

// 8-bit grey copy (or view) of a grey or BGR image; `what` names it in errors.
cv::Mat GreyU8(const cv::Mat& image, const char* what) {
  if (image.empty()) THROW_USER_ERROR("flow refinement: ", what, " is empty");
  if (image.depth() != CV_8U)
    THROW_USER_ERROR("flow refinement: ", what, " must be 8-bit, got depth ", image.depth());
  if (image.channels() == 1) return image;
  if (image.channels() != 3)
    THROW_USER_ERROR("flow refinement: ", what, " must be grey or BGR, got ", image.channels(),
                     " channels");
  cv::Mat grey;
  cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  return grey;
}

// The 8-bit image 128 + 40 (I - mu) / (sigma + 2), mu and sigma the mean and standard deviation
// of I under a Gaussian of 5 px: local contrast, with global and slow gain or exposure gone.
cv::Mat LocallyNormalised(const cv::Mat& grey) {
  cv::Mat g, mu, d2, sd;
  grey.convertTo(g, CV_32F);
  cv::GaussianBlur(g, mu, cv::Size(0, 0), 5.0);
  cv::Mat d = g - mu;
  cv::GaussianBlur(d.mul(d), d2, cv::Size(0, 0), 5.0);
  cv::sqrt(d2, sd);
  cv::Mat z = d / (sd + 2.0f);
  cv::Mat out;
  z.convertTo(out, CV_8U, 40.0, 128.0);  // saturating
  return out;
}

// Offset in (-0.5, 0.5) steps of the vertex of the parabola through (-1, a), (0, b), (1, c),
// b the maximum; 0 where the three are flat or b is not a strict maximum.
float ParabolaVertex(float a, float b, float c) {
  const float curvature = a - 2 * b + c;
  if (!(curvature < 0)) return 0.0f;
  return std::clamp(0.5f * (a - c) / curvature, -0.5f, 0.5f);
}

}  // namespace

cv::Mat RefineMatchedKeypoints(const Features& f0, const Features& f1, const Matches& matches,
                               const DescribeFn& describe, const RefineOptions& options) {
  options.Check();
  cv::Mat out = f1.keypoints.clone();
  if (options.radius <= 0) return out;
  if (f0.binary() || f1.binary())
    THROW_USER_ERROR("match refinement needs float descriptors (a TraqPoint model)");
  if (int(matches.matches0.size()) != f0.size())
    THROW_USER_ERROR("match refinement: ", matches.matches0.size(), " matches for ", f0.size(),
                     " keypoints of image 0");
  if (f1.image_size.width <= 0 || f1.image_size.height <= 0)
    THROW_USER_ERROR("match refinement: image 1's features have no image size");
  const int n = int(std::floor(options.radius / options.step + 1e-6f));
  const int side = 2 * n + 1, grid = side * side;
  std::vector<int> from, to;  // matched pairs (i in f0, j in f1)
  for (int i = 0; i < f0.size(); ++i) {
    const int j = matches.matches0[size_t(i)];
    if (j < 0) continue;
    if (j >= f1.size())
      THROW_USER_ERROR("match refinement: match ", i, " -> ", j, " but image 1 has ",
                       f1.size(), " keypoints");
    from.push_back(i);
    to.push_back(j);
  }
  if (from.empty() || n == 0) return out;
  const float max_x = float(f1.image_size.width - 1), max_y = float(f1.image_size.height - 1);
  cv::Mat candidates(int(from.size()) * grid, 2, CV_32F);
  for (size_t m = 0; m < from.size(); ++m) {
    const float x = f1.keypoints.at<float>(to[m], 0), y = f1.keypoints.at<float>(to[m], 1);
    for (int dy = -n; dy <= n; ++dy)
      for (int dx = -n; dx <= n; ++dx) {
        const int row = int(m) * grid + (dy + n) * side + (dx + n);
        candidates.at<float>(row, 0) = std::clamp(x + dx * options.step, 0.0f, max_x);
        candidates.at<float>(row, 1) = std::clamp(y + dy * options.step, 0.0f, max_y);
      }
  }
  const cv::Mat desc = describe(candidates);
  if (desc.rows != candidates.rows || desc.cols != f0.descriptors.cols || desc.type() != CV_32F)
    THROW_USER_ERROR("match refinement: the descriptor function returned ", desc.rows, "x",
                     desc.cols, " for ", candidates.rows, " points of dimension ",
                     f0.descriptors.cols);
  std::vector<float> sim(static_cast<size_t>(grid));
  for (size_t m = 0; m < from.size(); ++m) {
    const cv::Mat d0 = f0.descriptors.row(from[m]);
    int best = 0;
    for (int g = 0; g < grid; ++g) {
      sim[size_t(g)] = float(d0.dot(desc.row(int(m) * grid + g)));
      if (sim[size_t(g)] > sim[size_t(best)]) best = g;
    }
    const int by = best / side, bx = best % side;
    float ox = 0, oy = 0;
    if (bx > 0 && bx < side - 1)
      ox = ParabolaVertex(sim[size_t(best - 1)], sim[size_t(best)], sim[size_t(best + 1)]);
    if (by > 0 && by < side - 1)
      oy = ParabolaVertex(sim[size_t(best - side)], sim[size_t(best)],
                          sim[size_t(best + side)]);
    const int row = int(m) * grid + best;
    out.at<float>(to[m], 0) =
        std::clamp(candidates.at<float>(row, 0) + ox * options.step, 0.0f, max_x);
    out.at<float>(to[m], 1) =
        std::clamp(candidates.at<float>(row, 1) + oy * options.step, 0.0f, max_y);
  }
  return out;
}

cv::Mat RefineMatchesByFlow(const cv::Mat& image0, const cv::Mat& image1, const Features& f0,
                            const Features& f1, const Matches& matches,
                            const RefineOptions& options) {
  options.Check();
  cv::Mat out = f1.keypoints.clone();
  if (options.flow_window == 0) return out;
  if (int(matches.matches0.size()) != f0.size())
    THROW_USER_ERROR("flow refinement: ", matches.matches0.size(), " matches for ", f0.size(),
                     " keypoints of image 0");
  cv::Mat g0 = GreyU8(image0, "image 0"), g1 = GreyU8(image1, "image 1");
  for (const auto& [f, g, what] : {std::tuple{&f0, &g0, "image 0"}, {&f1, &g1, "image 1"}})
    if (f->image_size.width > 0 && f->image_size != g->size())
      THROW_USER_ERROR("flow refinement: ", what, " is ", g->cols, "x", g->rows,
                       " but its features were extracted at ", f->image_size.width, "x",
                       f->image_size.height);
  std::vector<cv::Point2f> p0, p1;
  std::vector<int> to;
  for (int i = 0; i < f0.size(); ++i) {
    const int j = matches.matches0[size_t(i)];
    if (j < 0) continue;
    if (j >= f1.size())
      THROW_USER_ERROR("flow refinement: match ", i, " -> ", j, " but image 1 has ", f1.size(),
                       " keypoints");
    p0.emplace_back(f0.keypoints.at<float>(i, 0), f0.keypoints.at<float>(i, 1));
    p1.emplace_back(f1.keypoints.at<float>(j, 0), f1.keypoints.at<float>(j, 1));
    to.push_back(j);
  }
  if (p0.empty()) return out;
  if (options.flow_normalize) {
    g0 = LocallyNormalised(g0);
    g1 = LocallyNormalised(g1);
  }
  const int side = options.flow_window;
  if (g0.cols < side || g0.rows < side || g1.cols < side || g1.rows < side) return out;
  const std::vector<cv::Point2f> start = p1;
  std::vector<uchar> status;
  std::vector<float> error;
  cv::calcOpticalFlowPyrLK(
      g0, g1, p0, p1, status, error, cv::Size(side, side), options.flow_levels,
      cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 30, 0.01),
      cv::OPTFLOW_USE_INITIAL_FLOW);
  // The round trip: from the moved points back into image 0, starting at the match's point.
  std::vector<cv::Point2f> back;
  std::vector<uchar> back_status;
  if (options.flow_fb_max > 0) {
    back = p0;
    std::vector<float> back_error;
    cv::calcOpticalFlowPyrLK(
        g1, g0, p1, back, back_status, back_error, cv::Size(side, side), options.flow_levels,
        cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 30, 0.01),
        cv::OPTFLOW_USE_INITIAL_FLOW);
  }
  const float max_x = float(g1.cols - 1), max_y = float(g1.rows - 1);
  const float max_shift2 = options.flow_max_shift * options.flow_max_shift;
  const float fb_max2 = options.flow_fb_max * options.flow_fb_max;
  for (size_t m = 0; m < p0.size(); ++m) {
    const cv::Point2f& q = p1[m];
    const cv::Point2f d = q - start[m];
    if (!status[m] || !std::isfinite(q.x) || !std::isfinite(q.y) || !std::isfinite(error[m]) ||
        d.dot(d) > max_shift2 || q.x < 0 || q.y < 0 || q.x > max_x || q.y > max_y)
      continue;
    if (options.flow_fb_max > 0) {
      const cv::Point2f r = back[m] - p0[m];
      if (!back_status[m] || !(r.dot(r) <= fb_max2)) continue;
    }
    out.at<float>(to[m], 0) = q.x;
    out.at<float>(to[m], 1) = q.y;
  }
  return out;
}

cv::Mat RefineMatches(Extractor& extractor, const cv::Mat& image0, const cv::Mat& image1,
                      const Features& f0, const Features& f1, const Matches& matches,
                      const RefineOptions& options) {
  options.Check();
  if (options.radius <= 0 || !extractor.dense())
    return RefineMatchesByFlow(image0, image1, f0, f1, matches, options);
  Features moved = f1;
  moved.keypoints = RefineMatchedKeypoints(extractor, image1, f0, f1, matches, options);
  return RefineMatchesByFlow(image0, image1, f0, moved, matches, options);
}

cv::Mat RefineMatchedKeypoints(Extractor& extractor, const cv::Mat& image1, const Features& f0,
                               const Features& f1, const Matches& matches,
                               const RefineOptions& options) {
  if (options.radius > 0 && !extractor.dense())
    THROW_USER_ERROR("--refine-radius needs a TraqPoint model; ", extractor.name(),
                     " has no dense descriptor map");
  return RefineMatchedKeypoints(
      f0, f1, matches, [&](const cv::Mat& p) { return extractor.DescribeAt(image1, p); },
      options);
}

}  // namespace traqpoint
