// Repeatability, localisation error and match precision on a fronto-parallel plane seen by
// a camera that moves sideways: every true position is known by hand.
#include <gtest/gtest.h>

#include "traqpoint/eval/keypoint_metrics.h"

namespace traqpoint {
namespace {

// 64 x 48 images, f = 100 px, plane at 2 m; camera 1 is 0.2 m to the right of camera 0, so
// a point of image 0 appears 100 * 0.2 / 2 = 10 px further left in image 1.
struct Scene {
  DepthView v0, v1;
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  explicit Scene(cv::Size depth_size = {64, 48}) {
    Eigen::Matrix3d K;
    K << 100, 0, 32, 0, 100, 24, 0, 0, 1;
    v0 = {cv::Mat(depth_size, CV_32F, cv::Scalar(2.0)), {64, 48}, K};
    v1 = {cv::Mat(depth_size, CV_32F, cv::Scalar(2.0)), {64, 48}, K};
    T(0, 3) = -0.2;  // x1 = x0 - 0.2
  }
};

cv::Mat Points(std::initializer_list<cv::Point2f> pts) {
  cv::Mat m(int(pts.size()), 2, CV_32F);
  int i = 0;
  for (const auto& p : pts) {
    m.at<float>(i, 0) = p.x;
    m.at<float>(i, 1) = p.y;
    ++i;
  }
  return m;
}

Features Feats(const cv::Mat& kpts) {
  Features f;
  f.keypoints = kpts;
  f.scores = cv::Mat::ones(kpts.rows, 1, CV_32F);
  f.descriptors = cv::Mat::zeros(kpts.rows, 4, CV_32F);
  f.image_size = {64, 48};
  return f;
}

TEST(KeypointMetrics, ProjectionStatusesByHand) {
  Scene s;
  s.v0.depth.at<float>(10, 50) = 0;                                    // a hole in depth 0
  s.v1.depth(cv::Rect(40, 30, 10, 10)).setTo(1.0);                     // an occluder in view 1
  const auto p = ProjectKeypoints(Points({{30, 20}, {5, 20}, {50, 10}, {55, 35}}), s.v0, s.v1, s.T);
  ASSERT_EQ(p.size(), 4u);
  EXPECT_EQ(p[0].status, GtStatus::kVisible);
  EXPECT_NEAR(p[0].uv.x, 20.0, 1e-4);
  EXPECT_NEAR(p[0].uv.y, 20.0, 1e-4);
  EXPECT_EQ(p[1].status, GtStatus::kOutside);   // lands at x = -5
  EXPECT_EQ(p[2].status, GtStatus::kNoDepth);
  EXPECT_EQ(p[3].status, GtStatus::kOccluded);  // lands at (45, 35): view 1 sees 1 m there
  // A point behind camera 1 is outside too.
  Eigen::Matrix4d back = Eigen::Matrix4d::Identity();
  back(2, 3) = -3.0;
  EXPECT_EQ(ProjectKeypoints(Points({{32, 24}}), s.v0, s.v1, back)[0].status, GtStatus::kOutside);
}

void ExpectByHandMetrics(const Scene& s) {
  // Image 0: (30,20) -> (20,20); (40,30) -> (30,30); (5,20) leaves image 1.
  // Image 1: (21,20) -> (31,20); (30,30) -> (40,30); (50,10) -> (60,10), far from image 0's.
  const Features f0 = Feats(Points({{30, 20}, {40, 30}, {5, 20}}));
  const Features f1 = Feats(Points({{21, 20}, {30, 30}, {50, 10}}));
  Matches m;
  m.matches0 = {0, 2, 1};  // right (1 px), wrong, and a match of a point that left image 1
  m.scores0 = {1, 1, 1};
  const KeypointGtMetrics r = ComputeKeypointGtMetrics(f0, f1, m, s.v0, s.v1, s.T, 3.0);
  EXPECT_EQ(r.visible, 5);
  EXPECT_NEAR(r.repeatability, 4.0 / 5.0, 1e-9);
  EXPECT_NEAR(r.localization_error, (1 + 0 + 1 + 0) / 4.0, 1e-5);
  EXPECT_EQ(r.judged_matches, 3);
  EXPECT_NEAR(r.match_precision, 1.0 / 3.0, 1e-9);
}

TEST(KeypointMetrics, RepeatabilityLocalisationAndPrecisionByHand) { ExpectByHandMetrics(Scene()); }

TEST(KeypointMetrics, DepthMapsOfAnotherSizeAreScaledToTheImage) {
  ExpectByHandMetrics(Scene({32, 24}));
}

TEST(KeypointMetrics, NothingToJudgeGivesMinusOne) {
  Scene s;
  s.v0.depth.setTo(0);
  s.v1.depth.setTo(0);
  const Features f0 = Feats(Points({{30, 20}})), f1 = Feats(Points({{20, 20}}));
  Matches m;
  m.matches0 = {0};
  m.scores0 = {1};
  const KeypointGtMetrics r = ComputeKeypointGtMetrics(f0, f1, m, s.v0, s.v1, s.T);
  EXPECT_EQ(r.visible, 0);
  EXPECT_EQ(r.repeatability, -1);
  EXPECT_EQ(r.localization_error, -1);
  EXPECT_EQ(r.match_precision, -1);
  Matches wrong;
  wrong.matches0 = {0, 0};
  EXPECT_THROW(ComputeKeypointGtMetrics(f0, f1, wrong, s.v0, s.v1, s.T), std::exception);
}

}  // namespace
}  // namespace traqpoint
