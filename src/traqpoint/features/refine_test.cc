// Match refinement against descriptor fields whose most similar point is known, and the
// corner refinement of keypoints against images whose corner is known.
#include "traqpoint/features/refine.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include <opencv2/imgproc.hpp>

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

// A bright quadrant x > c.x, y > c.y on a dark ground, area-sampled (pixel p covers
// [p - 0.5, p + 0.5]): its corner lies at c, between pixel centres.
cv::Mat QuadrantImage(cv::Size size, cv::Point2f c) {
  cv::Mat img(size, CV_8U);
  for (int y = 0; y < size.height; ++y)
    for (int x = 0; x < size.width; ++x) {
      const float cover_x = std::clamp(x + 0.5f - c.x, 0.0f, 1.0f);
      const float cover_y = std::clamp(y + 0.5f - c.y, 0.0f, 1.0f);
      img.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(40 + 180 * cover_x * cover_y);
    }
  return img;
}

TEST(RefineKeypointsAtCorners, MovesToTheCornerAndLeavesFlatAndStraightPatches) {
  const cv::Point2f corner(30.3f, 33.7f);
  const cv::Mat img = QuadrantImage({64, 64}, corner);
  const cv::Mat kpts = (cv::Mat_<float>(3, 2) << 31.2f, 32.9f,  // 0.9 / 0.8 px off the corner
                        8.0f, 9.0f,                           // flat: no gradient
                        30.0f, 55.0f);                        // on the vertical edge only
  const cv::Mat out = RefineKeypointsAtCorners(img, kpts, 3);
  ASSERT_EQ(out.rows, 3);
  ASSERT_EQ(out.type(), CV_32F);
  // 1.2 px off before; cornerSubPix's central differences leave about 0.2 px of bias on
  // this area-sampled corner (measured: 0.20 in x, 0.02 in y).
  EXPECT_NEAR(out.at<float>(0, 0), corner.x, 0.25f);
  EXPECT_NEAR(out.at<float>(0, 1), corner.y, 0.25f);
  EXPECT_EQ(out.at<float>(1, 0), 8.0f);
  EXPECT_EQ(out.at<float>(1, 1), 9.0f);
  // A straight edge fixes the point across it but not along it: cornerSubPix's system is
  // singular there, and the point stays.
  EXPECT_EQ(out.at<float>(2, 1), 55.0f);
  EXPECT_NEAR(out.at<float>(2, 0), 30.0f, 1e-4f);
  // The input is not modified, and a BGR image gives the same points as its grey version.
  EXPECT_EQ(kpts.at<float>(0, 0), 31.2f);
  cv::Mat bgr;
  cv::cvtColor(img, bgr, cv::COLOR_GRAY2BGR);
  const cv::Mat out_bgr = RefineKeypointsAtCorners(bgr, kpts, 3);
  EXPECT_EQ(cv::norm(out, out_bgr, cv::NORM_INF), 0.0);
}

TEST(RefineKeypointsAtCorners, OffAtWindowZeroAndErrorsNameTheProblem) {
  const cv::Mat img = QuadrantImage({64, 64}, {30.3f, 33.7f});
  const cv::Mat kpts = (cv::Mat_<float>(1, 2) << 31.2f, 32.9f);
  const cv::Mat same = RefineKeypointsAtCorners(img, kpts, 0);
  EXPECT_EQ(cv::norm(same, kpts, cv::NORM_INF), 0.0);
  EXPECT_TRUE(RefineKeypointsAtCorners(img, cv::Mat(0, 2, CV_32F), 3).empty());
  // An image smaller than the window leaves the points as they are.
  const cv::Mat tiny = QuadrantImage({8, 8}, {4.2f, 4.6f});
  const cv::Mat k_tiny = (cv::Mat_<float>(1, 2) << 4.0f, 4.0f);
  EXPECT_EQ(cv::norm(RefineKeypointsAtCorners(tiny, k_tiny, 3), k_tiny, cv::NORM_INF), 0.0);
  try {
    RefineKeypointsAtCorners(img, kpts, kMaxCornerWindow + 1);
    ADD_FAILURE() << "no throw";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("corner window"), std::string::npos) << e.what();
  }
  EXPECT_THROW(RefineKeypointsAtCorners(img, cv::Mat(2, 3, CV_32F, 0.0f), 3),
               std::runtime_error);
  EXPECT_THROW(RefineKeypointsAtCorners(cv::Mat(), kpts, 3), std::runtime_error);
}

}  // namespace
}  // namespace traqpoint
