// `traqpoint demo` (the main job, run by scripts/run.sh): TraqPoint vs SIFT on image pairs
// with a known homography; match drawings and a summary in --out.
#include <memory>

#include "traqpoint/cli/command.h"
#include "traqpoint/features/demo.h"

namespace traqpoint::cli {
namespace {

TRAQPOINT_COMMAND(
    "demo", "Extract and match warped image pairs with TraqPoint and SIFT (main job)",
    [](CLI::App& app) {
      auto o = std::make_shared<DemoOptions>();
      AddDeviceOption(app);
      AddMinProbabilityOption(app);
      app.add_option("--out", o->out, "Output folder")->required();
      app.add_option("--model", o->model,
                     "auto (a model file under models/, else traqpoint-s) or any --model spec")
          ->capture_default_str();
      app.add_option("--max-keypoints", o->max_keypoints, "Keypoints per image")
          ->capture_default_str();
      app.add_option("--score-threshold", o->score_threshold,
                     "TraqPoint: drop keypoints with score <= this (after top-k; 0 = keep all)")
          ->capture_default_str();
      app.add_option("--pairs", o->num_pairs, "Number of image pairs")->capture_default_str();
      app.add_option("--image-dir", o->image_dir, "Photos to use (procedural images if none)")
          ->capture_default_str();
      app.add_option("--seed", o->seed, "Seed of the homographies")->capture_default_str();
      app.add_option("--inlier-threshold", o->inlier_threshold, "Inlier reprojection error, px")
          ->capture_default_str();
      app.add_flag("--save-pairs", o->save_pairs,
                   "Also write each pair's images and homography (<pair>_0.png, <pair>_1.png, "
                   "<pair>_H.txt, image 0 -> image 1)");
      AddRefineOptions(app, &o->refine);
      return [o]() {
        RunDemo(*o);
        return 0;
      };
    });

}  // namespace
}  // namespace traqpoint::cli
