// Procedural posed RGB-D scenes textured with real photographs: the training data that needs
// no download (`traqpoint make-scenes`). Layout and conventions: docs/scenes.md, docs/data.md.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "traqpoint/data/render.h"
#include "traqpoint/data/render_texture.h"
#include "traqpoint/util/json.h"

namespace traqpoint {

// Camera paths; each gives the viewpoint changes of one kind of real capture.
enum class TrajectoryKind {
  kOrbit,    // around the scene looking at its centre (object-centric photo collections)
  kForward,  // walking through the scene looking ahead (driving / handheld video)
  kPan,      // rotating in place with a small translation (panoramas, VO turns)
  kScatter,  // unordered viewpoints on one side of the scene (internet photo collections)
};
std::string TrajectoryName(TrajectoryKind kind);

// Per-frame changes of appearance, drawn independently for every frame.
struct PhotometricOptions {
  double exposure_min = 0.6, exposure_max = 1.6;  // multiplicative gain (log-uniform)
  double gamma_min = 0.75, gamma_max = 1.35;      // output = input^(1/gamma)
  double colour_jitter = 0.10;                    // per-channel gain in 1 +- this
  double sun_drift_deg = 35.0;  // sun azimuth change over a sequence (moving shadows)
  double noise_min = 0.5, noise_max = 4.0;        // Gaussian noise sigma (8-bit levels)
  double blur_probability = 0.35;  // Gaussian (defocus) blur, sigma 0.5-1.5 px
  double motion_blur_probability = 0.15;  // linear motion blur, 3-9 px
  bool Check() const;
};

struct SceneGenOptions {
  int width = 640, height = 480;        // image size
  int frames = 30;                      // frames per scene
  uint64_t seed = 0;                    // everything is a function of (seed, scene index)
  double fov_min_deg = 50.0, fov_max_deg = 75.0;  // horizontal field of view range
  int min_solids = 6, max_solids = 12;  // boxes, prisms, cylinders
  int min_walls = 2, max_walls = 5;     // free-standing textured planes
  double scene_radius = 5.0;            // solids and walls stand within this radius (m)
  int background_panels = 8;            // far photo panels around the scene
  double background_radius = 35.0;      // distance of the panels (m)
  int texture_max_side = 1024;          // photos are downscaled to this long side
  // Trajectory kinds to draw from (uniformly); empty = all.
  std::vector<TrajectoryKind> trajectories;
  // The camera's per-frame noise (position, aim and roll jitter of a few degrees) varies
  // smoothly along the path instead of independently per frame, as in a video. The same
  // path, field of view and photos as without (the objects, placed clear of the cameras, can
  // then differ); `scatter` paths are unordered and stay independent.
  bool smooth_paths = false;
  PhotometricOptions photometric;
  RenderOptions render;
  PhotoLibraryOptions photos;
  bool Check() const;
};

// One rendered frame, in the conventions of data/frames.h.
struct SceneFrame {
  std::string name;       // "000000"
  cv::Mat image;          // CV_8UC3 BGR (after photometric changes)
  cv::Mat depth;          // CV_32F z-depth in metres, 0 = sky (exact, before any blur)
  cv::Mat primitive;      // CV_32S index into GeneratedScene::scene.primitives, -1 = sky
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  Eigen::Matrix4d cam_from_world = Eigen::Matrix4d::Identity();
  Json photometric;       // the drawn exposure, gamma, blur, ... (for the metadata)
};

struct GeneratedScene {
  std::string name;                 // "scene_0003"
  int index = 0;
  TrajectoryKind trajectory = TrajectoryKind::kOrbit;
  Scene scene;                      // the geometry (tests project onto known primitives)
  std::vector<PhotoInfo> photos;    // photographs used (textures[i] came from photos[i])
  std::vector<SceneFrame> frames;
};

// Scene layout and camera path for scene `index` (no rendering). Deterministic.
GeneratedScene BuildScene(const SceneGenOptions& options, const std::vector<PhotoInfo>& photos,
                          int index, std::vector<RenderCamera>* cameras);

// Builds and renders scene `index` with `threads` worker threads (frames in parallel). The
// result does not depend on the thread count. `on_frame` (optional) runs after each frame.
GeneratedScene RenderScene(const SceneGenOptions& options, const std::vector<PhotoInfo>& photos,
                           int index, int threads = 1,
                           const std::function<void()>& on_frame = nullptr);
// Renders one frame of a built scene (what RenderScene runs per frame).
SceneFrame RenderSceneFrame(const SceneGenOptions& options, const GeneratedScene& scene,
                            const RenderCamera& camera, int frame_index);

// Writes DIR/frames.json, DIR/images/*.png and DIR/depth/*.npy (docs/data.md layout); the
// photos and their licences go into frames.json "extra".
void WriteScene(const std::filesystem::path& dir, const GeneratedScene& scene,
                const SceneGenOptions& options);

struct MakeScenesStats {
  int scenes = 0, frames = 0;
  double seconds = 0.0;
  double frames_per_second = 0.0;
};

// `traqpoint make-scenes`: renders scenes 0..num_scenes-1 into OUT/scene_XXXX and writes
// OUT/manifest.json (options, photos with licences, speed). Shows a progress bar.
MakeScenesStats MakeScenes(const std::filesystem::path& out, const SceneGenOptions& options,
                           int num_scenes, int threads);

// Co-visibility of frame b from frame a (geometry/projection.h Overlap): fraction of a's
// valid-depth pixels (sampled every `stride` px) that project inside b with relative depth
// error < `max_rel_depth`; pixels of b without depth (sky) count as not visible.
double SceneFrameOverlap(const SceneFrame& a, const SceneFrame& b, int stride = 4,
                         double max_rel_depth = 0.2);

// Deterministic random numbers that do not depend on the standard library's distributions
// (std::uniform_real_distribution differs between implementations; bytes must not).
class SceneRng {
 public:
  explicit SceneRng(uint64_t seed);
  uint64_t Next();
  double Uniform(double lo = 0.0, double hi = 1.0);
  int UniformInt(int lo, int hi);  // inclusive
  double Normal();
  bool Bernoulli(double p) { return Uniform() < p; }

 private:
  uint64_t state_;
};

// Mixes seeds (splitmix64 of a combination), e.g. MixSeed(seed, scene, frame).
uint64_t MixSeed(uint64_t a, uint64_t b, uint64_t c = 0);

}  // namespace traqpoint
