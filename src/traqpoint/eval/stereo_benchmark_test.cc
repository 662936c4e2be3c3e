// Tests of `eval stereo`: a pair made by shifting an image has a known disparity, SIFT matches
// agree with it, and a wrong map is seen as wrong.
#include "traqpoint/eval/stereo_benchmark.h"

#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "traqpoint/features/demo.h"
#include "traqpoint/util/files.h"

namespace traqpoint {
namespace {
namespace fs = std::filesystem;

TEST(StereoBenchmark, ErrorsAgainstTheDisparityOfTheLeftPixel) {
  cv::Mat disparity(4, 8, CV_32F, cv::Scalar(2.0f));
  disparity.at<float>(1, 5) = 0;  // unknown
  MatchedPoints mp;
  mp.pts0 = {{3.2, 1.0}, {5.0, 1.0}, {6.0, 2.0}, {9.0, 1.0}};
  mp.pts1 = {{1.2, 1.0}, {3.0, 1.0}, {1.0, 2.0}, {7.0, 1.0}};
  const auto e = StereoMatchErrors(mp, disparity);
  ASSERT_EQ(e.size(), 4u);
  EXPECT_NEAR(e[0], 0.0, 1e-9);
  EXPECT_TRUE(std::isnan(e[1]));  // no disparity there
  EXPECT_NEAR(e[2], 3.0, 1e-9);   // 6 - 2 = 4, found at 1
  EXPECT_TRUE(std::isnan(e[3]));  // outside the map
}

TEST(StereoBenchmark, PartnerDistanceAndTruePositionsByHand) {
  cv::Mat disparity(20, 40, CV_32F, cv::Scalar(10.0f));
  disparity.at<float>(3, 30) = 0;  // unknown
  const cv::Mat kp0 = (cv::Mat_<float>(4, 2) << 20, 5,  // truth (10, 5)
                       30, 3,                            // no disparity
                       35, 15,                           // truth (25, 15): nothing near
                       12.4, 8);                         // truth (2.4, 8)
  const cv::Mat kp1 = (cv::Mat_<float>(4, 2) << 11.5, 5, 10, 7.5, 2, 8, 25, 9.5);
  const auto d = StereoPartnerDistances(kp0, kp1, disparity);
  ASSERT_EQ(d.size(), 4u);
  EXPECT_NEAR(d[0], 1.5, 1e-6);  // (11.5, 5), not (10, 7.5) at 2.5
  EXPECT_TRUE(std::isnan(d[1]));
  EXPECT_TRUE(std::isinf(d[2])) << d[2];  // (25, 9.5) is 5.5 px away: beyond the search
  EXPECT_NEAR(d[3], 0.4, 1e-6);
  // A keypoint in the next bucket is still found (4.9 px away, across a bucket border).
  const cv::Mat far = (cv::Mat_<float>(1, 2) << 10, 0.1f);
  EXPECT_NEAR(StereoPartnerDistances(kp0.row(0), far, disparity)[0], 4.9, 1e-5);
  EXPECT_TRUE(StereoPartnerDistances(kp0, cv::Mat(), disparity)[0] > 1e9);
  // The true positions of the left keypoints with a disparity, in their order.
  const cv::Mat truth = StereoTruePositions(kp0, disparity);
  ASSERT_EQ(truth.rows, 3);
  EXPECT_FLOAT_EQ(truth.at<float>(0, 0), 10);
  EXPECT_FLOAT_EQ(truth.at<float>(1, 0), 25);
  EXPECT_FLOAT_EQ(truth.at<float>(1, 1), 15);
  EXPECT_NEAR(truth.at<float>(2, 0), 2.4, 1e-5);
  const cv::Mat off = (cv::Mat_<float>(1, 2) << 8, 5);  // 8 - 10 < 0: leaves the right image
  EXPECT_EQ(StereoTruePositions(off, disparity).rows, 0);
}

// The right image sees the left one shifted left by d = 12 px: x_r = x_l - 12.
TEST(StereoBenchmark, ShiftedPairIsMatchedWithinThreePixelsAndAWrongMapIsNot) {
  const fs::path dir = fs::temp_directory_path() / "traqpoint_stereo_test";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const cv::Mat left = ProceduralImage(320, 240, 5);
  cv::Mat right;
  const cv::Mat shift = (cv::Mat_<double>(2, 3) << 1, 0, -12, 0, 1, 0);
  cv::warpAffine(left, right, shift, left.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT);
  cv::Mat gt(left.size(), CV_8U, cv::Scalar(12)), wrong(left.size(), CV_8U, cv::Scalar(20));
  gt.colRange(0, 12).setTo(0);  // those left pixels leave the right image
  cv::imwrite((dir / "l.png").string(), left);
  cv::imwrite((dir / "r.png").string(), right);
  cv::imwrite((dir / "gt.png").string(), gt);
  cv::imwrite((dir / "wrong.png").string(), wrong);
  StereoBenchmarkOptions o;
  o.left = dir / "l.png";
  o.right = dir / "r.png";
  o.disparity = dir / "gt.png";
  o.methods = {"sift"};
  o.out = dir / "gt";
  const Json good = RunStereoBenchmark(o)["sift"];
  EXPECT_GT(good["num_matches"].get<double>(), 50);
  EXPECT_GT(good["prec@3px"].get<double>(), 90);
  EXPECT_GT(good["judged"].get<double>(), 90);
  EXPECT_TRUE(fs::exists(dir / "gt" / "sift.png"));
  // SIFT finds its keypoints again on a shifted copy; the few near misses had no partner.
  EXPECT_GT(good["repeat@1px"].get<double>(), 60);
  EXPECT_GE(good["repeat@3px"].get<double>(), good["repeat@1px"].get<double>());
  o.disparity = dir / "wrong.png";
  o.out = dir / "wrong";
  const Json bad = RunStereoBenchmark(o)["sift"];
  EXPECT_LT(bad["prec@3px"].get<double>(), 10);
  EXPECT_LT(bad["repeat@3px"].get<double>(), good["repeat@3px"].get<double>() / 2);
  // Half the size: disparities halve with the image.
  o.disparity = dir / "gt.png";
  o.resize = 160;
  o.out = dir / "half";
  EXPECT_GT(RunStereoBenchmark(o)["sift"]["prec@3px"].get<double>(), 85);
  // A disparity map of another size is refused, naming the flags.
  cv::imwrite((dir / "small.png").string(), gt(cv::Rect(0, 0, 100, 100)));
  o.disparity = dir / "small.png";
  o.out = dir / "small";
  try {
    RunStereoBenchmark(o);
    FAIL() << "no error";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("--disparity"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace traqpoint
