// Match refinement against descriptor fields whose most similar point is known, and the
// corner refinement of keypoints against images whose corner is known.
#include "traqpoint/features/refine.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "traqpoint/features/test_images.h"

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

namespace traqpoint {
namespace {

using testing::SmoothNoise;
using testing::Translated;

Features Points(const std::vector<cv::Point2f>& pts, cv::Size size) {
  Features f;
  f.keypoints = cv::Mat(int(pts.size()), 2, CV_32F);
  for (size_t i = 0; i < pts.size(); ++i) {
    f.keypoints.at<float>(int(i), 0) = pts[i].x;
    f.keypoints.at<float>(int(i), 1) = pts[i].y;
  }
  f.scores = cv::Mat::ones(int(pts.size()), 1, CV_32F);
  f.descriptors = cv::Mat::zeros(int(pts.size()), 3, CV_32F);
  f.image_size = size;
  return f;
}

RefineOptions Flow(int window, float max_shift = 4.0f) {
  RefineOptions o;
  o.flow_window = window;
  o.flow_max_shift = max_shift;
  return o;
}

TEST(RefineMatchesByFlow, MovesMatchedKeypointsToTheTrackedPointBelowAPixel) {
  const cv::Mat img0 = SmoothNoise(160, 120, 3);
  const float dx = 3.3f, dy = -1.7f;
  const cv::Mat img1 = Translated(img0, dx, dy);
  const std::vector<cv::Point2f> p0 = {{40, 40}, {80.5f, 60.25f}, {120, 80}, {60, 90}};
  // Image 1's keypoints: the true points 1.5-2.5 px off, then one unmatched keypoint.
  const std::vector<cv::Point2f> p1 = {{40 + dx + 2, 40 + dy - 1},
                                       {80.5f + dx - 1.5f, 60.25f + dy + 1},
                                       {120 + dx, 80 + dy + 2.5f},
                                       {60 + dx + 1, 90 + dy + 1},
                                       {10, 10}};
  const Features f0 = Points(p0, img0.size()), f1 = Points(p1, img1.size());
  Matches m;
  m.matches0 = {0, 1, 2, 3};
  m.scores0 = {1, 1, 1, 1};
  const cv::Mat out = RefineMatchesByFlow(img0, img1, f0, f1, m, Flow(21));
  ASSERT_EQ(out.rows, 5);
  for (int i = 0; i < 4; ++i) {
    EXPECT_NEAR(out.at<float>(i, 0), p0[size_t(i)].x + dx, 0.1) << i;
    EXPECT_NEAR(out.at<float>(i, 1), p0[size_t(i)].y + dy, 0.1) << i;
  }
  EXPECT_FLOAT_EQ(out.at<float>(4, 0), 10);  // unmatched: unchanged
  EXPECT_FLOAT_EQ(out.at<float>(4, 1), 10);
  // A BGR pair gives the same points as its grey one.
  cv::Mat bgr0, bgr1;
  cv::cvtColor(img0, bgr0, cv::COLOR_GRAY2BGR);
  cv::cvtColor(img1, bgr1, cv::COLOR_GRAY2BGR);
  const cv::Mat out_bgr = RefineMatchesByFlow(bgr0, bgr1, f0, f1, m, Flow(21));
  EXPECT_LT(cv::norm(out_bgr, out, cv::NORM_INF), 1e-3);
}

TEST(RefineMatchesByFlow, KeepsKeypointsThatWouldMoveTooFarOrWhenOff) {
  const cv::Mat img0 = SmoothNoise(160, 120, 5);
  const cv::Mat img1 = Translated(img0, 2.0f, 0.0f);
  const Features f0 = Points({{60, 60}, {100, 50}}, img0.size());
  // Keypoint 0 is 2.5 px off its truth (moves), keypoint 1 is 6 px off (beyond a 3 px limit).
  const Features f1 = Points({{62 + 2.5f, 60}, {102 + 6.0f, 50}}, img1.size());
  Matches m;
  m.matches0 = {0, 1};
  m.scores0 = {1, 1};
  const cv::Mat out = RefineMatchesByFlow(img0, img1, f0, f1, m, Flow(21, 3.0f));
  EXPECT_NEAR(out.at<float>(0, 0), 62, 0.1);
  EXPECT_FLOAT_EQ(out.at<float>(1, 0), 108);
  const cv::Mat off = RefineMatchesByFlow(img0, img1, f0, f1, m, Flow(0));
  EXPECT_EQ(cv::norm(off, f1.keypoints, cv::NORM_INF), 0);
  // Unmatched keypoints never move, and a pair with no matches returns the keypoints.
  m.matches0 = {-1, -1};
  EXPECT_EQ(cv::norm(RefineMatchesByFlow(img0, img1, f0, f1, m, Flow(21)), f1.keypoints,
                     cv::NORM_INF),
            0);
}

TEST(RefineMatchesByFlow, TheForwardBackwardCheckKeepsPointsWhoseRoundTripFails) {
  // A grid of 48 matches. Where image 1 is image 0 shifted, the round trip returns and every
  // point still moves onto its truth; where image 1 is another texture, LK still moves many
  // points (to some local optimum: 22 of 48 here) but their round trips fail, so with the
  // check they stay.
  const cv::Mat img0 = SmoothNoise(200, 160, 11);
  const cv::Mat same = Translated(img0, 1.5f, 1.0f), other = SmoothNoise(200, 160, 12);
  std::vector<cv::Point2f> p0, p1;
  for (int y = 30; y <= 130; y += 20)
    for (int x = 30; x <= 170; x += 20) {
      p0.emplace_back(float(x), float(y));
      p1.emplace_back(x + 1.5f + 1.0f, y + 1.0f - 1.0f);  // 1 px off the truth in x and y
    }
  const Features f0 = Points(p0, img0.size()), f1 = Points(p1, img0.size());
  Matches m;
  for (size_t i = 0; i < p0.size(); ++i) m.matches0.push_back(int(i));
  m.scores0.assign(p0.size(), 1.0f);
  RefineOptions fb = Flow(11);
  fb.flow_fb_max = 0.3f;
  const auto moved = [&](const cv::Mat& out) {
    int n = 0;
    for (int i = 0; i < out.rows; ++i) n += cv::norm(out.row(i) - f1.keypoints.row(i)) > 1e-4;
    return n;
  };
  const cv::Mat good = RefineMatchesByFlow(img0, same, f0, f1, m, fb);
  EXPECT_EQ(moved(good), int(p0.size()));
  for (int i = 0; i < good.rows; ++i) {
    EXPECT_NEAR(good.at<float>(i, 0), p0[size_t(i)].x + 1.5f, 0.1) << i;
    EXPECT_NEAR(good.at<float>(i, 1), p0[size_t(i)].y + 1.0f, 0.1) << i;
  }
  // (The move limit is lifted here: LK on unrelated content wanders beyond 4 px.)
  RefineOptions far = Flow(11, 30.0f), far_fb = far;
  far_fb.flow_fb_max = fb.flow_fb_max;
  const int without = moved(RefineMatchesByFlow(img0, other, f0, f1, m, far));
  const int with = moved(RefineMatchesByFlow(img0, other, f0, f1, m, far_fb));
  EXPECT_GT(without, int(p0.size()) / 3);
  EXPECT_LT(with, without / 3) << with << " of " << without;
}

TEST(RefineMatchesByFlow, NormalisedImagesSurviveAnExposureChange) {
  // Image 1 is image 0 shifted and at 45% of its brightness plus an offset: raw LK breaks
  // brightness constancy and moves no point onto its truth; on locally normalised images it
  // places all of them.
  const cv::Mat img0 = SmoothNoise(200, 160, 13);
  cv::Mat img1;
  Translated(img0, 1.5f, 1.0f).convertTo(img1, CV_8U, 0.45, 20.0);
  std::vector<cv::Point2f> p0, p1;
  for (int y = 30; y <= 130; y += 25)
    for (int x = 30; x <= 170; x += 35) {
      p0.emplace_back(float(x), float(y));
      p1.emplace_back(x + 1.5f + 1.0f, y + 1.0f - 1.0f);
    }
  const Features f0 = Points(p0, img0.size()), f1 = Points(p1, img0.size());
  Matches m;
  for (size_t i = 0; i < p0.size(); ++i) m.matches0.push_back(int(i));
  m.scores0.assign(p0.size(), 1.0f);
  const auto on_truth = [&](const cv::Mat& out) {
    int n = 0;
    for (int i = 0; i < out.rows; ++i)
      n += std::abs(out.at<float>(i, 0) - (p0[size_t(i)].x + 1.5f)) < 0.15f &&
           std::abs(out.at<float>(i, 1) - (p0[size_t(i)].y + 1.0f)) < 0.15f;
    return n;
  };
  RefineOptions normalised = Flow(15);
  normalised.flow_normalize = true;
  EXPECT_EQ(on_truth(RefineMatchesByFlow(img0, img1, f0, f1, m, normalised)), int(p0.size()));
  EXPECT_LT(on_truth(RefineMatchesByFlow(img0, img1, f0, f1, m, Flow(15))), int(p0.size()) / 2);
}

TEST(RefineMatchesByFlow, ErrorsNameTheProblem) {
  const cv::Mat img = SmoothNoise(80, 60, 7);
  const Features f = Points({{30, 30}}, img.size());
  const Matches m = FirstToFirst();
  const auto message = [&](const cv::Mat& a, const cv::Mat& b, const Features& fa,
                           const Matches& mm, const RefineOptions& o) {
    try {
      RefineMatchesByFlow(a, b, fa, f, mm, o);
    } catch (const std::exception& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message(img, img, f, m, Flow(20)).find("--flow-window"), std::string::npos);
  EXPECT_NE(message(img, img, f, m, Flow(101)).find("--flow-window"), std::string::npos);
  EXPECT_NE(message(img, img, f, m, Flow(21, 0.0f)).find("--flow-max-shift"),
            std::string::npos);
  RefineOptions negative_fb = Flow(21);
  negative_fb.flow_fb_max = -1;
  EXPECT_NE(message(img, img, f, m, negative_fb).find("--flow-fb-max"), std::string::npos);
  RefineOptions levels = Flow(21);
  levels.flow_levels = -1;
  EXPECT_NE(message(img, img, f, m, levels).find("--flow-levels"), std::string::npos);
  EXPECT_NE(message(cv::Mat(), img, f, m, Flow(21)).find("image 0 is empty"), std::string::npos);
  cv::Mat big;
  cv::resize(img, big, cv::Size(160, 120));
  EXPECT_NE(message(img, big, f, m, Flow(21)).find("image 1 is 160x120"), std::string::npos);
  cv::Mat wide;
  img.convertTo(wide, CV_16U);
  EXPECT_NE(message(wide, img, f, m, Flow(21)).find("8-bit"), std::string::npos);
  Matches bad;
  bad.matches0 = {3};
  bad.scores0 = {1};
  EXPECT_NE(message(img, img, f, bad, Flow(21)).find("image 1 has 1 keypoints"),
            std::string::npos);
  Features two = Points({{30, 30}, {40, 40}}, img.size());
  EXPECT_NE(message(img, img, two, m, Flow(21)).find("1 matches for 2 keypoints"),
            std::string::npos);
}

}  // namespace
}  // namespace traqpoint
