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
  o.disparity = dir / "wrong.png";
  o.out = dir / "wrong";
  EXPECT_LT(RunStereoBenchmark(o)["sift"]["prec@3px"].get<double>(), 10);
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
