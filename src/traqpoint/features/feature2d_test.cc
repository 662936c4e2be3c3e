// TraqPoint behind cv::Feature2D: code written for cv::SIFT::create() works unchanged, and
// gives the matches of the project's own matcher.
#include "traqpoint/features/feature2d.h"

#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <set>

#include "traqpoint/features/matcher.h"
#include "traqpoint/features/test_images.h"

namespace traqpoint {
namespace {

// Shapes on a coloured background, blurred a little so corners are not single pixels.
cv::Mat Textured(int w, int h, int seed) {
  cv::Mat img = testing::ShapesImage(w, h, seed, 260);
  cv::GaussianBlur(img, img, cv::Size(3, 3), 0.8);
  return img;
}

cv::Ptr<cv::Feature2D> Shipped() {
  ExtractorOptions o;
  o.model = std::string(TRAQPOINT_SOURCE_DIR) + "/models/traqpoint-s.tqp";
  o.max_keypoints = 1024;
  return TraqPointFeature2D::create(o);
}

// A keypoint's size is the NMS window's side, 2r+1, and the wider window keeps fewer points.
TEST(Feature2D, KeypointSizeIsTheNmsWindow) {
  const cv::Mat img = Textured(320, 256, 5);
  ExtractorOptions o;
  o.model = std::string(TRAQPOINT_SOURCE_DIR) + "/models/traqpoint-s.tqp";
  std::vector<cv::KeyPoint> k2, k4;
  cv::Mat d;
  TraqPointFeature2D::create(o)->detectAndCompute(img, cv::noArray(), k2, d);
  o.nms_radius = 4;
  TraqPointFeature2D::create(o)->detectAndCompute(img, cv::noArray(), k4, d);
  ASSERT_GT(k4.size(), 50u);
  EXPECT_LT(k4.size(), k2.size());
  EXPECT_FLOAT_EQ(k2.front().size, 5.0f);
  EXPECT_FLOAT_EQ(k4.front().size, 9.0f);
}

TEST(Feature2D, WorksWhereSiftCodeDoesAndMatchesOurMatcher) {
  const cv::Mat img0 = Textured(320, 256, 5);
  const cv::Matx33d H(0.95, 0.05, 12, -0.04, 0.97, 6, 1e-5, -2e-5, 1);
  cv::Mat img1;
  cv::warpPerspective(img0, img1, H, img0.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT);

  cv::Ptr<cv::Feature2D> f = Shipped();  // as cv::Ptr<cv::Feature2D> f = cv::SIFT::create();
  EXPECT_EQ(f->descriptorSize(), 64);
  EXPECT_EQ(f->descriptorType(), CV_32F);
  EXPECT_EQ(f->defaultNorm(), cv::NORM_L2);
  std::vector<cv::KeyPoint> k0, k1;
  cv::Mat d0, d1;
  f->detectAndCompute(img0, cv::noArray(), k0, d0);
  f->detectAndCompute(img1, cv::noArray(), k1, d1);
  ASSERT_GT(k0.size(), 100u);
  ASSERT_EQ(d0.rows, int(k0.size()));
  ASSERT_EQ(d0.cols, 64);

  // cv::BFMatcher with cross-check = the project's mutual nearest neighbour matcher.
  cv::BFMatcher bf(f->defaultNorm(), /*crossCheck=*/true);
  std::vector<cv::DMatch> dm;
  bf.match(d0, d1, dm);
  MatcherOptions mo;
  mo.method = "mnn";
  const Matches ours = MatchDescriptors(d0, d1, mo);
  std::set<std::pair<int, int>> a, b;
  for (const auto& m : dm) a.insert({m.queryIdx, m.trainIdx});
  for (size_t i = 0; i < ours.matches0.size(); ++i)
    if (ours.matches0[i] >= 0) b.insert({int(i), ours.matches0[i]});
  EXPECT_EQ(a, b);

  // cv::findHomography on the matches recovers the warp.
  std::vector<cv::Point2f> p0, p1;
  for (const auto& m : dm) {
    p0.push_back(k0[m.queryIdx].pt);
    p1.push_back(k1[m.trainIdx].pt);
  }
  const cv::Mat Hest = cv::findHomography(p0, p1, cv::RANSAC, 3.0);
  ASSERT_FALSE(Hest.empty());
  std::vector<cv::Point2f> corners{{0, 0}, {319, 0}, {319, 255}, {0, 255}}, ct, ce;
  cv::perspectiveTransform(corners, ct, cv::Mat(H));
  cv::perspectiveTransform(corners, ce, Hest);
  double err = 0;
  for (int i = 0; i < 4; ++i) err += cv::norm(ct[i] - ce[i]) / 4;
  EXPECT_LT(err, 3.0) << "mean corner error (px)";

  // compute() at the detected keypoints gives detectAndCompute's descriptors.
  std::vector<cv::KeyPoint> kc = k0;
  cv::Mat dc;
  f->compute(img0, kc, dc);
  ASSERT_EQ(dc.size(), d0.size());
  EXPECT_LT(cv::norm(dc, d0, cv::NORM_INF), 1e-5);
  // detect() with a mask keeps the right half only.
  cv::Mat mask = cv::Mat::zeros(img0.size(), CV_8U);
  mask.colRange(160, 320).setTo(255);
  std::vector<cv::KeyPoint> km;
  f->detect(img0, km, mask);
  ASSERT_FALSE(km.empty());
  for (const auto& k : km) EXPECT_GE(k.pt.x, 159.5f);
  EXPECT_LT(km.size(), k0.size());
}

TEST(Feature2D, BadInputsNameTheProblem) {
  ExtractorOptions o;
  o.model = "sift";
  EXPECT_THROW(TraqPointFeature2D::create(o), std::exception);
  cv::Ptr<cv::Feature2D> f = Shipped();
  std::vector<cv::KeyPoint> k;
  cv::Mat d;
  EXPECT_THROW(f->detectAndCompute(cv::Mat(), cv::noArray(), k, d), std::exception);
  const cv::Mat img = Textured(64, 64, 1);
  EXPECT_THROW(f->detectAndCompute(img, cv::Mat::ones(10, 10, CV_8U), k, d), std::exception);
  // No keypoints to describe: an empty [0, 64] matrix, as OpenCV's own descriptors give.
  k.clear();
  f->compute(img, k, d);
  EXPECT_EQ(d.rows, 0);
}

}  // namespace
}  // namespace traqpoint
