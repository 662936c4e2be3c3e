// Match refinement against descriptor fields whose most similar point is known.
#include "traqpoint/features/refine.h"

#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>

namespace traqpoint {
namespace {

// Image 1's descriptor at p is normalise([1, a (p - t)]), image 0's is [1, 0, 0]: the
// similarity 1 / sqrt(1 + a^2 |p - t|^2) peaks at t, between grid points.
struct Field {
  cv::Point2f target;
  float a = 0.5f;
  int calls = 0;
  cv::Mat operator()(const cv::Mat& pts) {
    ++calls;
    cv::Mat d(pts.rows, 3, CV_32F);
    for (int k = 0; k < pts.rows; ++k) {
      const float v[3] = {1, a * (pts.at<float>(k, 0) - target.x),
                          a * (pts.at<float>(k, 1) - target.y)};
      const float n = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
      for (int c = 0; c < 3; ++c) d.at<float>(k, c) = v[c] / n;
    }
    return d;
  }
};

Features OnePoint(float x, float y, cv::Size size) {
  Features f;
  f.keypoints = (cv::Mat_<float>(1, 2) << x, y);
  f.scores = cv::Mat::ones(1, 1, CV_32F);
  f.descriptors = (cv::Mat_<float>(1, 3) << 1, 0, 0);
  f.image_size = size;
  return f;
}

// Keypoint 0 of image 0 matched to keypoint 0 of image 1.
Matches FirstToFirst() {
  Matches m;
  m.matches0 = {0};
  m.scores0 = {1};
  return m;
}

// Refines with `field` as image 1's dense map.
cv::Mat Refine(const Features& f0, const Features& f1, const Matches& m, Field& field,
               float radius) {
  RefineOptions o;
  o.radius = radius;
  return RefineMatchedKeypoints(f0, f1, m, [&](const cv::Mat& p) { return field(p); }, o);
}

TEST(RefineMatchedKeypoints, MovesTheMatchToTheMostSimilarPointWithSubPixelPrecision) {
  Field field;
  field.target = {52.3f, 37.6f};
  const cv::Size size(100, 80);
  const Features f0 = OnePoint(10, 10, size);
  Features f1 = OnePoint(50, 40, size);  // 2.3 px and -2.4 px off
  // A second, unmatched keypoint of image 1 must not move.
  f1.keypoints.push_back(cv::Mat((cv::Mat_<float>(1, 2) << 5, 6)));
  f1.descriptors.push_back(cv::Mat((cv::Mat_<float>(1, 3) << 0, 1, 0)));
  const cv::Mat out = Refine(f0, f1, FirstToFirst(), field, 4);
  ASSERT_EQ(out.rows, 2);
  EXPECT_NEAR(out.at<float>(0, 0), 52.3f, 0.2f);
  EXPECT_NEAR(out.at<float>(0, 1), 37.6f, 0.2f);
  EXPECT_EQ(out.at<float>(1, 0), 5.0f);
  EXPECT_EQ(out.at<float>(1, 1), 6.0f);
  EXPECT_EQ(field.calls, 1);  // every candidate in one call
  // The input is not modified.
  EXPECT_EQ(f1.keypoints.at<float>(0, 0), 50.0f);
}

TEST(RefineMatchedKeypoints, StaysWithinTheRadiusAndTheImage) {
  Field field;
  field.target = {90, 2};  // far right of the keypoint, near the top border
  const cv::Size size(96, 64);
  const Features f0 = OnePoint(10, 10, size);
  const Features f1 = OnePoint(60, 1, size);
  const cv::Mat out = Refine(f0, f1, FirstToFirst(), field, 3);
  EXPECT_NEAR(out.at<float>(0, 0), 63.0f, 1e-4f);  // the grid edge: no parabola there
  EXPECT_GE(out.at<float>(0, 1), 0.0f);
  EXPECT_NEAR(out.at<float>(0, 1), 2.0f, 0.2f);
}

TEST(RefineMatchedKeypoints, OffWhenTheRadiusIsZeroAndErrorsNameTheProblem) {
  Field field;
  const cv::Size size(64, 64);
  const Features f0 = OnePoint(10, 10, size);
  const Features f1 = OnePoint(20, 20, size);
  const Matches m = FirstToFirst();
  const cv::Mat same = Refine(f0, f1, m, field, 0);
  EXPECT_EQ(same.at<float>(0, 0), 20.0f);
  EXPECT_EQ(field.calls, 0);

  RefineOptions bad;
  bad.radius = -1;
  EXPECT_THROW(bad.Check(), std::runtime_error);
  bad.radius = 4;
  bad.step = 0;
  EXPECT_THROW(bad.Check(), std::runtime_error);
  RefineOptions on;
  on.radius = 2;
  Matches wrong;
  wrong.matches0 = {3};  // image 1 has one keypoint
  wrong.scores0 = {1};
  EXPECT_THROW(RefineMatchedKeypoints(f0, f1, wrong,
                                      [&](const cv::Mat& p) { return field(p); }, on),
               std::runtime_error);
  // A describe function that returns the wrong shape is reported, not read past.
  EXPECT_THROW(RefineMatchedKeypoints(f0, f1, m, [](const cv::Mat&) { return cv::Mat(); }, on),
               std::runtime_error);
  Features sizeless = f1;
  sizeless.image_size = cv::Size();
  EXPECT_THROW(RefineMatchedKeypoints(f0, sizeless, m,
                                      [&](const cv::Mat& p) { return field(p); }, on),
               std::runtime_error);
  Features binary = f0;
  binary.descriptors = cv::Mat::zeros(1, 32, CV_8U);
  EXPECT_THROW(RefineMatchedKeypoints(binary, f1, m,
                                      [&](const cv::Mat& p) { return field(p); }, on),
               std::runtime_error);
}

}  // namespace
}  // namespace traqpoint
