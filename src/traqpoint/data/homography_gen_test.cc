// Tests of the HPatches-like generator: H files map image 1 onto image k as the warp does.
#include "traqpoint/data/homography_gen.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"

namespace traqpoint {
namespace {
namespace fs = std::filesystem;

HomographyGenOptions Tiny() {
  HomographyGenOptions o;
  o.width = 96;
  o.height = 72;
  o.seed = 3;
  return o;
}

cv::Mat ToCv(const Eigen::Matrix3d& e) {
  cv::Mat m(3, 3, CV_64F);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m.at<double>(r, c) = e(r, c);
  return m;
}

// Mean absolute grey difference between image k and image 1 warped by H, over pixels that
// image 1 covers (away from its border) and that are not black fill.
double WarpError(const cv::Mat& img1, const cv::Mat& imgk, const Eigen::Matrix3d& H) {
  cv::Mat g1, gk, warped, mask1(img1.size(), CV_8U, cv::Scalar(0)), mask;
  cv::cvtColor(img1, g1, cv::COLOR_BGR2GRAY);
  cv::cvtColor(imgk, gk, cv::COLOR_BGR2GRAY);
  cv::rectangle(mask1, cv::Rect(4, 4, img1.cols - 8, img1.rows - 8), cv::Scalar(255), -1);
  cv::warpPerspective(g1, warped, ToCv(H), gk.size(), cv::INTER_LINEAR);
  cv::warpPerspective(mask1, mask, ToCv(H), gk.size(), cv::INTER_NEAREST);
  mask &= (gk > 8) & (warped > 8);
  cv::Mat diff;
  cv::absdiff(warped, gk, diff);
  return cv::mean(diff, mask)[0];
}

TEST(HomographyGen, HFilesMapImageOneOntoImageK) {
  const auto photos = FindPhotos();
  const HomographySequence seq = MakeHomographySequence(Tiny(), photos, 0);
  ASSERT_FALSE(seq.illumination);
  ASSERT_EQ(seq.images.size(), 6u);
  const fs::path dir = fs::temp_directory_path() / "traqpoint_homography_test" / seq.name;
  fs::remove_all(dir);
  WriteHomographySequence(dir, seq);
  for (int k = 2; k <= 6; ++k) {
    const Eigen::Matrix3d H = ReadHomographyFile(dir / ("H_1_" + std::to_string(k)));
    EXPECT_LT((H - seq.H[k - 1]).norm(), 1e-9 * H.norm());
    const cv::Mat img1 = cv::imread((dir / "1.png").string());
    const cv::Mat imgk = cv::imread((dir / (std::to_string(k) + ".png")).string());
    ASSERT_FALSE(imgk.empty());
    // The stored H explains image k; a 2-px error in it does not.
    const double err = WarpError(img1, imgk, H);
    Eigen::Matrix3d shifted = Eigen::Matrix3d::Identity();
    shifted(0, 2) = 2.0;
    const double err_wrong = WarpError(img1, imgk, shifted * H);
    EXPECT_LT(err, 6.0) << "k=" << k;
    EXPECT_GT(err_wrong, 1.3 * err) << "k=" << k;
    EXPECT_GT((H - Eigen::Matrix3d::Identity()).norm(), 1e-3);  // a real viewpoint change
  }
}

// The stage-1 pairs: H explains image 1 from image 0 (lighting off), a seed gives the same
// pair twice, another seed another pair, and relighting changes the pixels but not H.
TEST(HomographyGen, WarpedPhotoPairsAreExplainedByTheirHomography) {
  const auto photos = FindPhotos();
  HomographyGenOptions o = Tiny();
  o.noise_sigma = 0;
  const WarpedPhotoPair a = MakeWarpedPhotoPair(o, photos, 11, 1.0, false);
  ASSERT_EQ(a.image0.size(), cv::Size(96, 72));
  ASSERT_EQ(a.image1.size(), cv::Size(96, 72));
  EXPECT_GT((a.H - Eigen::Matrix3d::Identity()).norm(), 1e-3);
  const double err = WarpError(a.image0, a.image1, a.H);
  Eigen::Matrix3d shifted = Eigen::Matrix3d::Identity();
  shifted(0, 2) = 2.0;
  EXPECT_LT(err, 6.0);
  EXPECT_GT(WarpError(a.image0, a.image1, shifted * a.H), 1.3 * err);
  const WarpedPhotoPair again = MakeWarpedPhotoPair(o, photos, 11, 1.0, false);
  EXPECT_EQ(cv::norm(a.image1, again.image1, cv::NORM_L1), 0.0);
  const WarpedPhotoPair other = MakeWarpedPhotoPair(o, photos, 12, 1.0, false);
  EXPECT_GT((other.H - a.H).norm(), 1e-3);
  const WarpedPhotoPair lit = MakeWarpedPhotoPair(o, photos, 11, 1.0, true);
  EXPECT_EQ((lit.H - a.H).norm(), 0.0);
  EXPECT_GT(cv::norm(lit.image1, a.image1, cv::NORM_L1) / a.image1.total(), 5.0);
  // A lower level is a smaller change of viewpoint.
  double small = 0, large = 0;
  for (uint64_t seed = 0; seed < 8; ++seed) {
    small += (MakeWarpedPhotoPair(o, photos, seed, 0.2, false).H - Eigen::Matrix3d::Identity())
                 .norm();
    large += (MakeWarpedPhotoPair(o, photos, seed, 1.0, false).H - Eigen::Matrix3d::Identity())
                 .norm();
  }
  EXPECT_LT(small, 0.5 * large);
  EXPECT_THROW(MakeWarpedPhotoPair(o, {}, 0), std::exception);
}

TEST(HomographyGen, IlluminationSequencesKeepGeometry) {
  const auto photos = FindPhotos();
  const HomographySequence seq = MakeHomographySequence(Tiny(), photos, 1);
  ASSERT_TRUE(seq.illumination);
  for (int k = 1; k < 6; ++k) {
    EXPECT_EQ((seq.H[k] - Eigen::Matrix3d::Identity()).norm(), 0.0);
    EXPECT_GT(cv::norm(seq.images[0], seq.images[k], cv::NORM_L1) / seq.images[0].total(), 10.0);
  }
  // Deterministic for a seed.
  const HomographySequence again = MakeHomographySequence(Tiny(), photos, 1);
  EXPECT_EQ(cv::norm(seq.images[3], again.images[3], cv::NORM_INF), 0.0);
}

TEST(HomographyGen, MalformedHFileNamesTheFile) {
  const fs::path p = fs::temp_directory_path() / "traqpoint_bad_H_1_2";
  WriteTextAtomically(p, "1 0 0\n0 1 0\n0 0\n");
  try {
    ReadHomographyFile(p);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(p.string()), std::string::npos);
  }
}

}  // namespace
}  // namespace traqpoint
