// `traqpoint colmap`: images -> a COLMAP database (keypoints, descriptors, matches verified
// by colmap's matches_importer) and, with --mapper, a sparse model. `eval sfm` runs the same
// code (ExtractAndMatchForSfm, ImportAndVerifyMatches, RunColmapMapper).
#include <cstdio>
#include <memory>

#include "traqpoint/cli/command.h"
#include "traqpoint/eval/benchmark.h"
#include "traqpoint/eval/colmap_sfm.h"
#include "traqpoint/eval/sfm_benchmark.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/json.h"
#include "traqpoint/util/runtime.h"

namespace traqpoint::cli {
namespace {

struct ColmapArgs {
  std::filesystem::path images, pairs, out;
  std::string model = "auto", matcher;
  int sequential = 0, max_images = 0;
  bool mapper = false;
  SfmBenchmarkOptions defaults;  // max_keypoints, score_threshold, resize, min_matches, camera
};

int Run(ColmapArgs& a) {
  auto& d = a.defaults;
  if (a.sequential < 0) THROW_USER_ERROR("--sequential must be >= 0");
  if (!a.pairs.empty() && a.sequential > 0)
    THROW_USER_ERROR("--pairs and --sequential exclude each other");
  if (d.camera.fx > 0 && d.camera.fy <= 0) d.camera.fy = d.camera.fx;
  d.colmap.num_threads = NumThreads();
  // The checks of `eval sfm`, which runs the same pipeline.
  d.images = a.images;
  d.pairs = a.pairs;
  d.out = a.out;
  d.max_images = a.max_images;
  d.methods = {a.model};
  d.Check();
  std::vector<std::string> names = ListImages(a.images);
  if (a.max_images > 0 && int(names.size()) > a.max_images) names.resize(a.max_images);
  const auto pair_list = SfmPairList(names, a.pairs, a.sequential);
  ExtractorOptions eo;
  eo.model = a.model;
  eo.max_keypoints = d.max_keypoints;
  eo.score_threshold = d.score_threshold;
  eo.resize = d.resize;
  Method method = CreateMethod(a.model, eo, a.matcher);
  const SfmInputs in = ExtractAndMatchForSfm(a.images, names, pair_list, method,
                                             d.min_matches, /*keep_descriptors=*/true);
  const int verified =
      ImportAndVerifyMatches(a.out, in.images, in.pairs, d.camera, d.colmap);
  std::printf("%s: %zu images, %.1f keypoints per image; %zu of %zu pairs imported "
              "(%.1f matches each), %d verified by colmap\n",
              method.name.c_str(), names.size(), in.mean_keypoints, in.pairs.size(),
              pair_list.size(), in.mean_matches, verified);
  std::printf("database: %s\n", (a.out / "database.db").c_str());
  Json summary = {{"method", method.name},
                  {"images", names.size()},
                  {"mean_keypoints", in.mean_keypoints},
                  {"pairs_matched", pair_list.size()},
                  {"pairs_imported", in.pairs.size()},
                  {"pairs_verified", verified},
                  {"mean_matches", in.mean_matches}};
  if (a.mapper) {
    const SfmStats s = RunColmapMapper(a.out, a.images, int(names.size()), d.colmap);
    std::printf("mapper: %d model(s); largest: %d / %d images registered, %d points, "
                "track length %.2f, reprojection error %.3f px\n",
                s.num_models, s.registered_images, s.num_images, s.num_points,
                s.mean_track_length, s.mean_reprojection_error);
    summary["registered_images"] = s.registered_images;
    summary["num_models"] = s.num_models;
    summary["num_points"] = s.num_points;
    summary["mean_track_length"] = s.mean_track_length;
    summary["mean_reproj_error"] = s.mean_reprojection_error;
    if (s.num_models > 0)
      std::printf("open it: colmap gui --database_path %s --image_path %s --import_path "
                  "%s\n",
                  (a.out / "database.db").c_str(), a.images.c_str(),
                  (a.out / "sparse" / "0").c_str());
  }
  WriteJsonFile(a.out / "colmap.json", summary);
  return 0;
}

TRAQPOINT_COMMAND(
    "colmap", "Images -> COLMAP database (keypoints, descriptors, verified matches) [+ mapper]",
    [](CLI::App& app) {
      auto a = std::make_shared<ColmapArgs>();
      auto& d = a->defaults;
      AddDeviceOption(app);
      AddMinProbabilityOption(app);
      app.add_option("--images", a->images, "Folder of images (as COLMAP's --image_path)")
          ->required();
      app.add_option("--out", a->out,
                     "Work folder: database.db, pairs.txt, logs/, sparse/ (with --mapper)")
          ->required();
      app.add_option("--model", a->model,
                     "auto (the shipped model), a model file, or a baseline: sift, rootsift, "
                     "orb, akaze")
          ->capture_default_str();
      app.add_option("--pairs", a->pairs, "Pairs 'name0 name1' per line (default: all pairs)");
      app.add_option("--sequential", a->sequential,
                     "Match each image with the next K only (video-like sequences)")
          ->capture_default_str();
      app.add_option("--max-images", a->max_images, "Only the first N images (0 = all)");
      app.add_option("--matcher", a->matcher, "dual-softmax, mnn or ratio (default: the method's)");
      app.add_option("--max-keypoints", d.max_keypoints)->capture_default_str();
      app.add_option("--score-threshold", d.score_threshold, "TraqPoint score threshold")
          ->capture_default_str();
      app.add_option("--resize", d.resize, "Extract at this long side (0 = full size)");
      app.add_option("--min-matches", d.min_matches, "Pairs with fewer matches are not imported")
          ->capture_default_str();
      app.add_option("--fx", d.camera.fx, "Known shared intrinsics (PINHOLE); default: unknown");
      app.add_option("--fy", d.camera.fy);
      app.add_option("--cx", d.camera.cx);
      app.add_option("--cy", d.camera.cy);
      app.add_option("--colmap", d.colmap.executable, "colmap executable")->capture_default_str();
      app.add_option("--init-min-inliers", d.colmap.init_min_num_inliers,
                     "colmap mapper: inliers of the initial pair")
          ->capture_default_str();
      app.add_flag("--mapper", a->mapper, "Also run colmap mapper and model_analyzer");
      return [a]() { return Run(*a); };
    });

}  // namespace
}  // namespace traqpoint::cli
