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

// A w x h 8-bit grey texture: uniform noise blurred by a Gaussian of sigma 2 px, stretched to
// 0-255 (smooth enough for Lucas-Kanade, with no two places alike).
inline cv::Mat SmoothNoise(int w, int h, int seed) {
  cv::Mat noise(h, w, CV_32F);
  cv::RNG rng(seed);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 255);
  cv::GaussianBlur(noise, noise, cv::Size(0, 0), 2.0);
  cv::normalize(noise, noise, 0, 255, cv::NORM_MINMAX);
  cv::Mat u8;
  noise.convertTo(u8, CV_8U);
  return u8;
}

// `img` moved by (dx, dy) px (bicubic, borders reflected): content at p lands at p + (dx, dy).
inline cv::Mat Translated(const cv::Mat& img, float dx, float dy) {
  cv::Mat out;
  cv::warpAffine(img, out, cv::Matx23f(1, 0, dx, 0, 1, dy), img.size(), cv::INTER_CUBIC,
                 cv::BORDER_REFLECT);
  return out;
}

}  // namespace traqpoint::testing
