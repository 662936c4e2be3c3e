// Tests of the pose, homography, VO and tracking metrics on generated data with known answers.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <random>

#include "traqpoint/eval/homography_metrics.h"
#include "traqpoint/eval/localize_benchmark.h"
#include "traqpoint/eval/pose_metrics.h"
#include "traqpoint/eval/tracker.h"
#include "traqpoint/eval/vo.h"

namespace traqpoint {
namespace {

const double kInf = std::numeric_limits<double>::infinity();

cv::Matx33d RotationFromAxisAngle(const cv::Vec3d& rvec) {
  cv::Matx33d R;
  cv::Rodrigues(rvec, R);
  return R;
}

cv::Point2d Project(const cv::Matx33d& K, const cv::Vec3d& Xc) {
  const cv::Vec3d p = K * Xc;
  return {p[0] / p[2], p[1] / p[2]};
}

// Random points in front of camera 0 and their projections in camera 0 and camera 1
// (x1 = R x0 + t).
void MakePair(const cv::Matx33d& K, const cv::Matx33d& R, const cv::Vec3d& t, int n,
              std::mt19937& rng, std::vector<cv::Point2d>* p0, std::vector<cv::Point2d>* p1) {
  std::uniform_real_distribution<double> u(-1, 1), z(4, 8);
  while (int(p0->size()) < n) {
    const cv::Vec3d X(2 * u(rng), 1.5 * u(rng), z(rng));
    const cv::Vec3d X1 = R * X + t;
    if (X1[2] <= 0.5) continue;
    p0->push_back(Project(K, X));
    p1->push_back(Project(K, X1));
  }
}

TEST(PoseAuc, HandComputedCurves) {
  // Curve (0,0) (1,.25) (2,.5) (3,.75) then flat to the threshold.
  const auto a = PoseAuc({3, 1, kInf, 2}, {4, 2, 1, 10});
  EXPECT_NEAR(a[0], (0.125 + 0.375 + 0.625 + 0.75) / 4, 1e-12);
  EXPECT_NEAR(a[1], (0.125 + 0.25) / 2, 1e-12);  // e=2 is not < 2: held at .25
  EXPECT_NEAR(a[2], 0.0, 1e-12);                 // (0,0) -> (1, 0)
  EXPECT_NEAR(a[3], (0.125 + 0.375 + 0.625 + 0.75 * 7) / 10, 1e-12);
  EXPECT_EQ(PoseAuc({}, {5})[0], 0.0);
  EXPECT_NEAR(PoseAuc({0, 0}, {5})[0], 1.0, 1e-12);
  EXPECT_NEAR(PoseAuc({kInf, NAN}, {5})[0], 0.0, 1e-12);
}

TEST(PoseMetrics, ExactCorrespondencesGiveAuc100AndWrongPoseGives0) {
  const cv::Matx33d K(600, 0, 320, 0, 610, 240, 0, 0, 1);
  std::mt19937 rng(3);
  std::vector<double> errors, wrong;
  for (int k = 0; k < 5; ++k) {
    const cv::Matx33d R = RotationFromAxisAngle({0.05 * k, 0.1, -0.03});
    const cv::Vec3d t(0.5, 0.1 * k, 0.2);
    std::vector<cv::Point2d> p0, p1;
    MakePair(K, R, t, 300, rng, &p0, &p1);
    const auto est = EstimateRelativePose(p0, p1, K, K);
    ASSERT_TRUE(est.success);
    EXPECT_GE(est.num_inliers, 290);
    errors.push_back(RelativePoseErrorDeg(est, R, t));
    EXPECT_LT(errors.back(), 0.1);
    // Same estimate against another GT: rotation off by 30 degrees.
    wrong.push_back(RelativePoseErrorDeg(est, RotationFromAxisAngle({0.0, 0.52, 0}) * R, t));
    EXPECT_GT(wrong.back(), 20);
  }
  const auto auc = PoseAuc(errors, {5, 10, 20});
  EXPECT_GT(auc[0], 0.98);  // 100 in percent up to the sub-0.1 degree errors
  EXPECT_EQ(PoseAuc(wrong, {5, 10, 20})[0], 0.0);
}

TEST(PoseMetrics, FailureIsInfiniteAndErrorsFold) {
  const cv::Matx33d K = cv::Matx33d::eye();
  const auto est = EstimateRelativePose({{0, 0}, {1, 1}}, {{0, 0}, {1, 1}}, K, K);
  EXPECT_FALSE(est.success);
  EXPECT_EQ(RelativePoseErrorDeg(est, cv::Matx33d::eye(), {1, 0, 0}), kInf);
  EXPECT_NEAR(TranslationErrorDeg({-1, 0, 0}, {1, 0, 0}), 0.0, 1e-9);  // sign ambiguity
  EXPECT_NEAR(TranslationErrorDeg({0, 1, 0}, {1, 0, 0}), 90.0, 1e-9);
  EXPECT_NEAR(RotationErrorDeg(RotationFromAxisAngle({0, 0, M_PI / 6}), cv::Matx33d::eye()), 30.0,
              1e-9);
  EXPECT_THROW(RelativePoseOptions({0.0, 0.99}).Check(), std::exception);
}

TEST(HomographyMetrics, SyntheticWarp) {
  const cv::Matx33d H(0.9, 0.1, 20, -0.05, 1.1, 10, 1e-4, 2e-4, 1);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> ux(0, 640), uy(0, 480);
  std::vector<cv::Point2d> p0, p1;
  for (int i = 0; i < 200; ++i) {
    const cv::Point2d p(ux(rng), uy(rng));
    p0.push_back(p);
    // 152 exact, 48 off by 4, 8, 20 or 50 px (12 each; all RANSAC outliers at 3 px).
    const double off = i < 152 ? 0 : std::vector<double>{4, 8, 20, 50}[i % 4];
    p1.push_back(WarpPoint(H, p) + cv::Point2d(off, 0));
  }
  const auto est = EstimateHomography(p0, p1);
  ASSERT_TRUE(est.success);
  EXPECT_LT(MeanCornerError(est, H, {640, 480}), 0.01);
  const auto acc = MatchingAccuracy(p0, p1, H, {1, 3, 5, 10});
  EXPECT_NEAR(acc[0], 152.0 / 200, 1e-12);
  EXPECT_NEAR(acc[1], 152.0 / 200, 1e-12);
  EXPECT_NEAR(acc[2], (152.0 + 12) / 200, 1e-12);
  EXPECT_NEAR(acc[3], (152.0 + 24) / 200, 1e-12);
  EXPECT_EQ(est.num_inliers, 152);
  // A 10-px shift of the estimate moves every corner by 10 px.
  HomographyEstimate shifted = est;
  shifted.H = cv::Matx33d(1, 0, 10, 0, 1, 0, 0, 0, 1) * H;
  EXPECT_NEAR(MeanCornerError(shifted, H, {640, 480}), 10.0, 1e-6);
  EXPECT_EQ(MeanCornerError(HomographyEstimate{}, H, {640, 480}), kInf);
  EXPECT_FALSE(EstimateHomography({{0, 0}}, {{0, 0}}).success);
}

// A camera driving forward on a gentle curve over a field of points, as KITTI.
std::vector<CameraToWorld> MakeTrajectory(int n) {
  std::vector<CameraToWorld> gt;
  for (int i = 0; i < n; ++i) {
    CameraToWorld p;
    const double yaw = 0.03 * i;
    p.R = RotationFromAxisAngle({0, yaw, 0});
    p.c = cv::Vec3d(0.2 * i * i * 0.03, 0.01 * i, 1.0 * i);
    gt.push_back(p);
  }
  return gt;
}

TEST(Vo, RecoversGeneratedTrajectory) {
  const cv::Matx33d K(700, 0, 600, 0, 700, 185, 0, 0, 1);
  const auto gt = MakeTrajectory(15);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> ux(-20, 20), uy(-3, 3), uz(-5, 40);
  std::vector<cv::Vec3d> world;
  for (int i = 0; i < 3000; ++i) world.emplace_back(ux(rng), uy(rng), uz(rng));
  std::normal_distribution<double> noise(0, 0.3);
  std::vector<std::pair<std::vector<cv::Point2d>, std::vector<cv::Point2d>>> matches;
  for (size_t k = 1; k < gt.size(); ++k) {
    std::vector<cv::Point2d> a, b;
    for (const auto& X : world) {
      const cv::Vec3d x0 = gt[k - 1].R.t() * (X - gt[k - 1].c);
      const cv::Vec3d x1 = gt[k].R.t() * (X - gt[k].c);
      if (x0[2] < 1 || x1[2] < 1) continue;
      const cv::Point2d q0 = Project(K, x0), q1 = Project(K, x1);
      if (q0.x < 0 || q0.x > 1240 || q0.y < 0 || q0.y > 375) continue;
      a.push_back(q0 + cv::Point2d(noise(rng), noise(rng)));
      b.push_back(q1 + cv::Point2d(noise(rng), noise(rng)));
    }
    ASSERT_GT(a.size(), 100u);
    matches.emplace_back(a, b);
  }
  const VoResult vo = RunMonoVo(matches, K, gt);
  EXPECT_EQ(vo.failed_steps, 0);
  const TrajectoryErrors e = CompareTrajectories(vo.poses, gt);
  EXPECT_LT(e.ate, 0.1);  // metres, over a 14 m path
  EXPECT_LT(e.mte, 0.25);
  EXPECT_LT(e.rotation_error_deg, 0.5);
  // A trajectory shifted by 3 m along x has ATE = MTE = 3.
  auto shifted = gt;
  for (auto& p : shifted) p.c[0] += 3;
  const auto s = CompareTrajectories(shifted, gt);
  EXPECT_NEAR(s.ate, 3.0, 1e-9);
  EXPECT_NEAR(s.mte, 3.0, 1e-9);
  // Height (y) is not part of the x-z error.
  for (auto& p : shifted) p.c = gt[&p - &shifted[0]].c + cv::Vec3d(0, 5, 0);
  EXPECT_NEAR(CompareTrajectories(shifted, gt).ate, 0.0, 1e-12);
}

cv::Mat Row(std::initializer_list<float> v) { return cv::Mat(std::vector<float>(v)).t(); }

TEST(Tracker, ExactMatchesGiveKnownLengths) {
  // 4 points with distinct descriptors; frames 0..4.
  // p0: seen in all 5 frames -> one track of length 5.
  // p1: frames 0,1,3,4 (one missing) -> one track of length 4.
  // p2: frames 0,3,4 (two missing) -> tracks of length 1 and 2.
  // p3: frames 0,1 then moves 40 px (beyond 30) -> lengths 2 and 3.
  const cv::Mat desc[4] = {Row({1, 0, 0, 0}), Row({0, 1, 0, 0}), Row({0, 0, 1, 0}),
                           Row({0, 0, 0, 1})};
  Tracker tracker;
  for (int f = 0; f < 5; ++f) {
    cv::Mat kps(0, 2, CV_32F), ds(0, 4, CV_32F);
    auto add = [&](int id, float x, float y) {
      kps.push_back(Row({x, y}));
      ds.push_back(desc[id]);
    };
    add(0, 100 + 5 * f, 100);
    if (f != 2) add(1, 200, 100 + 10 * f);
    if (f == 0 || f >= 3) add(2, 300, 300);
    add(3, 400 + (f >= 2 ? 40 : 0), 50);
    tracker.AddFrame(kps, ds);
  }
  std::vector<int> lengths;
  for (const auto& t : tracker.tracks()) lengths.push_back(t.length());
  EXPECT_EQ(lengths, (std::vector<int>{5, 4, 1, 2, 3, 2}));  // in order of birth
  const auto hist = tracker.LengthHistogram();
  EXPECT_EQ(hist, (std::vector<int>{0, 1, 2, 1, 1, 1}));
  EXPECT_NEAR(tracker.MeanTrackLength(), (5 + 4 + 2 + 2 + 3) / 5.0, 1e-12);
  // Live lengths (>= 2) per frame: f1 {2,2,2}; f2 {3}; f3 {4,3,2}... computed by hand:
  // f1: p0 2, p1 2, p3 2 -> 2.   f2: p0 3 (p1 missing, p3 new) -> 3.
  // f3: p0 4, p1 3, p3' 2 -> 3.  f4: p0 5, p1 4, p2' 2, p3' 3 -> 3.5.
  const auto& live = tracker.per_frame_live_length();
  ASSERT_EQ(live.size(), 4u);
  EXPECT_NEAR(live[0], 2.0, 1e-12);
  EXPECT_NEAR(live[1], 3.0, 1e-12);
  EXPECT_NEAR(live[2], 3.0, 1e-12);
  EXPECT_NEAR(live[3], 3.5, 1e-12);
  EXPECT_NEAR(tracker.Aktl(), (2 + 3 + 3 + 3.5) / 4, 1e-12);
}

TEST(Tracker, CosineGateAndBinaryDescriptors) {
  Tracker tracker;
  cv::Mat k0 = (cv::Mat_<float>(1, 2) << 10, 10), k1 = (cv::Mat_<float>(1, 2) << 12, 10);
  tracker.AddFrame(k0, Row({1, 0}));
  tracker.AddFrame(k1, Row({0.4f, 0.9165f}));  // cosine 0.4 < 0.5: a new track
  EXPECT_EQ(tracker.tracks().size(), 2u);
  Tracker binary;
  cv::Mat b0(1, 32, CV_8U, cv::Scalar(0)), b1 = b0.clone();
  b1.colRange(0, 4).setTo(255);  // 32 of 256 bits differ: similarity 0.75
  binary.AddFrame(k0, b0);
  binary.AddFrame(k1, b1);
  EXPECT_EQ(binary.tracks().size(), 1u);
  EXPECT_EQ(binary.tracks()[0].length(), 2);
}

// Umeyama alignment (eval localize maps the model into the GT frame with it): a known
// similarity is recovered from noise-free points, and fewer than 3 points are refused.
TEST(Localize, AlignSimilarityRecoversAKnownTransform) {
  const double s = 2.5;
  const cv::Vec3d axis(0.3, -0.5, 0.8);
  cv::Matx33d R;
  cv::Rodrigues(axis, R);
  const cv::Vec3d t(1.0, -2.0, 0.5);
  std::vector<cv::Vec3d> a, b;
  for (int i = 0; i < 8; ++i) {
    const cv::Vec3d x(std::sin(i * 1.3), std::cos(i * 0.7) * 2, 0.1 * i * i);
    a.push_back(x);
    b.push_back(s * (R * x) + t);
  }
  const Similarity3 sim = AlignSimilarity(a, b);
  EXPECT_NEAR(sim.s, s, 1e-9);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(sim.t[i], t[i], 1e-9);
    for (int j = 0; j < 3; ++j) EXPECT_NEAR(sim.R(i, j), R(i, j), 1e-9);
  }
  for (size_t i = 0; i < a.size(); ++i) EXPECT_LT(cv::norm(sim.Apply(a[i]) - b[i]), 1e-9);
  EXPECT_THROW(AlignSimilarity({a[0], a[1]}, {b[0], b[1]}), std::exception);
}

}  // namespace
}  // namespace traqpoint
