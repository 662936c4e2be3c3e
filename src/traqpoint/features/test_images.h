// Test-only: deterministic images of random filled circles and rectangles, so extractors
// find corners and blobs (header-only, shared by the layer tests and the e2e tests).
#pragma once

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace traqpoint::testing {

// Draws `count` shapes on `img` (8-bit, 3 channels): even i a rectangle with sides in
// [4, max_side), odd i a circle with radius in [3, max_radius), random colours.
inline void DrawRandomShapes(cv::Mat& img, int count, int max_radius, int max_side, int seed) {
  cv::RNG rng(seed);
  for (int i = 0; i < count; ++i) {
    const cv::Point p(rng.uniform(0, img.cols), rng.uniform(0, img.rows));
    const cv::Scalar c(rng.uniform(0, 256), rng.uniform(0, 256), rng.uniform(0, 256));
    if (i % 2)
      cv::circle(img, p, rng.uniform(3, max_radius), c, -1);
    else
      cv::rectangle(img, p, p + cv::Point(rng.uniform(4, max_side), rng.uniform(4, max_side)),
                    c, -1);
  }
}

// A w x h image: a flat background and `count` shapes.
inline cv::Mat ShapesImage(int w, int h, int seed, int count = 120) {
  cv::Mat img(h, w, CV_8UC3, cv::Scalar(90, 120, 150));
  DrawRandomShapes(img, count, 15, 25, seed);
  return img;
}

}  // namespace traqpoint::testing
