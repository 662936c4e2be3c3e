// Tests of cameras, poses, projection, visibility, overlap and GT correspondences on
// analytic scenes (planes and a box) whose depth maps are computed exactly.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <functional>
#include <random>

#include "traqpoint/geometry/camera.h"
#include "traqpoint/geometry/point_grid.h"
#include "traqpoint/geometry/pose.h"
#include "traqpoint/geometry/projection.h"

namespace traqpoint {
namespace {

Camera TestCamera(int w = 160, int h = 120, double f = 100) {
  Camera c;
  c.fx = c.fy = f;
  c.cx = (w - 1) / 2.0;
  c.cy = (h - 1) / 2.0;
  c.width = w;
  c.height = h;
  return c;
}

Rigid3d RandomPose(std::mt19937& rng, double rot_deg, double trans) {
  std::normal_distribution<double> n(0, 1);
  Eigen::Vector3d axis(n(rng), n(rng), n(rng));
  const Eigen::Matrix3d R =
      Eigen::AngleAxisd(rot_deg * M_PI / 180, axis.normalized()).toRotationMatrix();
  return {R, Eigen::Vector3d(n(rng), n(rng), n(rng)) * trans};
}

// Renders the depth map of a scene given as "distance along the world ray" function:
// hit(origin, dir) returns the ray parameter of the first surface (or -1).
using RayHit = std::function<double(const Eigen::Vector3d&, const Eigen::Vector3d&)>;
cv::Mat RenderDepth(const Camera& cam, const Rigid3d& cam_from_world, const RayHit& hit) {
  cv::Mat depth(cam.height, cam.width, CV_32F, cv::Scalar(0));
  const Rigid3d world_from_cam = cam_from_world.Inverse();
  const Eigen::Vector3d o = cam_from_world.center();
  for (int y = 0; y < cam.height; ++y) {
    for (int x = 0; x < cam.width; ++x) {
      const Eigen::Vector3d r_cam = cam.Unproject({x, y}, 1.0);  // z = 1
      const Eigen::Vector3d dir = world_from_cam.R * r_cam;
      const double t = hit(o, dir);
      if (t > 0) depth.at<float>(y, x) = static_cast<float>(t);  // z-depth since r_cam.z = 1
    }
  }
  return depth;
}

// A fronto-parallel far plane z = 10 and a near square z = 3, |x|, |y| <= 0.5 (world).
double BoxSceneHit(const Eigen::Vector3d& o, const Eigen::Vector3d& d) {
  const double t_box = (3.0 - o.z()) / d.z();
  const Eigen::Vector3d p = o + t_box * d;
  if (t_box > 0 && std::abs(p.x()) <= 0.5 && std::abs(p.y()) <= 0.5) return t_box;
  return (10.0 - o.z()) / d.z();
}

TEST(Camera, ResizeConventions) {
  const Camera c = TestCamera(160, 120);
  const Camera half = c.Resized(80, 60);
  // A point imaged at pixel u maps to (u + 0.5) * s - 0.5 under the pixel-centre convention.
  const Eigen::Vector3d p(0.3, -0.2, 2.0);
  const Eigen::Vector2d u = c.Project(p), v = half.Project(p);
  EXPECT_NEAR(v.x(), (u.x() + 0.5) * 0.5 - 0.5, 1e-12);
  EXPECT_NEAR(v.y(), (u.y() + 0.5) * 0.5 - 0.5, 1e-12);
  EXPECT_NEAR(half.cx, 39.5, 1e-12);  // still the image centre
  const Camera ref = c.Resized(80, 60, ResizeConvention::kNoHalfPixel);
  EXPECT_NEAR(ref.cx, 39.75, 1e-12);
  EXPECT_NEAR(ref.fx, 50, 1e-12);
  const Camera crop = c.Cropped(10, 20, 50, 40);
  EXPECT_NEAR(crop.Project(p).x(), u.x() - 10, 1e-12);
  EXPECT_NEAR(crop.Project(p).y(), u.y() - 20, 1e-12);
  EXPECT_TRUE(crop.InBounds({49, 39}));
  EXPECT_FALSE(crop.InBounds({49.1, 39}));
  EXPECT_EQ(Camera::FromK(c.K(), 160, 120).K(), c.K());
}

TEST(Pose, ComposeInverseRelative) {
  std::mt19937 rng(3);
  const Rigid3d a = RandomPose(rng, 40, 1), b = RandomPose(rng, 40, 1);
  const Eigen::Vector3d x(0.1, 2, -3);
  EXPECT_LT((a.Inverse().Apply(a.Apply(x)) - x).norm(), 1e-12);
  EXPECT_LT(((a * b).Apply(x) - a.Apply(b.Apply(x))).norm(), 1e-12);
  EXPECT_LT((a.Apply(a.center())).norm(), 1e-12);  // the centre maps to the camera origin
  const Rigid3d b_from_a = Relative(a, b);
  EXPECT_LT((b_from_a.Apply(a.Apply(x)) - b.Apply(x)).norm(), 1e-12);
  EXPECT_LT((Rigid3d::FromMatrix(a.Matrix()).Matrix() - a.Matrix()).norm(), 1e-15);
  EXPECT_NEAR(RotationErrorDeg(a.R, a.R), 0, 1e-6);
  const Eigen::Matrix3d R10 = Eigen::AngleAxisd(10 * M_PI / 180, Eigen::Vector3d::UnitY())
                                  .toRotationMatrix();
  EXPECT_NEAR(RotationErrorDeg(a.R, R10 * a.R), 10, 1e-9);
  EXPECT_NEAR(TranslationAngleErrorDeg({1, 0, 0}, {-1, 0, 0}), 0, 1e-9);
  EXPECT_NEAR(TranslationAngleErrorDeg({1, 0, 0}, {-1, 0, 0}, false), 180, 1e-9);
  EXPECT_NEAR(TranslationAngleErrorDeg({1, 0, 0}, {1, 1, 0}), 45, 1e-9);
}

TEST(Projection, UnprojectProjectRoundTrip) {
  std::mt19937 rng(1);
  const Camera c0 = TestCamera(), c1 = TestCamera(200, 150, 140);
  const Rigid3d T = RandomPose(rng, 20, 0.3);
  std::uniform_real_distribution<double> ux(0, 159), uy(0, 119), ud(1, 20);
  for (int k = 0; k < 100; ++k) {
    const Eigen::Vector2d px(ux(rng), uy(rng));
    const double d = ud(rng);
    EXPECT_LT((c0.Project(c0.Unproject(px, d)) - px).norm(), 1e-9);
    Eigen::Vector2d px1, back;
    double z1, z0;
    ASSERT_TRUE(ProjectToView(px, d, c0, c1, T, &px1, &z1));
    ASSERT_TRUE(ProjectToView(px1, z1, c1, c0, T.Inverse(), &back, &z0));
    EXPECT_LT((back - px).norm(), 1e-9);
    EXPECT_NEAR(z0, d, 1e-9);
  }
}

TEST(Visibility, RejectsOccludedAcceptsVisible) {
  const Camera cam = TestCamera();
  const Rigid3d ref;                                                    // centre (0,0,0)
  const Rigid3d tgt(Eigen::Matrix3d::Identity(), Eigen::Vector3d(-1, 0, 0));  // centre x=1
  const cv::Mat d_ref = RenderDepth(cam, ref, BoxSceneHit);
  const cv::Mat d_tgt = RenderDepth(cam, tgt, BoxSceneHit);
  const Rigid3d T = Relative(ref, tgt);
  // Ref pixel (50, 60) sees the far plane at x = -2.95: hidden behind the box from x = 1.
  ASSERT_NEAR(d_ref.at<float>(60, 50), 10.f, 1e-5);
  const Visibility occluded = CheckVisibility({50, 60}, d_ref, cam, d_tgt, cam, T);
  EXPECT_TRUE(occluded.in_bounds);
  EXPECT_FALSE(occluded.depth_consistent);
  EXPECT_FALSE(occluded.visible);
  EXPECT_NEAR(occluded.z_target, 3.0, 1e-4);
  // Ref pixel (130, 60) sees the far plane at x = +5.05, in front of nothing from x = 1.
  const Visibility far = CheckVisibility({130, 60}, d_ref, cam, d_tgt, cam, T);
  EXPECT_TRUE(far.visible);
  // The box centre is visible in both.
  EXPECT_TRUE(CheckVisibility({80, 60}, d_ref, cam, d_tgt, cam, T).visible);
  // Outside the target image: the far left of the reference.
  const Visibility out = CheckVisibility({2, 60}, d_ref, cam, d_tgt, cam, T);
  EXPECT_FALSE(out.in_bounds);
  EXPECT_FALSE(out.visible);
  // Missing target depth: passes by default, fails when configured.
  cv::Mat holes = d_tgt.clone();
  holes.setTo(0);
  EXPECT_TRUE(CheckVisibility({50, 60}, d_ref, cam, holes, cam, T).visible);
  VisibilityOptions strict;
  strict.pass_when_target_depth_missing = false;
  EXPECT_FALSE(CheckVisibility({50, 60}, d_ref, cam, holes, cam, T, strict).visible);
  // Missing reference depth: not visible unless the reference quirk is on.
  EXPECT_FALSE(CheckVisibility({50, 60}, holes, cam, d_tgt, cam, T).visible);
  VisibilityOptions quirk;
  quirk.pass_when_reference_depth_missing = true;
  EXPECT_TRUE(CheckVisibility({50, 60}, holes, cam, d_tgt, cam, T, quirk).visible);
}

TEST(Overlap, ShiftedPlaneViewsInExpectedRange) {
  const Camera cam = TestCamera();  // footprint at z = 10: 16 m wide
  auto plane = [](const Eigen::Vector3d& o, const Eigen::Vector3d& d) {
    return (10.0 - o.z()) / d.z();
  };
  const Rigid3d ref;
  const cv::Mat d0 = RenderDepth(cam, ref, plane);
  for (double shift : {4.0, 8.0, 12.0}) {
    const Rigid3d tgt(Eigen::Matrix3d::Identity(), Eigen::Vector3d(-shift, 0, 0));
    const cv::Mat d1 = RenderDepth(cam, tgt, plane);
    const double expected = 1.0 - shift / 16.0;
    const double o = Overlap(d0, cam, d1, cam, Relative(ref, tgt));
    EXPECT_NEAR(o, expected, 0.06) << "shift " << shift;
    EXPECT_NEAR(SymmetricOverlap(d0, cam, d1, cam, Relative(ref, tgt)), expected, 0.06);
  }
  // The box occludes part of the far plane from a shifted view: overlap drops below 1.
  const Rigid3d tgt(Eigen::Matrix3d::Identity(), Eigen::Vector3d(-1, 0, 0));
  const cv::Mat b0 = RenderDepth(cam, ref, BoxSceneHit), b1 = RenderDepth(cam, tgt, BoxSceneHit);
  const double o = Overlap(b0, cam, b1, cam, Relative(ref, tgt));
  EXPECT_GT(o, 0.5);
  EXPECT_LT(o, 1.0 - 1.0 / 16.0 - 0.01);
}

TEST(Correspondences, PlanePairMatchesExactHomography) {
  std::mt19937 rng(7);
  const Camera c0 = TestCamera(160, 120, 100), c1 = TestCamera(160, 120, 110);
  // Plane n^T X = dist in camera-0 coordinates (tilted).
  const Eigen::Vector3d n = Eigen::Vector3d(0.2, -0.1, 1).normalized();
  const double dist = 5;
  const Rigid3d T(Eigen::AngleAxisd(0.1, Eigen::Vector3d(0.3, 1, 0.1).normalized())
                      .toRotationMatrix(),
                  Eigen::Vector3d(0.6, 0.1, 0.2));
  auto plane_depth = [](const Camera& cam, const Eigen::Vector3d& nn, double dd) {
    cv::Mat depth(cam.height, cam.width, CV_32F);
    for (int y = 0; y < cam.height; ++y)
      for (int x = 0; x < cam.width; ++x)
        depth.at<float>(y, x) = static_cast<float>(dd / nn.dot(cam.Unproject({x, y}, 1.0)));
    return depth;
  };
  const cv::Mat d0 = plane_depth(c0, n, dist);
  const Eigen::Vector3d n1 = T.R * n;
  const cv::Mat d1 = plane_depth(c1, n1, dist + n1.dot(T.t));
  const Eigen::Matrix3d H = c1.K() * (T.R + T.t * n.transpose() / dist) * c0.K().inverse();
  CorrespondenceOptions opt;
  const auto corr = GroundTruthCorrespondences(d0, c0, d1, c1, T, opt);
  ASSERT_GT(corr.size(), 300u);  // most of the 40 x 30 grid
  double worst = 0;
  for (const auto& m : corr) {
    const Eigen::Vector3d h = H * m.px0.homogeneous();
    worst = std::max(worst, (h.hnormalized() - m.px1).norm());
    EXPECT_LT(m.error, 1.5 * opt.stride);
    EXPECT_EQ(m.cell0, static_cast<int>(m.px0.y() / 4) * 40 + static_cast<int>(m.px0.x() / 4));
  }
  EXPECT_LT(worst, 0.1);
  // Capped count with a seeded subsample: deterministic, sorted, of the requested size.
  opt.max_count = 50;
  const auto a = GroundTruthCorrespondences(d0, c0, d1, c1, T, opt);
  const auto b = GroundTruthCorrespondences(d0, c0, d1, c1, T, opt);
  ASSERT_EQ(a.size(), 50u);
  for (size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i].cell0, b[i].cell0);
  (void)rng;
}

TEST(Correspondences, MutualCheckDropsOccludedPoints) {
  const Camera cam = TestCamera();
  const Rigid3d ref, tgt(Eigen::Matrix3d::Identity(), Eigen::Vector3d(-1, 0, 0));
  const cv::Mat d0 = RenderDepth(cam, ref, BoxSceneHit), d1 = RenderDepth(cam, tgt, BoxSceneHit);
  const auto corr = GroundTruthCorrespondences(d0, cam, d1, cam, Relative(ref, tgt));
  ASSERT_FALSE(corr.empty());
  for (const auto& m : corr) {
    // Far-plane points behind the box as seen from x = 1 must not appear.
    const double z = d0.at<float>(m.px0.y(), m.px0.x());
    const double x_world = (m.px0.x() - cam.cx) / cam.fx * z;
    const double y_world = (m.px0.y() - cam.cy) / cam.fy * z;
    if (z > 9 && std::abs(y_world) < 1.6) EXPECT_FALSE(x_world > -3.9 && x_world < -1.8);
  }
}

}  // namespace
}  // namespace traqpoint

