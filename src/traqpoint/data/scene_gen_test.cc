// Tests of the scene generator: determinism, exact depth, occlusion, overlaps, the writer.
#include "traqpoint/data/scene_gen.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <set>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "traqpoint/data/frames.h"
#include "traqpoint/geometry/projection.h"
#include "traqpoint/util/files.h"

namespace traqpoint {
namespace {
namespace fs = std::filesystem;
using Eigen::Matrix3d;
using Eigen::Vector3d;

SceneGenOptions TinyOptions(int frames = 6) {
  SceneGenOptions o;
  o.width = 64;
  o.height = 48;
  o.frames = frames;
  o.seed = 7;
  o.texture_max_side = 256;
  return o;
}

const std::vector<PhotoInfo>& Photos() {
  static const std::vector<PhotoInfo> photos = FindPhotos();
  return photos;
}

fs::path TempDir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("traqpoint_scene_test_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

Vector3d Project(const SceneFrame& f, const Vector3d& X) {
  const Vector3d Xc = f.cam_from_world.topLeftCorner<3, 3>() * X +
                      f.cam_from_world.topRightCorner<3, 1>();
  const Vector3d p = f.K * (Xc / Xc.z());
  return Vector3d(p.x(), p.y(), Xc.z());
}

Vector3d Unproject(const SceneFrame& f, double x, double y, double z) {
  const Vector3d Xc = z * (f.K.inverse() * Vector3d(x, y, 1.0));
  const Matrix3d R = f.cam_from_world.topLeftCorner<3, 3>();
  return R.transpose() * (Xc - f.cam_from_world.topRightCorner<3, 1>());
}

TEST(SceneGen, FindsPhotosWithLicences) {
  ASSERT_FALSE(Photos().empty());
  int licensed = 0;
  for (const auto& p : Photos()) licensed += !p.license.empty();
  // Every photo from the Debian packages has a stanza in its copyright file.
  EXPECT_EQ(licensed, int(Photos().size()));
}

TEST(SceneGen, SameSeedSameFramesAnyThreadCount) {
  const SceneGenOptions o = TinyOptions(4);
  const GeneratedScene a = RenderScene(o, Photos(), 1, /*threads=*/1);
  const GeneratedScene b = RenderScene(o, Photos(), 1, /*threads=*/3);
  ASSERT_EQ(a.frames.size(), 4u);
  for (size_t i = 0; i < a.frames.size(); ++i) {
    EXPECT_EQ(cv::norm(a.frames[i].image, b.frames[i].image, cv::NORM_INF), 0.0);
    EXPECT_EQ(cv::norm(a.frames[i].depth, b.frames[i].depth, cv::NORM_INF), 0.0);
    EXPECT_EQ((a.frames[i].cam_from_world - b.frames[i].cam_from_world).norm(), 0.0);
  }
  SceneGenOptions other = o;
  other.seed = 8;
  const GeneratedScene c = RenderScene(other, Photos(), 1, 1);
  EXPECT_GT(cv::norm(a.frames[0].image, c.frames[0].image, cv::NORM_L1), 0.0);
}

// A texture of random grey levels (no photo needed) for the hand-built scenes below.
std::shared_ptr<const MipTexture> NoiseTexture(int size = 128) {
  cv::Mat img(size, size, CV_8UC3);
  cv::RNG rng(3);
  rng.fill(img, cv::RNG::UNIFORM, 0, 256);
  return std::make_shared<const MipTexture>(img);
}

// A wall (plane y = 5, facing -y), a box between it and camera b, and the ground.
Scene WallScene() {
  Scene s;
  s.textures.push_back(NoiseTexture());
  Primitive ground = Primitive::Quad(Vector3d::Zero(), Vector3d::UnitX(), Vector3d::UnitY(), 20, 20);
  ground.casts_shadow = false;
  s.primitives.push_back(ground);
  s.primitives.push_back(
      Primitive::Quad(Vector3d(0, 5, 2), Vector3d::UnitX(), -Vector3d::UnitZ(), 4, 2));
  s.primitives.push_back(Primitive::Box(Vector3d(1.5, 2, 1.5), Vector3d(1, 1, 1.2), 0.3));
  return s;
}

constexpr int kGround = 0, kWall = 1, kBox = 2;

SceneFrame RenderAt(const Scene& scene, const Vector3d& eye, const Vector3d& target) {
  RenderCamera cam;
  cam.width = 64;
  cam.height = 48;
  cam.K << 50, 0, 31.5, 0, 52, 23.5, 0, 0, 1;
  const Vector3d f = (target - eye).normalized();
  const Vector3d right = f.cross(Vector3d::UnitZ()).normalized();
  cam.R.row(0) = right;
  cam.R.row(1) = f.cross(right);
  cam.R.row(2) = f;
  cam.t = -cam.R * eye;
  const RenderOutput r = Render(scene, cam);
  SceneFrame frame;
  frame.depth = r.depth;
  frame.primitive = r.primitive;
  frame.K = cam.K;
  frame.cam_from_world.topLeftCorner<3, 3>() = cam.R;
  frame.cam_from_world.topRightCorner<3, 1>() = cam.t;
  return frame;
}

// Ray through pixel (x, y) of `f` meets the plane y = 5 at this world point (written
// independently of the renderer's intersection code).
Vector3d WallPointThroughPixel(const SceneFrame& f, int x, int y) {
  const Matrix3d R = f.cam_from_world.topLeftCorner<3, 3>();
  const Vector3d c = -R.transpose() * f.cam_from_world.topRightCorner<3, 1>();
  const Vector3d d = R.transpose() * (f.K.inverse() * Vector3d(x, y, 1.0));
  return c + (5.0 - c.y()) / d.y() * d;
}

TEST(SceneRender, DepthAndPosesReprojectExactly) {
  const Scene scene = WallScene();
  const SceneFrame a = RenderAt(scene, Vector3d(-2.5, -4, 1.6), Vector3d(0, 5, 1.8));
  const SceneFrame b = RenderAt(scene, Vector3d(2.0, -3, 2.2), Vector3d(-0.5, 5, 1.5));
  int checked = 0;
  double worst_px = 0, worst_rel = 0;
  for (const auto& pair : {std::make_pair(&a, &b), std::make_pair(&b, &a)}) {
    const SceneFrame& src = *pair.first;
    const SceneFrame& dst = *pair.second;
    for (int y = 0; y < 48; ++y) {
      for (int x = 0; x < 64; ++x) {
        if (src.primitive.at<int>(y, x) != kWall) continue;
        const Vector3d truth = WallPointThroughPixel(src, x, y);
        const Vector3d X = Unproject(src, x, y, src.depth.at<float>(y, x));
        worst_rel = std::max(worst_rel, std::abs(X.y() - 5.0) / 5.0);
        // Where the rendered depth sends the pixel in the other frame vs. the true point.
        const Vector3d p = Project(dst, X), q = Project(dst, truth);
        worst_px = std::max(worst_px, (p.head<2>() - q.head<2>()).norm());
        // And the pixel itself: unprojected then projected back into the source frame.
        const Vector3d back = Project(src, X);
        worst_px = std::max(worst_px, (back.head<2>() - Eigen::Vector2d(x, y)).norm());
        ++checked;
      }
    }
  }
  EXPECT_GT(checked, 500);
  EXPECT_LT(worst_px, 0.1);
  EXPECT_LT(worst_rel, 1e-6);  // float32 depth: ~1e-7 relative
}

TEST(SceneRender, OccludedPointIsHiddenVisibleOneIsSeen) {
  const Scene scene = WallScene();
  // Camera a sees the wall past the box; camera b looks at it from behind the box.
  const SceneFrame a = RenderAt(scene, Vector3d(-3, -3, 1.6), Vector3d(0, 5, 1.6));
  const SceneFrame b = RenderAt(scene, Vector3d(1.8, -1.5, 1.4), Vector3d(1.0, 5, 1.6));
  const Camera cam_a = Camera::FromK(a.K, 64, 48), cam_b = Camera::FromK(b.K, 64, 48);
  const Rigid3d b_from_a =
      Relative(Rigid3d::FromMatrix(a.cam_from_world), Rigid3d::FromMatrix(b.cam_from_world));
  int hidden = 0, seen = 0;
  for (int y = 0; y < 48; ++y) {
    for (int x = 0; x < 64; ++x) {
      if (a.primitive.at<int>(y, x) != kWall) continue;
      const Visibility v = CheckVisibility(Eigen::Vector2d(x, y), a.depth, cam_a, b.depth,
                                           cam_b, b_from_a);
      if (!v.in_bounds) continue;
      const int u = int(std::lround(v.px_target.x())), w = int(std::lround(v.px_target.y()));
      const int there = b.primitive.at<int>(w, u);
      if (there == kBox) {
        ++hidden;
        EXPECT_FALSE(v.visible) << "wall pixel " << x << "," << y << " is behind the box";
      } else if (there == kWall) {
        ++seen;
        EXPECT_TRUE(v.visible) << "wall pixel " << x << "," << y;
        // Nearest-pixel depth differs from the exact point by at most half a pixel of slope.
        EXPECT_NEAR(v.z_projected, v.z_target, 0.02 * v.z_target);
      }
    }
  }
  EXPECT_GT(hidden, 20);
  EXPECT_GT(seen, 20);
}

TEST(SceneRender, MipMappingAveragesFineDetail) {
  // A 1-texel checkerboard seen at 8 texels per pixel must render as flat grey, not as a
  // moire of black and white.
  cv::Mat checker(256, 256, CV_8UC3);
  for (int y = 0; y < 256; ++y)
    for (int x = 0; x < 256; ++x) checker.at<cv::Vec3b>(y, x) = cv::Vec3b::all((x + y) % 2 ? 255 : 0);
  const MipTexture tex(checker);
  double max_dev = 0, max_dev_sharp = 0;
  cv::RNG rng(1);
  for (int i = 0; i < 200; ++i) {
    const double u = rng.uniform(0.0, 256.0), v = rng.uniform(0.0, 256.0);
    max_dev = std::max(max_dev, std::abs(tex.Sample(u, v, 8.0)[0] - 0.5));
    max_dev_sharp = std::max(max_dev_sharp, double(std::abs(tex.Sample(std::round(u), std::round(v), 1.0)[0] - 0.5)));
  }
  EXPECT_LT(max_dev, 0.05);
  EXPECT_GT(max_dev_sharp, 0.45);  // at 1 texel per pixel the pattern is kept
}

TEST(SceneGen, OverlapsSpanTheTrainingRange) {
  // Each camera path must give frames whose co-visibility with others spans [0.1, 0.7], so
  // that star-shaped 5-frame sequences (a reference with >= 4 partners) exist.
  for (auto kind : {TrajectoryKind::kOrbit, TrajectoryKind::kForward, TrajectoryKind::kPan,
                    TrajectoryKind::kScatter}) {
    SceneGenOptions o = TinyOptions(10);
    o.trajectories = {kind};
    o.render.shadows = false;
    o.photometric.blur_probability = o.photometric.motion_blur_probability = 0;
    int references = 0;
    for (int scene = 0; scene < 2; ++scene) {
      const GeneratedScene g = RenderScene(o, Photos(), scene, 2);
      for (size_t i = 0; i < g.frames.size(); ++i) {
        int partners = 0;
        for (size_t j = 0; j < g.frames.size(); ++j) {
          if (i == j) continue;
          const double ov = std::min(SceneFrameOverlap(g.frames[i], g.frames[j], 2),
                                     SceneFrameOverlap(g.frames[j], g.frames[i], 2));
          partners += ov >= 0.1 && ov <= 0.7;
        }
        references += partners >= 4;
      }
    }
    EXPECT_GE(references, 4) << TrajectoryName(kind);
  }
}

// The angle (degrees) between consecutive cameras, averaged over the path.
double MeanTurnDeg(const std::vector<RenderCamera>& cams) {
  double sum = 0;
  for (size_t i = 1; i < cams.size(); ++i) {
    const Matrix3d d = cams[i - 1].R.transpose() * cams[i].R;
    sum += std::acos(std::clamp((d.trace() - 1) / 2, -1.0, 1.0)) * 180 / M_PI;
  }
  return sum / double(cams.size() - 1);
}

// --smooth-paths keeps the path and the field of view (drawn from the same stream), and makes
// the per-frame jitter smooth along the path: consecutive frames turn by much less. Scatter
// viewpoints are unordered and stay as they are.
TEST(SceneGen, SmoothPathsKeepThePathAndTurnLessPerFrame) {
  for (auto kind : {TrajectoryKind::kOrbit, TrajectoryKind::kForward, TrajectoryKind::kPan,
                    TrajectoryKind::kScatter}) {
    SceneGenOptions o = TinyOptions(40);
    o.trajectories = {kind};
    std::vector<RenderCamera> plain, smooth;
    BuildScene(o, Photos(), 0, &plain);
    o.smooth_paths = true;
    BuildScene(o, Photos(), 0, &smooth);
    ASSERT_EQ(plain.size(), 40u);
    ASSERT_EQ(smooth.size(), 40u);
    EXPECT_EQ(plain[0].K, smooth[0].K) << TrajectoryName(kind);
    double max_shift = 0;
    for (size_t i = 0; i < plain.size(); ++i)
      max_shift = std::max(max_shift, (plain[i].Centre() - smooth[i].Centre()).norm());
    const double turn_plain = MeanTurnDeg(plain), turn_smooth = MeanTurnDeg(smooth);
    if (kind == TrajectoryKind::kScatter) {
      EXPECT_EQ(max_shift, 0.0);
      EXPECT_EQ(turn_plain, turn_smooth);
      continue;
    }
    EXPECT_LT(max_shift, 1.5) << TrajectoryName(kind);  // the jitter's spread, not a new path
    EXPECT_LT(turn_smooth, 0.5 * turn_plain)
        << TrajectoryName(kind) << ": " << turn_smooth << " against " << turn_plain << " deg";
  }
}

TEST(SceneGen, WrittenSceneReadsBackExactly) {
  const SceneGenOptions o = TinyOptions(3);
  const GeneratedScene g = RenderScene(o, Photos(), 2, 2);
  const fs::path dir = TempDir("write") / g.name;
  WriteScene(dir, g, o);
  const FrameList list = ReadFrameList(dir);
  ASSERT_EQ(list.frames.size(), 3u);
  EXPECT_EQ(list.extra["trajectory"], TrajectoryName(g.trajectory));
  EXPECT_FALSE(list.extra["photos"][0]["license"].get<std::string>().empty());
  for (size_t i = 0; i < 3; ++i) {
    const FrameRecord& r = list.frames[i];
    EXPECT_EQ(r.width, 64);
    EXPECT_LT((r.K - g.frames[i].K).norm(), 1e-12);
    EXPECT_LT((r.cam_from_world - g.frames[i].cam_from_world).norm(), 1e-12);
    EXPECT_EQ(cv::norm(LoadDepthMap(r.depth), g.frames[i].depth, cv::NORM_INF), 0.0);
    cv::Mat bgr;
    cv::cvtColor(LoadImageRgb(r.image), bgr, cv::COLOR_RGB2BGR);
    EXPECT_EQ(cv::norm(bgr, g.frames[i].image, cv::NORM_INF), 0.0);
  }
  // Same seed, different thread count: identical bytes on disk.
  const GeneratedScene g2 = RenderScene(o, Photos(), 2, 1);
  const fs::path dir2 = TempDir("write2") / g.name;
  WriteScene(dir2, g2, o);
  for (const char* f : {"frames.json", "images/000001.png", "depth/000002.npy"}) {
    EXPECT_EQ(ReadFile(dir / f), ReadFile(dir2 / f)) << f;
  }
}

TEST(SceneGen, LicenceLookUpReadsDep5Stanzas) {
  const fs::path dir = TempDir("licence");
  WriteTextAtomically(dir / "copyright",
                      "Format: https://www.debian.org/doc/packaging-manuals/copyright-format/1.0/\n\n"
                      "Files: nature/Aqua.jpg\n nature/Wood.jpg\nCopyright: 2008, A. Person\n"
                      "License: GPL-2+\n\nFiles: 16.04/Bridge_by_X.jpg\nCopyright: 2018, X\n"
                      "License: CC-BY-SA-4.0\n");
  PhotoInfo wood{"/usr/share/backgrounds/mate/nature/Wood.jpg", "", "", ""};
  LookUpLicense(dir / "copyright", &wood);
  EXPECT_EQ(wood.license, "GPL-2+");
  EXPECT_EQ(wood.copyright, "2008, A. Person");
  PhotoInfo bridge{"/usr/share/backgrounds/Bridge_by_X.jpg", "", "", ""};
  LookUpLicense(dir / "copyright", &bridge);
  EXPECT_EQ(bridge.license, "CC-BY-SA-4.0");
  PhotoInfo other{"/usr/share/backgrounds/Other.jpg", "", "", ""};
  LookUpLicense(dir / "copyright", &other);
  EXPECT_EQ(other.license, "");
}

TEST(SceneGen, LicenceLookUpLetsTheLastMatchingStanzaWin) {
  // DEP-5: "Files: *" comes first and the exceptions after it (endless-sky-data's images/*).
  const fs::path dir = TempDir("licence_last");
  WriteTextAtomically(dir / "copyright",
                      "Format: https://www.debian.org/doc/packaging-manuals/copyright-format/1.0/\n\n"
                      "Files: *\nCopyright: 2012, Code Author\nLicense: GPL-3+\n\n"
                      "Files: images/*\nCopyright: 2014, Photo Author\nLicense: CC-BY-SA-4.0\n");
  PhotoInfo land{"/usr/share/games/endless-sky/images/land/beach0.jpg", "", "", ""};
  LookUpLicense(dir / "copyright", &land);
  EXPECT_EQ(land.license, "CC-BY-SA-4.0");
  EXPECT_EQ(land.copyright, "2014, Photo Author");
  PhotoInfo code{"/usr/share/games/endless-sky/data/map.txt", "", "", ""};
  LookUpLicense(dir / "copyright", &code);
  EXPECT_EQ(code.license, "GPL-3+");
}

TEST(SceneGen, PhotoLibraryHasNoSymlinksOrDuplicatesAndOnlyListedFolders) {
  std::set<fs::path> seen;
  for (const auto& p : Photos()) {
    EXPECT_FALSE(fs::is_symlink(p.path)) << p.path;
    EXPECT_TRUE(seen.insert(fs::canonical(p.path)).second) << "listed twice: " << p.path;
    const PhotoSource* source = nullptr;
    for (const auto& s : KnownPhotoSources()) {
      if (s.package == p.package) source = &s;
    }
    ASSERT_NE(source, nullptr) << p.package;
    bool included = source->include.empty();
    for (const auto& f : source->include) {
      included = included || p.path.string().find(f) != std::string::npos;
    }
    EXPECT_TRUE(included) << p.path << " is not in " << p.package << "'s photo folders";
  }
  // Only the two base packages are guaranteed (scripts/install-deps.sh): 15 + 12 photos.
  EXPECT_GE(Photos().size(), 27u);
  PhotoLibraryOptions base;
  base.packages = BasePhotoPackages();
  EXPECT_EQ(FindPhotos(base).size(), 27u);
}

// Not a check: with TRAQPOINT_SCENE_SAMPLES=DIR set, writes one full-size scene there so a
// person can look at the images (docs/scenes.md describes one).
TEST(SceneGen, WritesFullSizeSampleWhenAsked) {
  const char* dir = std::getenv("TRAQPOINT_SCENE_SAMPLES");
  if (!dir) GTEST_SKIP() << "set TRAQPOINT_SCENE_SAMPLES=DIR to write a sample scene";
  SceneGenOptions o;
  o.frames = std::atoi(std::getenv("TRAQPOINT_SCENE_FRAMES") ? std::getenv("TRAQPOINT_SCENE_FRAMES") : "8");
  const int index = std::getenv("TRAQPOINT_SCENE_INDEX") ? std::atoi(std::getenv("TRAQPOINT_SCENE_INDEX")) : 0;
  const GeneratedScene g = RenderScene(o, Photos(), index, 2);
  WriteScene(fs::path(dir) / g.name, g, o);
  for (size_t i = 0; i < g.frames.size(); ++i) {
    std::printf("frame %zu overlap with 0: %.3f\n", i, SceneFrameOverlap(g.frames[0], g.frames[i]));
  }
  std::printf("trajectory %s\n", TrajectoryName(g.trajectory).c_str());
}

}  // namespace
}  // namespace traqpoint
