// `traqpoint make-scenes` and `traqpoint make-homographies`: the generated default data.
#include <cstdio>
#include <map>

#include "traqpoint/cli/command.h"
#include "traqpoint/data/homography_gen.h"
#include "traqpoint/data/scene_gen.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/runtime.h"

namespace traqpoint::cli {
namespace {

struct MakeScenesArgs {
  std::string out;
  int scenes = 10;
  int threads = 0;
  std::vector<std::string> photo_dirs;
  std::vector<std::string> trajectories;
  bool list_photos = false;
  SceneGenOptions options;
};

// `make-scenes --list-photos`: the photo library with licences, and a count per package.
int ListPhotos(const PhotoLibraryOptions& options) {
  const std::vector<PhotoInfo> photos = FindPhotos(options);
  std::map<std::string, int> per_package;
  for (const auto& p : photos) {
    std::printf("%s\t%s\t%s\n", p.path.c_str(), p.package.empty() ? "-" : p.package.c_str(),
                p.license.empty() ? "unknown" : p.license.c_str());
    ++per_package[p.package.empty() ? "(your folders)" : p.package];
  }
  for (const auto& [pkg, n] : per_package) std::printf("# %-28s %4d\n", pkg.c_str(), n);
  std::printf("# %-28s %4zu\n", "total", photos.size());
  return 0;
}

TrajectoryKind ParseTrajectory(const std::string& s) {
  for (auto k : {TrajectoryKind::kOrbit, TrajectoryKind::kForward, TrajectoryKind::kPan,
                 TrajectoryKind::kScatter}) {
    if (TrajectoryName(k) == s) return k;
  }
  THROW_USER_ERROR("--trajectories: unknown kind '", s, "' (orbit, forward, pan, scatter)");
}

std::function<int()> SetupMakeScenes(CLI::App& app) {
  auto a = std::make_shared<MakeScenesArgs>();
  SceneGenOptions& o = a->options;
  app.add_option("--out", a->out, "Output folder (one sub-folder per scene)");
  app.add_option("--scenes", a->scenes, "Number of scenes")->capture_default_str();
  app.add_option("--frames", o.frames, "Frames per scene")->capture_default_str();
  app.add_option("--seed", o.seed, "Random seed (same seed = same bytes)")
      ->capture_default_str();
  app.add_option("--width", o.width, "Image width")->capture_default_str();
  app.add_option("--height", o.height, "Image height")->capture_default_str();
  app.add_option("--fov-min", o.fov_min_deg, "Smallest horizontal field of view (degrees)")
      ->capture_default_str();
  app.add_option("--fov-max", o.fov_max_deg, "Largest horizontal field of view (degrees)")
      ->capture_default_str();
  app.add_option("--trajectories", a->trajectories,
                 "Camera path kinds to draw from: orbit forward pan scatter (default: all)");
  app.add_flag("--smooth-paths", o.smooth_paths,
               "The camera's per-frame jitter (a few degrees of aim and roll) varies smoothly "
               "along the path, as in a video, instead of independently per frame (ours; for "
               "tracking benchmarks: the default moves points beyond a 30 px tracker gate in "
               "about half the frame steps)");
  app.add_option("--photos", a->photo_dirs,
                 "Extra folders of your own photos (in addition to the Debian packages)");
  app.add_option("--photo-packages", o.photos.packages,
                 "Debian packages to take photos from (default: every known package that is "
                 "installed; docs/scenes.md)");
  app.add_flag("--list-photos", a->list_photos,
               "Print the photos the generator would use (path, package, licence) and exit");
  app.add_flag_function("--no-shadows", [&o](std::int64_t) { o.render.shadows = false; },
               "Skip shadow rays (faster, flatter lighting)");
  return [a]() {
    SceneGenOptions& o = a->options;
    for (const auto& t : a->trajectories) o.trajectories.push_back(ParseTrajectory(t));
    for (const auto& d : a->photo_dirs) o.photos.extra_dirs.emplace_back(d);
    if (a->list_photos) return ListPhotos(o.photos);
    if (a->out.empty()) THROW_USER_ERROR("--out is required");
    if (a->scenes < 1) THROW_USER_ERROR("--scenes must be >= 1");
    if (o.frames < 1) THROW_USER_ERROR("--frames must be >= 1");
    if (o.width < 16 || o.height < 16) THROW_USER_ERROR("--width/--height must be >= 16");
    if (!(o.fov_min_deg > 1 && o.fov_min_deg <= o.fov_max_deg && o.fov_max_deg < 170))
      THROW_USER_ERROR("--fov-min/--fov-max must satisfy 1 < min <= max < 170");
    const MakeScenesStats s = MakeScenes(a->out, o, a->scenes, NumThreads());
    std::printf("wrote %d scenes, %d frames to %s in %.1f s (%.2f frames/s, %d threads)\n",
                s.scenes, s.frames, a->out.c_str(), s.seconds, s.frames_per_second,
                NumThreads());
    return 0;
  };
}

std::function<int()> SetupMakeHomographies(CLI::App& app) {
  auto out = std::make_shared<std::string>();
  auto sequences = std::make_shared<int>(10);
  auto photo_dirs = std::make_shared<std::vector<std::string>>();
  auto o = std::make_shared<HomographyGenOptions>();
  app.add_option("--out", *out, "Output folder (one sub-folder per sequence)")->required();
  app.add_option("--sequences", *sequences, "Number of sequences (alternately v_ and i_)")
      ->capture_default_str();
  app.add_option("--seed", o->seed, "Random seed")->capture_default_str();
  app.add_option("--width", o->width, "Image width")->capture_default_str();
  app.add_option("--height", o->height, "Image height")->capture_default_str();
  app.add_option("--photos", *photo_dirs, "Extra folders of your own photos");
  app.add_option("--photo-packages", o->photos.packages,
                 "Debian packages to take photos from (default: every known one installed)");
  return [out, sequences, photo_dirs, o]() {
    for (const auto& d : *photo_dirs) o->photos.extra_dirs.emplace_back(d);
    if (*sequences < 1) THROW_USER_ERROR("--sequences must be >= 1");
    if (!o->Check()) THROW_USER_ERROR("invalid options (--width/--height must be >= 32)");
    MakeHomographySequences(*out, *o, *sequences, NumThreads());
    std::printf("wrote %d sequences to %s\n", *sequences, out->c_str());
    return 0;
  };
}

TRAQPOINT_COMMAND("make-scenes", "Render posed RGB-D scenes textured with photos",
                  SetupMakeScenes);
TRAQPOINT_COMMAND("make-homographies",
                  "Write HPatches-like sequences (1.png..6.png, H_1_k) from photos",
                  SetupMakeHomographies);

}  // namespace
}  // namespace traqpoint::cli