namespace traqpoint {
namespace {

// Every point within the cell size of a query is visited, once, in the documented order; points
// left of and above the origin bucket correctly; far points are not visited.
TEST(PointGrid, VisitsEveryPointWithinTheCellSizeIncludingNegativeCells) {
  cv::RNG rng(4);
  cv::Mat pts(400, 2, CV_32F);
  rng.fill(pts, cv::RNG::UNIFORM, -30.0, 60.0);
  const double r = 4.5;
  const PointGrid grid(pts, r);
  for (int q = 0; q < 200; ++q) {
    const double x = rng.uniform(-35.0, 65.0), y = rng.uniform(-35.0, 65.0);
    std::vector<int> visited;
    grid.ForEachNear(x, y, [&](int i) { visited.push_back(i); });
    std::vector<int> sorted = visited;
    std::sort(sorted.begin(), sorted.end());
    EXPECT_EQ(std::adjacent_find(sorted.begin(), sorted.end()), sorted.end()) << "twice";
    for (int i = 0; i < pts.rows; ++i) {
      const double dx = pts.at<float>(i, 0) - x, dy = pts.at<float>(i, 1) - y;
      const bool near = std::sqrt(dx * dx + dy * dy) <= r;
      const bool seen = std::binary_search(sorted.begin(), sorted.end(), i);
      if (near) EXPECT_TRUE(seen) << "point " << i << " within " << r << " of query " << q;
      // Visited points lie in the 3 x 3 cells: at most 2 cells away on each axis.
      if (seen) EXPECT_LT(std::max(std::abs(dx), std::abs(dy)), 2 * r) << i;
    }
  }
  // The order: cell column offset, then row offset, then index.
  // Cells (0,-1), (0,0), (-1,0) around the query's (0,0).
  cv::Mat three = (cv::Mat_<float>(3, 2) << 5.f, -0.5f, 1.f, 1.f, -0.5f, 5.f);
  std::vector<int> order;
  PointGrid(three, 10.0).ForEachNear(0.0, 0.0, [&](int i) { order.push_back(i); });
  EXPECT_EQ(order, (std::vector<int>{2, 0, 1}));
  order.clear();
  PointGrid(cv::Mat(), 1.0).ForEachNear(0, 0, [&](int i) { order.push_back(i); });
  EXPECT_TRUE(order.empty());
  EXPECT_THROW(PointGrid(three, 0.0), std::exception);
}

}  // namespace
}  // namespace traqpoint
