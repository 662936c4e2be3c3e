// OpenCV baselines: at most k keypoints, correct shapes and normalisation, resize mapping.
#include "traqpoint/features/baselines.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "traqpoint/features/refine.h"
#include "traqpoint/features/test_images.h"

namespace traqpoint {
namespace {

// A textured test image: random rectangles and circles on a gradient.
cv::Mat TestImage(int w, int h) {
  cv::Mat img(h, w, CV_8UC3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) img.at<cv::Vec3b>(y, x) = cv::Vec3b(x % 256, y % 256, 128);
  testing::DrawRandomShapes(img, 150, 20, 30, 7);
  return img;
}

TEST(Baselines, AtMostKKeypointsWithRightShapes) {
  const cv::Mat img = TestImage(320, 240);
  struct Case {
    const char* name;
    int dim;
    int type;
  };
  for (const Case& c : {Case{"sift", 128, CV_32F}, Case{"rootsift", 128, CV_32F},
                        Case{"orb", 32, CV_8U}, Case{"akaze", 61, CV_8U}}) {
    ExtractorOptions o;
    o.model = c.name;
    o.max_keypoints = 50;
    const auto ex = CreateBaselineExtractor(c.name, o);
    const Features f = ex->Extract(img);
    EXPECT_GT(f.size(), 10) << c.name;
    EXPECT_LE(f.size(), 50) << c.name;
    EXPECT_EQ(f.keypoints.cols, 2);
    EXPECT_EQ(f.scores.rows, f.size());
    EXPECT_EQ(f.descriptors.rows, f.size());
    EXPECT_EQ(f.descriptors.cols, c.dim) << c.name;
    EXPECT_EQ(f.descriptors.type(), c.type) << c.name;
    EXPECT_EQ(f.image_size, img.size());
    for (int i = 0; i + 1 < f.size(); ++i)
      EXPECT_GE(f.scores.at<float>(i), f.scores.at<float>(i + 1)) << c.name;  // strongest first
    if (c.type == CV_32F)
      for (int i = 0; i < f.size(); ++i)
        EXPECT_NEAR(cv::norm(f.descriptors.row(i)), 1.0, 1e-4) << c.name;
  }
}

TEST(Baselines, RootSiftIsSqrtOfL1NormalisedSift) {
  const cv::Mat img = TestImage(200, 160);
  ExtractorOptions o;
  o.max_keypoints = 30;
  const Features s = CreateBaselineExtractor("sift", o)->Extract(img);
  const Features r = CreateBaselineExtractor("rootsift", o)->Extract(img);
  ASSERT_EQ(s.size(), r.size());
  for (int i = 0; i < s.size(); ++i) {
    cv::Mat l1 = s.descriptors.row(i) / cv::norm(s.descriptors.row(i), cv::NORM_L1);
    cv::sqrt(l1, l1);
    EXPECT_LT(cv::norm(l1, r.descriptors.row(i), cv::NORM_INF), 1e-5);
  }
}

TEST(Baselines, ResizeMapsKeypointsBackToTheOriginal) {
  const cv::Mat img = TestImage(400, 300);
  ExtractorOptions o;
  o.max_keypoints = 200;
  o.resize = 200;
  const Features f = CreateBaselineExtractor("sift", o)->Extract(img);
  ASSERT_GT(f.size(), 5);
  float max_x = 0;
  for (int i = 0; i < f.size(); ++i) max_x = std::max(max_x, f.keypoints.at<float>(i, 0));
  EXPECT_GT(max_x, 200.0f);  // coordinates are in the 400-px original
  EXPECT_LT(max_x, 400.0f);
}

TEST(Baselines, ErrorsForEmptyImageAndBadOptions) {
  ExtractorOptions o;
  const auto ex = CreateBaselineExtractor("orb", o);
  EXPECT_THROW(ex->Extract(cv::Mat()), std::exception);
  o.max_keypoints = 0;
  EXPECT_THROW(CreateBaselineExtractor("sift", o), std::exception);
  o.max_keypoints = 10;
  EXPECT_THROW(CreateBaselineExtractor("surf", o), std::exception);
}

TEST(Baselines, HaveNoDenseMapAndSayItWhenAskedForOne) {
  ExtractorOptions o;
  o.model = "sift";
  const auto ex = CreateBaselineExtractor("sift", o);
  EXPECT_FALSE(ex->dense());
  const cv::Mat pts = (cv::Mat_<float>(1, 2) << 10, 10);
  try {
    ex->DescribeAt(TestImage(64, 64), pts);
    FAIL() << "DescribeAt on SIFT must throw";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("refine-radius"), std::string::npos) << e.what();
  }
  // Refinement through the extractor: off leaves the points, on names the method.
  Features f = ex->Extract(TestImage(64, 64));
  Matches m;
  m.matches0.assign(size_t(f.size()), -1);
  m.scores0.assign(size_t(f.size()), 0.0f);
  RefineOptions off;
  const cv::Mat same = RefineMatchedKeypoints(*ex, TestImage(64, 64), f, f, m, off);
  EXPECT_EQ(cv::norm(same, f.keypoints, cv::NORM_INF), 0.0);
  RefineOptions on;
  on.radius = 2;
  try {
    RefineMatchedKeypoints(*ex, TestImage(64, 64), f, f, m, on);
    FAIL() << "refining SIFT matches must throw";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("sift"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace traqpoint
