// PlaceKeypointsByFlow: one position per keypoint, placed from its latest earlier match.
#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "traqpoint/eval/sfm_benchmark.h"
#include "traqpoint/features/test_images.h"

namespace traqpoint {
namespace {
namespace fs = std::filesystem;

TEST(PlaceKeypointsByFlow, PlacesEachMatchedKeypointOnceFromItsLatestEarlierMatch) {
  // Three frames of one texture moving by `shift[i]`; image 1 and 2's keypoints sit 1 px off
  // their truths. Image 2's keypoints are matched to image 0 and to image 1 (given as the pair
  // (2, 1): the order must not matter), so they are placed from image 1, after it was placed.
  const fs::path dir = fs::temp_directory_path() / "traqpoint_sfm_flow_test";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const cv::Mat base = testing::SmoothNoise(200, 160, 21);
  const cv::Point2f shift[3] = {{0, 0}, {1.5f, 1.0f}, {3.2f, 1.8f}};
  SfmInputs in;
  std::vector<cv::Point2f> truth;
  for (int y = 40; y <= 120; y += 20)
    for (int x = 40; x <= 160; x += 30) truth.emplace_back(float(x), float(y));
  const int n = int(truth.size());
  for (int i = 0; i < 3; ++i) {
    const std::string name = "f" + std::to_string(i) + ".png";
    const cv::Mat frame = testing::Translated(base, shift[i].x, shift[i].y);
    ASSERT_TRUE(cv::imwrite((dir / name).string(), frame));
    cv::Mat kp(n + 1, 2, CV_32F);  // + one unmatched keypoint
    for (int k = 0; k < n; ++k) {
      const float off = i == 0 ? 0.0f : 1.0f;
      kp.at<float>(k, 0) = truth[size_t(k)].x + shift[i].x + off;
      kp.at<float>(k, 1) = truth[size_t(k)].y + shift[i].y - off;
    }
    kp.at<float>(n, 0) = 10;
    kp.at<float>(n, 1) = 10;
    in.images.push_back({name, base.size(), kp, {}});
  }
  SfmPairMatches p01{0, 1, {}}, p02{0, 2, {}}, p21{2, 1, {}};
  for (int k = 0; k < n; ++k) {
    p01.matches.emplace_back(k, k);
    p02.matches.emplace_back(k, k);
    p21.matches.emplace_back(k, k);
  }
  in.pairs = {p01, p02, p21};
  SfmInputs off = in;
  RefineOptions o;
  EXPECT_EQ(PlaceKeypointsByFlow(dir, &off, o), 0);  // flow_window 0: nothing moves
  EXPECT_EQ(cv::norm(off.images[2].keypoints, in.images[2].keypoints, cv::NORM_INF), 0);
  o.flow_window = 15;
  EXPECT_EQ(PlaceKeypointsByFlow(dir, &in, o), 2 * n);
  for (int i = 0; i < 3; ++i)
    for (int k = 0; k < n; ++k) {
      EXPECT_NEAR(in.images[size_t(i)].keypoints.at<float>(k, 0), truth[size_t(k)].x + shift[i].x,
                  0.1)
          << i << " " << k;
      EXPECT_NEAR(in.images[size_t(i)].keypoints.at<float>(k, 1), truth[size_t(k)].y + shift[i].y,
                  0.1)
          << i << " " << k;
    }
  EXPECT_FLOAT_EQ(in.images[2].keypoints.at<float>(n, 0), 10);  // unmatched: unchanged
  // A missing image is named.
  fs::remove(dir / "f1.png");
  SfmInputs again = off;
  try {
    PlaceKeypointsByFlow(dir, &again, o);
    ADD_FAILURE() << "no error";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("f1.png"), std::string::npos) << e.what();
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace traqpoint
