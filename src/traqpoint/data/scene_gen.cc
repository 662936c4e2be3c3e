// Scene generator: random layouts of photo-textured solids, camera paths, per-frame lighting
// and camera response changes, and the on-disk writer (frames.json layout).
#include "traqpoint/data/scene_gen.h"

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <exception>
#include <map>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <thread>

#include "traqpoint/data/frames.h"
#include "traqpoint/geometry/projection.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"
#include "traqpoint/util/progress.h"
#include "traqpoint/util/timer.h"

namespace traqpoint {
namespace fs = std::filesystem;
using Eigen::Matrix3d;
using Eigen::Vector2d;
using Eigen::Vector3d;
using Eigen::Vector3f;

// ---------------------------------------------------------------------------------------
// Random numbers.

uint64_t MixSeed(uint64_t a, uint64_t b, uint64_t c) {
  auto mix = [](uint64_t z) {
    z += 0x9e3779b97f4a7c15ULL;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  };
  return mix(mix(mix(a) ^ b) ^ c);
}

SceneRng::SceneRng(uint64_t seed) : state_(MixSeed(seed, 0x5ce4e)) {}

uint64_t SceneRng::Next() {
  uint64_t z = (state_ += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

double SceneRng::Uniform(double lo, double hi) {
  return lo + (hi - lo) * (double(Next() >> 11) * 0x1.0p-53);
}

int SceneRng::UniformInt(int lo, int hi) {
  THROW_CHECK_LE(lo, hi);
  return lo + int(Next() % uint64_t(hi - lo + 1));
}

double SceneRng::Normal() {
  const double u1 = std::max(1e-300, Uniform()), u2 = Uniform();
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
}

// ---------------------------------------------------------------------------------------
// Options.

std::string TrajectoryName(TrajectoryKind kind) {
  switch (kind) {
    case TrajectoryKind::kOrbit:
      return "orbit";
    case TrajectoryKind::kForward:
      return "forward";
    case TrajectoryKind::kPan:
      return "pan";
    case TrajectoryKind::kScatter:
      return "scatter";
  }
  return "?";
}

bool PhotometricOptions::Check() const {
  return exposure_min > 0 && exposure_min <= exposure_max && gamma_min > 0 &&
         gamma_min <= gamma_max && colour_jitter >= 0 && colour_jitter < 1 && noise_min >= 0 &&
         noise_min <= noise_max && blur_probability >= 0 && blur_probability <= 1 &&
         motion_blur_probability >= 0 && motion_blur_probability <= 1;
}

bool SceneGenOptions::Check() const {
  return width >= 16 && height >= 16 && frames >= 1 && fov_min_deg > 1 &&
         fov_min_deg <= fov_max_deg && fov_max_deg < 170 && min_solids >= 0 &&
         min_solids <= max_solids && min_walls >= 0 && min_walls <= max_walls &&
         scene_radius > 0 && background_panels >= 3 && background_radius > 2 * scene_radius &&
         texture_max_side >= 16 && photometric.Check() && render.Check() && photos.Check();
}

namespace {

constexpr double kDeg = M_PI / 180.0;

Json OptionsToJson(const SceneGenOptions& o) {
  Json j;
  j["width"] = o.width;
  j["height"] = o.height;
  j["frames"] = o.frames;
  j["seed"] = o.seed;
  j["fov_deg"] = {o.fov_min_deg, o.fov_max_deg};
  j["solids"] = {o.min_solids, o.max_solids};
  j["walls"] = {o.min_walls, o.max_walls};
  j["scene_radius"] = o.scene_radius;
  j["background_panels"] = o.background_panels;
  j["background_radius"] = o.background_radius;
  j["texture_max_side"] = o.texture_max_side;
  Json kinds = Json::array();
  for (auto k : o.trajectories) kinds.push_back(TrajectoryName(k));
  j["trajectories"] = kinds;
  if (o.smooth_paths) j["smooth_paths"] = true;  // only when on: earlier manifests unchanged
  const auto& p = o.photometric;
  j["photometric"] = {{"exposure", {p.exposure_min, p.exposure_max}},
                      {"gamma", {p.gamma_min, p.gamma_max}},
                      {"colour_jitter", p.colour_jitter},
                      {"sun_drift_deg", p.sun_drift_deg},
                      {"noise", {p.noise_min, p.noise_max}},
                      {"blur_probability", p.blur_probability},
                      {"motion_blur_probability", p.motion_blur_probability}};
  j["render"] = {{"shadows", o.render.shadows}, {"slant_exponent", o.render.slant_exponent}};
  return j;
}

Json PhotoToJson(const PhotoInfo& p) {
  return {{"path", p.path.string()},
          {"package", p.package},
          {"license", p.license},
          {"copyright", p.copyright}};
}

// cam_from_world looking from `eye` at `target` with z up, rolled by `roll` about the axis.
RenderCamera LookAt(const Matrix3d& K, int w, int h, const Vector3d& eye, const Vector3d& target,
                    double roll) {
  const Vector3d f = (target - eye).normalized();
  Vector3d up = Vector3d::UnitZ();
  if (std::abs(f.dot(up)) > 0.99) up = Vector3d::UnitX();
  const Vector3d right = f.cross(up).normalized();
  const Vector3d down = f.cross(right);
  Matrix3d R;
  R.row(0) = right;
  R.row(1) = down;
  R.row(2) = f;
  const Matrix3d Rroll = Eigen::AngleAxisd(roll, Vector3d::UnitZ()).toRotationMatrix();
  RenderCamera cam;
  cam.K = K;
  cam.width = w;
  cam.height = h;
  cam.R = Rroll * R;
  cam.t = -cam.R * eye;
  return cam;
}

struct Pose {
  Vector3d eye, target;
  double roll;
};

Vector3d Horizontal(double angle) { return Vector3d(std::cos(angle), std::sin(angle), 0.0); }

// The per-frame camera noise of a path: by default an independent normal draw per frame.
// With smooth paths (SceneGenOptions::smooth_paths) the draw is still made, so that the
// scene's random stream and everything drawn after the path stay as they are, but the value
// used is a smooth random function of the path parameter s in [0, 1] with the same unit
// spread: a sum of three sines of 0.5-2 cycles per path with random phases (each sine has
// variance 1/2). Consecutive frames then differ by a fraction of the spread, as in a video.
class PathNoise {
 public:
  PathNoise(SceneRng* smooth_rng) : smooth_(smooth_rng != nullptr) {
    if (!smooth_) return;
    for (auto& w : waves_) {
      w.cycles = smooth_rng->Uniform(0.5, 2.0);
      w.phase = smooth_rng->Uniform(0, 2 * M_PI);
    }
  }
  // `draw`: the independent normal drawn for this frame.
  double operator()(double draw, double s) const {
    if (!smooth_) return draw;
    double v = 0;
    for (const auto& w : waves_) v += std::sin(2 * M_PI * w.cycles * s + w.phase);
    return v * std::sqrt(2.0 / double(waves_.size()));
  }

 private:
  struct Wave {
    double cycles = 1, phase = 0;
  };
  bool smooth_;
  std::array<Wave, 3> waves_;
};

// `smooth_rng` (may be null: independent noise) draws the smooth noise's waves.
std::vector<Pose> MakeTrajectory(TrajectoryKind kind, int n, SceneRng& rng,
                                 SceneRng* smooth_rng) {
  std::vector<Pose> poses(n);
  auto frac = [n](int i) { return n > 1 ? double(i) / (n - 1) : 0.0; };
  // Unordered viewpoints have no path to be smooth along.
  if (kind == TrajectoryKind::kScatter) smooth_rng = nullptr;
  auto noise = [smooth_rng]() { return PathNoise(smooth_rng); };
  switch (kind) {
    case TrajectoryKind::kOrbit: {
      const Vector3d centre(rng.Uniform(-1, 1), rng.Uniform(-1, 1), rng.Uniform(0.3, 1.2));
      const double radius = rng.Uniform(7.0, 11.0), height = rng.Uniform(1.2, 3.5);
      const double a0 = rng.Uniform(0, 2 * M_PI);
      const double arc = rng.Uniform(70, 140) * kDeg * (rng.Bernoulli(0.5) ? 1 : -1);
      const PathNoise na = noise(), nr = noise(), nz = noise(), tx = noise(), ty = noise(),
                      tz = noise(), nroll = noise();
      for (int i = 0; i < n; ++i) {
        const double s = frac(i);
        const double a = a0 + arc * s + 0.02 * na(rng.Normal(), s);
        const double r = radius * (1.0 + 0.04 * nr(rng.Normal(), s));
        poses[i].eye = Vector3d(centre.x(), centre.y(), 0) + r * Horizontal(a);
        poses[i].eye.z() = height + 0.2 * nz(rng.Normal(), s);
        const Vector3d jitter(rng.Normal(), rng.Normal(), rng.Normal());
        poses[i].target =
            centre + 0.4 * Vector3d(tx(jitter.x(), s), ty(jitter.y(), s), tz(jitter.z(), s));
        poses[i].roll = 3 * kDeg * nroll(rng.Normal(), s);
      }
      break;
    }
    case TrajectoryKind::kForward: {
      const double b = rng.Uniform(0, 2 * M_PI);
      const Vector3d dir = Horizontal(b), side = Horizontal(b + M_PI / 2);
      const Vector3d start = -rng.Uniform(10.0, 13.0) * dir + rng.Uniform(-2, 2) * side;
      const double length = rng.Uniform(7.0, 11.0), height = rng.Uniform(1.2, 2.0);
      const double sway = rng.Uniform(8, 20) * kDeg, phase = rng.Uniform(0, 2 * M_PI);
      const double pitch = -rng.Uniform(3, 12) * kDeg;
      const PathNoise nyaw = noise(), npitch = noise(), nroll = noise();
      for (int i = 0; i < n; ++i) {
        const double s = frac(i);
        poses[i].eye = start + length * s * dir + 0.4 * std::sin(3 * s + phase) * side;
        poses[i].eye.z() = height + 0.05 * std::sin(20 * s);
        const double yaw = b + sway * std::sin(4 * s + phase) + 0.02 * nyaw(rng.Normal(), s);
        Vector3d look = Horizontal(yaw);
        look.z() = std::tan(pitch + 0.02 * npitch(rng.Normal(), s));
        poses[i].target = poses[i].eye + look;
        poses[i].roll = 2 * kDeg * nroll(rng.Normal(), s);
      }
      break;
    }
    case TrajectoryKind::kPan: {
      const double c = rng.Uniform(0, 2 * M_PI);
      const Vector3d eye0 = rng.Uniform(5.0, 10.0) * Horizontal(c) +
                            Vector3d(0, 0, rng.Uniform(1.3, 2.5));
      const double yaw0 = c + M_PI + rng.Uniform(-50, 50) * kDeg;
      const double sweep = rng.Uniform(80, 160) * kDeg * (rng.Bernoulli(0.5) ? 1 : -1);
      const Vector3d drift = rng.Uniform(0.3, 1.0) * Horizontal(rng.Uniform(0, 2 * M_PI));
      const double pitch = -rng.Uniform(0, 15) * kDeg;
      const PathNoise nyaw = noise(), npitch = noise(), nroll = noise();
      for (int i = 0; i < n; ++i) {
        const double s = frac(i);
        poses[i].eye = eye0 + s * drift;
        Vector3d look = Horizontal(yaw0 + sweep * (s - 0.5) + 0.02 * nyaw(rng.Normal(), s));
        look.z() = std::tan(pitch + 0.05 * npitch(rng.Normal(), s));
        poses[i].target = poses[i].eye + look;
        poses[i].roll = 4 * kDeg * nroll(rng.Normal(), s);
      }
      break;
    }
    case TrajectoryKind::kScatter: {
      const double c = rng.Uniform(0, 2 * M_PI), half = rng.Uniform(50, 90) * kDeg;
      for (int i = 0; i < n; ++i) {
        const double a = c + rng.Uniform(-half, half);
        poses[i].eye = rng.Uniform(6.0, 12.0) * Horizontal(a);
        poses[i].eye.z() = rng.Uniform(1.0, 4.0);
        poses[i].target = Vector3d(1.5 * rng.Normal(), 1.5 * rng.Normal(), rng.Uniform(0.3, 1.5));
        poses[i].roll = 4 * kDeg * rng.Normal();
      }
      break;
    }
  }
  return poses;
}

SurfaceMaterial RandomMaterial(SceneRng& rng, const Scene& scene, double tpm_lo, double tpm_hi,
                               double max_angle) {
  SurfaceMaterial m;
  m.texture = rng.UniformInt(0, int(scene.textures.size()) - 1);
  const MipTexture& tex = *scene.textures[m.texture];
  m.texels_per_metre = rng.Uniform(tpm_lo, tpm_hi);
  m.angle = rng.Uniform(-max_angle, max_angle);
  m.offset = Vector2d(rng.Uniform(0, 2 * tex.width()), rng.Uniform(0, 2 * tex.height()));
  for (int c = 0; c < 3; ++c) m.tint[c] = float(std::clamp(1.0 + 0.08 * rng.Normal(), 0.8, 1.2));
  return m;
}

// Applies the frame's camera response to the linear render; records what was drawn.
cv::Mat ApplyPhotometric(const cv::Mat& linear, const PhotometricOptions& o, SceneRng& rng,
                         uint64_t noise_seed, Json* record) {
  const double exposure =
      std::exp(rng.Uniform(std::log(o.exposure_min), std::log(o.exposure_max)));
  const double gamma = rng.Uniform(o.gamma_min, o.gamma_max);
  cv::Scalar gain;
  for (int c = 0; c < 3; ++c) gain[c] = exposure * (1.0 + rng.Uniform(-1, 1) * o.colour_jitter);
  cv::Mat img;
  cv::multiply(linear, gain, img);
  img = cv::max(img, 0.0);
  cv::pow(img, 1.0 / gamma, img);
  (*record)["exposure"] = exposure;
  (*record)["gamma"] = gamma;
  (*record)["gain_bgr"] = {gain[0], gain[1], gain[2]};
  const double blur_draw = rng.Uniform();
  if (blur_draw < o.blur_probability) {
    const double sigma = rng.Uniform(0.5, 1.5);
    cv::GaussianBlur(img, img, cv::Size(0, 0), sigma, sigma, cv::BORDER_REFLECT);
    (*record)["blur_sigma"] = sigma;
  } else if (blur_draw < o.blur_probability + o.motion_blur_probability) {
    const int length = 2 * rng.UniformInt(1, 4) + 1;  // 3..9 px
    const double angle = rng.Uniform(0, M_PI);
    cv::Mat kernel = cv::Mat::zeros(length, length, CV_32F);
    const double c = (length - 1) / 2.0;
    const cv::Point2d d(std::cos(angle) * c, std::sin(angle) * c);
    cv::line(kernel, cv::Point(cvRound(c - d.x), cvRound(c - d.y)),
             cv::Point(cvRound(c + d.x), cvRound(c + d.y)), cv::Scalar(1.0), 1, cv::LINE_8);
    kernel /= cv::sum(kernel)[0];
    cv::filter2D(img, img, -1, kernel, cv::Point(-1, -1), 0, cv::BORDER_REFLECT);
    (*record)["motion_blur"] = {{"length", length}, {"angle_deg", angle / kDeg}};
  }
  const double noise = rng.Uniform(o.noise_min, o.noise_max);
  (*record)["noise_sigma"] = noise;
  cv::Mat u8;
  if (noise > 0) {
    cv::Mat n(img.size(), CV_32FC3);
    cv::RNG cv_rng(noise_seed);
    cv_rng.fill(n, cv::RNG::NORMAL, 0.0, noise / 255.0);
    img += n;
  }
  img.convertTo(u8, CV_8UC3, 255.0);
  return u8;
}

Eigen::Matrix4d ToMatrix4(const RenderCamera& c) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = c.R;
  T.topRightCorner<3, 1>() = c.t;
  return T;
}

void WriteFrameFiles(const fs::path& dir, const SceneFrame& f) {
  const fs::path image = dir / "images" / (f.name + ".png");
  std::vector<uchar> buf;
  // Compression 3 is ~3x faster than the default and only ~5% larger.
  if (!cv::imencode(".png", f.image, buf, {cv::IMWRITE_PNG_COMPRESSION, 3}))
    THROW_USER_ERROR("cannot encode PNG for ", image.string());
  WriteTextAtomically(image, std::string(buf.begin(), buf.end()));
  SaveDepthNpy(dir / "depth" / (f.name + ".npy"), f.depth);
}

}  // namespace

// ---------------------------------------------------------------------------------------
// Scene construction.

GeneratedScene BuildScene(const SceneGenOptions& options, const std::vector<PhotoInfo>& photos,
                          int index, std::vector<RenderCamera>* cameras) {
  THROW_CHECK(options.Check(), "invalid SceneGenOptions");
  THROW_CHECK(!photos.empty(), "no photos");
  SceneRng rng(MixSeed(options.seed, uint64_t(index), 1));
  GeneratedScene out;
  out.index = index;
  char name[32];
  std::snprintf(name, sizeof(name), "scene_%04d", index);
  out.name = name;
  Scene& scene = out.scene;

  // Photos: a random subset per scene, so scenes differ in content.
  std::vector<int> order(photos.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = int(i);
  for (size_t i = order.size(); i > 1; --i) std::swap(order[i - 1], order[rng.Next() % i]);
  const int num_photos = std::min<int>(int(photos.size()), 12);
  for (int i = 0; i < num_photos; ++i) {
    out.photos.push_back(photos[order[i]]);
    scene.textures.push_back(LoadPhotoTexture(photos[order[i]].path, options.texture_max_side));
  }

  // Camera path first: objects are then placed so that no camera ends up inside one.
  std::vector<TrajectoryKind> kinds = options.trajectories;
  if (kinds.empty()) {
    kinds = {TrajectoryKind::kOrbit, TrajectoryKind::kForward, TrajectoryKind::kPan,
             TrajectoryKind::kScatter};
  }
  out.trajectory = kinds[rng.Next() % kinds.size()];
  // Smooth paths draw their noise's waves from a stream of their own, so every draw below
  // (field of view, objects) comes from the same stream with or without them.
  SceneRng smooth_rng(MixSeed(options.seed, uint64_t(index), 2));
  const std::vector<Pose> poses = MakeTrajectory(out.trajectory, options.frames, rng,
                                                 options.smooth_paths ? &smooth_rng : nullptr);
  const double fov = rng.Uniform(options.fov_min_deg, options.fov_max_deg) * kDeg;
  Matrix3d K = Matrix3d::Identity();
  K(0, 0) = K(1, 1) = 0.5 * options.width / std::tan(0.5 * fov);
  K(0, 2) = 0.5 * (options.width - 1);
  K(1, 2) = 0.5 * (options.height - 1);
  if (cameras) {
    cameras->clear();
    for (const Pose& p : poses) {
      cameras->push_back(LookAt(K, options.width, options.height, p.eye, p.target, p.roll));
    }
  }
  auto clear_of_cameras = [&](const Vector3d& c, double r) {
    for (const Pose& p : poses) {
      if ((p.eye - c).norm() < r + 0.6) return false;
    }
    return true;
  };

  // Ground and far background.
  const double R = options.background_radius;
  Primitive ground = Primitive::Quad(Vector3d::Zero(), Vector3d::UnitX(), Vector3d::UnitY(),
                                     R + 5, R + 5);
  ground.material = RandomMaterial(rng, scene, 60, 200, M_PI);
  ground.casts_shadow = false;
  scene.primitives.push_back(ground);
  const int panels = options.background_panels;
  const double phase = rng.Uniform(0, 2 * M_PI);
  const double top = rng.Uniform(10.0, 18.0), bottom = -1.0;
  const double half_width = R * std::tan(M_PI / panels) * 1.02;
  for (int i = 0; i < panels; ++i) {
    const double a = phase + 2 * M_PI * i / panels;
    const Vector3d c = R * Horizontal(a) + Vector3d(0, 0, 0.5 * (top + bottom));
    Primitive p = Primitive::Quad(c, Horizontal(a + M_PI / 2), -Vector3d::UnitZ(), half_width,
                                  0.5 * (top - bottom));
    p.material = RandomMaterial(rng, scene, 1, 1, 0.0);
    const MipTexture& tex = *scene.textures[p.material.texture];
    // The photo's height spans the panel, like a distant landscape.
    p.material.texels_per_metre = tex.height() / (top - bottom);
    p.material.offset = Vector2d(rng.Uniform(0, tex.width()), 0.5 * tex.height());
    p.material.emissive = true;
    p.casts_shadow = false;
    scene.primitives.push_back(p);
  }

  // Solids and walls, rejected when they would swallow a camera.
  const double sr = options.scene_radius;
  auto random_xy = [&](double radius) {
    const double r = radius * std::sqrt(rng.Uniform()), a = rng.Uniform(0, 2 * M_PI);
    return Vector3d(r * std::cos(a), r * std::sin(a), 0.0);
  };
  const int num_solids = rng.UniformInt(options.min_solids, options.max_solids);
  for (int i = 0; i < num_solids; ++i) {
    for (int attempt = 0; attempt < 30; ++attempt) {
      const Vector3d xy = random_xy(sr);
      const double kind = rng.Uniform(), yaw = rng.Uniform(0, M_PI);
      Primitive p;
      if (kind < 0.4) {
        const Vector3d size(rng.Uniform(0.5, 2.5), rng.Uniform(0.5, 2.5), rng.Uniform(0.4, 3.0));
        p = Primitive::Box(xy + Vector3d(0, 0, 0.5 * size.z()), size, yaw);
      } else if (kind < 0.7) {
        p = Primitive::Prism(xy, rng.UniformInt(3, 6), rng.Uniform(0.4, 1.4),
                             rng.Uniform(0.5, 3.5), yaw);
      } else {
        p = Primitive::Cylinder(xy, rng.Uniform(0.25, 1.0), rng.Uniform(0.5, 3.5));
      }
      p.material = RandomMaterial(rng, scene, 120, 350, 0.2);
      if (!clear_of_cameras(p.bound_centre, p.bound_radius)) continue;
      scene.primitives.push_back(p);
      break;
    }
  }
  const int num_walls = rng.UniformInt(options.min_walls, options.max_walls);
  for (int i = 0; i < num_walls; ++i) {
    for (int attempt = 0; attempt < 30; ++attempt) {
      const Vector3d xy = random_xy(sr + 1.5);
      const double yaw = rng.Uniform(0, M_PI);
      const double w = rng.Uniform(2.0, 5.0), h = rng.Uniform(1.5, 3.5);
      Primitive p = Primitive::Quad(xy + Vector3d(0, 0, 0.5 * h), Horizontal(yaw),
                                    -Vector3d::UnitZ(), 0.5 * w, 0.5 * h);
      p.material = RandomMaterial(rng, scene, 120, 350, 0.1);
      if (!clear_of_cameras(p.bound_centre, p.bound_radius)) continue;
      scene.primitives.push_back(p);
      break;
    }
  }

  // Lighting of the scene; frames move the sun a little (RenderSceneFrame).
  const double elevation = rng.Uniform(25, 65) * kDeg, azimuth = rng.Uniform(0, 2 * M_PI);
  scene.sun_direction = Vector3d(std::cos(elevation) * std::cos(azimuth),
                                 std::cos(elevation) * std::sin(azimuth), std::sin(elevation));
  const float sun = float(rng.Uniform(0.55, 0.85)), amb = float(rng.Uniform(0.3, 0.5));
  scene.sun_colour = sun * Vector3f(0.85f, 0.95f, 1.0f);
  scene.ambient_colour = amb * Vector3f(1.0f, 0.97f, 0.92f);
  scene.sky_horizon = Vector3f(0.92f, 0.88f, 0.85f) * float(rng.Uniform(0.9, 1.05));
  scene.sky_zenith = Vector3f(0.85f, 0.62f, 0.4f) * float(rng.Uniform(0.85, 1.05));
  return out;
}

SceneFrame RenderSceneFrame(const SceneGenOptions& options, const GeneratedScene& gen,
                            const RenderCamera& camera, int frame_index) {
  SceneRng rng(MixSeed(options.seed, uint64_t(gen.index), 1000 + uint64_t(frame_index)));
  Scene scene = gen.scene;  // per-frame lighting
  const double s = options.frames > 1 ? double(frame_index) / (options.frames - 1) - 0.5 : 0.0;
  const double drift = options.photometric.sun_drift_deg * kDeg * s + 2 * kDeg * rng.Normal();
  scene.sun_direction = Eigen::AngleAxisd(drift, Vector3d::UnitZ()) * gen.scene.sun_direction;
  const float flicker = float(std::clamp(1.0 + 0.1 * rng.Normal(), 0.7, 1.3));
  scene.sun_colour *= flicker;

  RenderOutput r = Render(scene, camera, options.render);
  SceneFrame f;
  char name[16];
  std::snprintf(name, sizeof(name), "%06d", frame_index);
  f.name = name;
  f.depth = r.depth;
  f.primitive = r.primitive;
  f.K = camera.K;
  f.cam_from_world = ToMatrix4(camera);
  f.photometric["sun_drift_deg"] = drift / kDeg;
  f.photometric["sun_scale"] = flicker;
  f.image = ApplyPhotometric(r.image, options.photometric, rng,
                             MixSeed(options.seed, uint64_t(gen.index), 5000 + frame_index),
                             &f.photometric);
  return f;
}

namespace {

// Runs body(i) for i in [0, n) on `threads` threads; rethrows the first exception.
void ParallelFor(int n, int threads, const std::function<void(int)>& body) {
  threads = std::max(1, std::min(threads, n));
  if (threads == 1) {
    for (int i = 0; i < n; ++i) body(i);
    return;
  }
  std::atomic<int> next{0};
  std::exception_ptr error;
  std::mutex error_mutex;
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) {
    pool.emplace_back([&]() {
      for (int i; (i = next++) < n;) {
        try {
          body(i);
        } catch (...) {
          std::lock_guard<std::mutex> lock(error_mutex);
          if (!error) error = std::current_exception();
          next = n;
        }
      }
    });
  }
  for (auto& th : pool) th.join();
  if (error) std::rethrow_exception(error);
}

// While frames render on our own threads, OpenCV must not start its own pool per call
// (oversubscription on small machines). Restores the previous setting.
class SerialOpenCv {
 public:
  explicit SerialOpenCv(bool active) : active_(active), saved_(cv::getNumThreads()) {
    if (active_) cv::setNumThreads(1);
  }
  ~SerialOpenCv() {
    if (active_) cv::setNumThreads(saved_);
  }

 private:
  bool active_;
  int saved_;
};

}  // namespace

GeneratedScene RenderScene(const SceneGenOptions& options, const std::vector<PhotoInfo>& photos,
                           int index, int threads, const std::function<void()>& on_frame) {
  std::vector<RenderCamera> cameras;
  GeneratedScene gen = BuildScene(options, photos, index, &cameras);
  gen.frames.resize(cameras.size());
  const SerialOpenCv serial(threads > 1);
  std::mutex mutex;
  ParallelFor(int(cameras.size()), threads, [&](int i) {
    gen.frames[i] = RenderSceneFrame(options, gen, cameras[i], i);
    if (on_frame) {
      std::lock_guard<std::mutex> lock(mutex);
      on_frame();
    }
  });
  return gen;
}

namespace {

FrameList MakeFrameList(const fs::path& dir, const GeneratedScene& gen,
                        const SceneGenOptions& options) {
  FrameList list;
  list.root = dir;
  list.name = gen.name;
  for (const SceneFrame& f : gen.frames) {
    FrameRecord r;
    r.name = f.name;
    r.image = dir / "images" / (f.name + ".png");
    r.depth = dir / "depth" / (f.name + ".npy");
    r.width = f.image.cols;
    r.height = f.image.rows;
    r.K = f.K;
    r.cam_from_world = f.cam_from_world;
    list.frames.push_back(r);
  }
  Json photos = Json::array();
  for (const auto& p : gen.photos) photos.push_back(PhotoToJson(p));
  Json photometric = Json::array();
  for (const SceneFrame& f : gen.frames) photometric.push_back(f.photometric);
  list.extra = {{"generator", "traqpoint make-scenes"},
                {"seed", options.seed},
                {"scene_index", gen.index},
                {"trajectory", TrajectoryName(gen.trajectory)},
                {"photos", photos},
                {"photometric", photometric},
                {"options", OptionsToJson(options)}};
  return list;
}

}  // namespace

void WriteScene(const fs::path& dir, const GeneratedScene& gen, const SceneGenOptions& options) {
  for (const SceneFrame& f : gen.frames) WriteFrameFiles(dir, f);
  WriteFrameList(MakeFrameList(dir, gen, options));
}

MakeScenesStats MakeScenes(const fs::path& out, const SceneGenOptions& options, int num_scenes,
                           int threads) {
  if (!options.Check()) THROW_USER_ERROR("invalid scene generator options");
  if (num_scenes < 1) THROW_USER_ERROR("--scenes must be >= 1");
  const std::vector<PhotoInfo> photos = FindPhotos(options.photos);
  fs::create_directories(out);
  Timer timer;
  ProgressBar bar("make-scenes", int64_t(num_scenes) * options.frames, "frames");
  const SerialOpenCv serial(threads > 1);
  std::mutex mutex;
  Json scenes = Json::array();
  std::map<std::string, Json> used;
  for (int s = 0; s < num_scenes; ++s) {
    std::vector<RenderCamera> cameras;
    GeneratedScene gen = BuildScene(options, photos, s, &cameras);
    gen.frames.resize(cameras.size());
    // A killed or failed run leaves no half-written scene (frames.json paths are relative).
    WriteFolderAtomically(out / gen.name, [&](const fs::path& dir) {
      ParallelFor(int(cameras.size()), threads, [&](int i) {
        SceneFrame f = RenderSceneFrame(options, gen, cameras[i], i);
        WriteFrameFiles(dir, f);
        // Keep only what frames.json needs: images and depth are on disk now.
        f.depth.release();
        f.primitive.release();
        f.image = cv::Mat(f.image.rows, f.image.cols, CV_8UC3, cv::Scalar(0));
        std::lock_guard<std::mutex> lock(mutex);
        gen.frames[i] = std::move(f);
        bar.Tick();
      });
      WriteFrameList(MakeFrameList(dir, gen, options));
    });
    Json photo_names = Json::array();
    for (const auto& p : gen.photos) {
      photo_names.push_back(p.path.string());
      used[p.path.string()] = PhotoToJson(p);
    }
    scenes.push_back({{"name", gen.name},
                      {"trajectory", TrajectoryName(gen.trajectory)},
                      {"frames", int(gen.frames.size())},
                      {"photos", photo_names}});
  }
  bar.Finish();
  MakeScenesStats stats;
  stats.scenes = num_scenes;
  stats.frames = num_scenes * options.frames;
  stats.seconds = timer.Seconds();
  stats.frames_per_second = stats.frames / std::max(1e-9, stats.seconds);
  Json photo_list = Json::array();
  for (const auto& [path, j] : used) photo_list.push_back(j);
  // manifest.json is deterministic (no timings) so that a seed reproduces every byte;
  // the measured speed goes to stats.json.
  WriteJsonFile(out / "manifest.json", {{"generator", "traqpoint make-scenes"},
                                        {"options", OptionsToJson(options)},
                                        {"scenes", scenes},
                                        {"photos", photo_list}});
  WriteJsonFile(out / "stats.json", {{"scenes", stats.scenes},
                                     {"frames", stats.frames},
                                     {"threads", threads},
                                     {"seconds", stats.seconds},
                                     {"frames_per_second", stats.frames_per_second}});
  return stats;
}

double SceneFrameOverlap(const SceneFrame& a, const SceneFrame& b, int stride,
                         double max_rel_depth) {
  THROW_CHECK_GE(stride, 1);
  OverlapOptions o;
  o.grid_step = stride;
  o.visibility.max_relative_depth_error = max_rel_depth;
  // Rendered depth is complete: a pixel without depth is sky, so nothing can be seen there.
  o.visibility.pass_when_target_depth_missing = false;
  const Camera cam_a = Camera::FromK(a.K, a.depth.cols, a.depth.rows);
  const Camera cam_b = Camera::FromK(b.K, b.depth.cols, b.depth.rows);
  const Rigid3d b_from_a = Relative(Rigid3d::FromMatrix(a.cam_from_world),
                                    Rigid3d::FromMatrix(b.cam_from_world));
  return Overlap(a.depth, cam_a, b.depth, cam_b, b_from_a, o);
}

}  // namespace traqpoint
