// `traqpoint eval pose|homography|stereo|vo|sfm|localize|ablation`: benchmark commands (options only; the work is
// in eval/).
#include <cstdio>

#include "traqpoint/cli/command.h"
#include "traqpoint/eval/ablation.h"
#include "traqpoint/eval/seeds.h"
#include "traqpoint/eval/homography_benchmark.h"
#include "traqpoint/eval/stereo_benchmark.h"
#include "traqpoint/eval/localize_benchmark.h"
#include "traqpoint/eval/pose_benchmark.h"
#include "traqpoint/eval/sfm_benchmark.h"
#include "traqpoint/eval/vo_benchmark.h"
#include "traqpoint/util/files.h"
#include "traqpoint/util/runtime.h"

namespace traqpoint::cli {
namespace {

// Prints the Markdown table the command just wrote.
int PrintSummary(const std::filesystem::path& out) {
  std::printf("%s", ReadFile(out / "summary.md").c_str());
  std::string files;  // the ones this command wrote (eval seeds writes no config.json)
  for (const char* name : {"summary.json", "summary.md", "config.json", "comparisons.json"})
    if (std::filesystem::exists(out / name)) files += (files.empty() ? "" : ",") + std::string(name);
  std::printf("\nwrote %s/{%s}\n", out.string().c_str(), files.c_str());
  return 0;
}

std::function<int()> SetupPose(CLI::App& app) {
  auto o = std::make_shared<PoseBenchmarkOptions>();
  AddDeviceOption(app);
  AddMinProbabilityOption(app);
  auto methods = std::make_shared<std::string>("auto,sift");
  app.add_option("--pairs", o->pairs,
                 "Pairs: text file (name0 name1 rot0 rot1 K0 K1 T_0to1), ScanNet-1500 test.npz "
                 "or a MegaDepth-1500 scene_info .npz / folder (not used by --layout scenes)");
  app.add_option("--images", o->images, "Image folder (dataset root for npz layouts)")->required();
  app.add_option("--layout", o->layout,
                 "text | scannet1500 | megadepth1500 | scenes (--images = make-scenes root)")
      ->capture_default_str();
  app.add_option("--pairs-per-scene", o->pairs_per_scene, "scenes layout: pairs per scene")
      ->capture_default_str();
  app.add_option("--pair-seed", o->pair_seed, "scenes layout: pair selection seed")
      ->capture_default_str();
  app.add_option("--intrinsics", o->intrinsics, "ScanNet-1500 intrinsics.npz");
  app.add_option("--dataset", o->dataset,
                 "scannet (640x480, threshold 0) | megadepth (long side 1600, threshold 0.2)")
      ->capture_default_str();
  app.add_option("--resize", o->resize, "WxH, long side, or none (default: per dataset)");
  app.add_option("--score-threshold", o->score_threshold,
                 "TraqPoint score threshold (default: per dataset)");
  app.add_option("--methods", *methods, "Comma-separated: sift,rootsift,orb,akaze,presets,files")
      ->capture_default_str();
  app.add_option("--matcher", o->matcher, "Override every method's matcher");
  app.add_option("--max-keypoints", o->max_keypoints)->capture_default_str();
  app.add_option("--max-pairs", o->max_pairs, "Only the first N pairs (0 = all)");
  app.add_option("--ransac-px", o->pose.ransac_threshold_px)->capture_default_str();
  AddRefineOptions(app, &o->refine);
  app.add_option("--out", o->out, "Output folder")->required();
  return [o, methods]() {
    o->methods = SplitMethods(*methods);
    RunPoseBenchmark(*o);
    return PrintSummary(o->out);
  };
}

std::function<int()> SetupHomography(CLI::App& app) {
  auto o = std::make_shared<HomographyBenchmarkOptions>();
  AddDeviceOption(app);
  AddMinProbabilityOption(app);
  auto methods = std::make_shared<std::string>("auto,sift");
  app.add_option("--hpatches", o->hpatches, "HPatches root or one sequence folder");
  app.add_option("--image0", o->image0, "Single pair: first image");
  app.add_option("--image1", o->image1, "Single pair: second image");
  app.add_option("--homography", o->homography,
                 "Single pair: H mapping image0 to image1 (OpenCV .xml/.yml or 9 numbers)");
  app.add_option("--methods", *methods)->capture_default_str();
  app.add_option("--matcher", o->matcher, "Override every method's matcher");
  app.add_option("--max-keypoints", o->max_keypoints)->capture_default_str();
  app.add_option("--resize", o->resize, "Long side in pixels (0 = keep)")->capture_default_str();
  app.add_option("--ransac-px", o->homography_options.ransac_threshold_px)->capture_default_str();
  AddRefineOptions(app, &o->refine);
  app.add_option("--out", o->out, "Output folder")->required();
  return [o, methods]() {
    o->methods = SplitMethods(*methods);
    RunHomographyBenchmark(*o);
    return PrintSummary(o->out);
  };
}

std::function<int()> SetupStereo(CLI::App& app) {
  auto o = std::make_shared<StereoBenchmarkOptions>();
  AddDeviceOption(app);
  AddMinProbabilityOption(app);
  auto methods = std::make_shared<std::string>("auto,sift");
  app.add_option("--left", o->left, "Left image of a rectified pair")->required();
  app.add_option("--right", o->right, "Right image")->required();
  app.add_option("--disparity", o->disparity,
                 "Ground-truth disparity of the left image (PNG, 0 = unknown)")
      ->required();
  app.add_option("--disparity-scale", o->disparity_scale,
                 "Pixels per stored disparity unit (1 for 8-bit Middlebury maps)")
      ->capture_default_str();
  app.add_option("--methods", *methods)->capture_default_str();
  app.add_option("--matcher", o->matcher, "Override every method's matcher");
  app.add_option("--max-keypoints", o->max_keypoints)->capture_default_str();
  app.add_option("--resize", o->resize, "Long side in pixels (0 = keep)")->capture_default_str();
  AddRefineOptions(app, &o->refine);
  app.add_option("--out", o->out, "Output folder")->required();
  return [o, methods]() {
    o->methods = SplitMethods(*methods);
    RunStereoBenchmark(*o);
    return PrintSummary(o->out);
  };
}

std::function<int()> SetupVo(CLI::App& app) {
  auto o = std::make_shared<VoBenchmarkOptions>();
  AddDeviceOption(app);
  AddMinProbabilityOption(app);
  auto methods = std::make_shared<std::string>("auto,sift");
  app.add_option("--layout", o->layout, "kitti | tum | frames")->capture_default_str();
  app.add_option("--images", o->images, "KITTI: folder of <index>.png frames");
  app.add_option("--poses", o->poses, "KITTI: poses file (3x4 camera-to-world per line)");
  app.add_option("--calib", o->calib, "KITTI: calib.txt (P0 line)");
  app.add_option("--kitti-root", o->kitti_root, "KITTI odometry root (with --seq)");
  app.add_option("--seq", o->seq, "KITTI sequence")->capture_default_str();
  app.add_option("--tum-root", o->tum_root, "TUM RGB-D sequence folder");
  app.add_option("--frames", o->frames, "Generated sequence folder (frames.json)");
  app.add_option("--fx", o->fx);
  app.add_option("--fy", o->fy);
  app.add_option("--cx", o->cx);
  app.add_option("--cy", o->cy);
  app.add_option("--max-frames", o->max_frames, "Only the first N frames (0 = all)");
  app.add_option("--methods", *methods)->capture_default_str();
  app.add_option("--matcher", o->matcher, "Override every method's matcher (VO matches)");
  app.add_option("--max-keypoints", o->max_keypoints)->capture_default_str();
  app.add_option("--score-threshold", o->score_threshold, "TraqPoint score threshold")
      ->capture_default_str();
  app.add_option("--track-radius", o->tracker.max_displacement_px)->capture_default_str();
  app.add_option("--track-cosine", o->tracker.min_cosine)->capture_default_str();
  app.add_option("--track-missing", o->tracker.max_missing_frames)->capture_default_str();
  app.add_option("--ransac-px", o->vo.pose.ransac_threshold_px)->capture_default_str();
  AddRefineOptions(app, &o->refine);
  app.add_option("--out", o->out, "Output folder")->required();
  return [o, methods]() {
    o->methods = SplitMethods(*methods);
    RunVoBenchmark(*o);
    return PrintSummary(o->out);
  };
}

// COLMAP's worker threads seed their random generators from the clock, so a multi-threaded
// mapper gives another reconstruction each run (session 20: 2306 and then 1584 points for the
// same SIFT matches at 2 threads; two 1-thread runs equal to the last digit). The default is
// therefore 1 thread for COLMAP's steps, whatever --threads gives extraction and matching.
std::shared_ptr<int> AddColmapThreadsOption(CLI::App& app) {
  auto n = std::make_shared<int>(1);
  app.add_option("--colmap-threads", *n,
                 "threads of COLMAP's verification and mapper (1: the same reconstruction every "
                 "run; 0: --threads)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  return n;
}

int ColmapThreads(int option) { return option > 0 ? option : NumThreads(); }

std::function<int()> SetupSfm(CLI::App& app) {
  auto o = std::make_shared<SfmBenchmarkOptions>();
  AddDeviceOption(app);
  AddMinProbabilityOption(app);
  auto methods = std::make_shared<std::string>("auto,sift");
  app.add_option("--images", o->images, "Folder of images")->required();
  app.add_option("--pairs", o->pairs, "Pairs list 'name0 name1' per line (default: all pairs)");
  app.add_option("--max-images", o->max_images, "Only the first N images (0 = all)");
  app.add_option("--methods", *methods)->capture_default_str();
  app.add_option("--matcher", o->matcher, "Override every method's matcher");
  app.add_option("--max-keypoints", o->max_keypoints)->capture_default_str();
  app.add_option("--score-threshold", o->score_threshold, "TraqPoint score threshold")
      ->capture_default_str();
  app.add_option("--resize", o->resize, "Extract at this long side (0 = full size)");
  AddNmsRadiusOption(app, &o->nms_radius);
  AddFlowOptions(app, &o->flow);
  app.add_option("--min-matches", o->min_matches, "Pairs with fewer matches are dropped")
      ->capture_default_str();
  app.add_option("--fx", o->camera.fx, "Known shared intrinsics (PINHOLE); default: unknown");
  app.add_option("--fy", o->camera.fy);
  app.add_option("--cx", o->camera.cx);
  app.add_option("--cy", o->camera.cy);
  app.add_option("--colmap", o->colmap.executable, "colmap executable")->capture_default_str();
  app.add_option("--init-min-inliers", o->colmap.init_min_num_inliers,
                 "colmap mapper: inliers of the initial pair")
      ->capture_default_str();
  auto colmap_threads = AddColmapThreadsOption(app);
  app.add_option("--out", o->out, "Output folder")->required();
  return [o, methods, colmap_threads]() {
    o->methods = SplitMethods(*methods);
    if (o->camera.fx > 0 && o->camera.fy <= 0) o->camera.fy = o->camera.fx;
    o->colmap.num_threads = ColmapThreads(*colmap_threads);
    RunSfmBenchmark(*o);
    return PrintSummary(o->out);
  };
}

std::function<int()> SetupLocalize(CLI::App& app) {
  auto o = std::make_shared<LocalizeBenchmarkOptions>();
  AddDeviceOption(app);
  AddMinProbabilityOption(app);
  auto methods = std::make_shared<std::string>("auto,sift");
  app.add_option("--layout", o->layout, "kitti | tum | frames (sequence with GT poses)")
      ->capture_default_str();
  app.add_option("--images", o->images, "KITTI: folder of <index>.png frames");
  app.add_option("--poses", o->poses, "KITTI: poses file");
  app.add_option("--calib", o->calib, "KITTI: calib.txt (P0 line)");
  app.add_option("--tum-root", o->tum_root, "TUM RGB-D sequence folder");
  app.add_option("--frames", o->frames, "Generated sequence folder (frames.json)");
  app.add_option("--fx", o->fx);
  app.add_option("--fy", o->fy);
  app.add_option("--cx", o->cx);
  app.add_option("--cy", o->cy);
  app.add_option("--query-every", o->query_every,
                 "Frames i with i % N == 1 are queries, the others the database")
      ->capture_default_str();
  app.add_option("--max-frames", o->max_frames, "Only the first N frames (0 = all)");
  app.add_option("--db-window", o->db_window, "Match database images at most N apart (0 = all)");
  app.add_option("--methods", *methods)->capture_default_str();
  app.add_option("--matcher", o->matcher, "Override every method's matcher");
  app.add_option("--max-keypoints", o->max_keypoints)->capture_default_str();
  AddNmsRadiusOption(app, &o->nms_radius);
  app.add_option("--pnp-px", o->pnp_threshold_px)->capture_default_str();
  app.add_option("--colmap", o->colmap.executable, "colmap executable")->capture_default_str();
  app.add_option("--init-min-inliers", o->colmap.init_min_num_inliers,
                 "colmap mapper: inliers of the initial pair")
      ->capture_default_str();
  auto colmap_threads = AddColmapThreadsOption(app);
  app.add_option("--out", o->out, "Output folder")->required();
  return [o, methods, colmap_threads]() {
    o->methods = SplitMethods(*methods);
    o->colmap.num_threads = ColmapThreads(*colmap_threads);
    RunLocalizeBenchmark(*o);
    return PrintSummary(o->out);
  };
}

std::function<int()> SetupAblation(CLI::App& app) {
  auto o = std::make_shared<AblationOptions>();
  AddDeviceOption(app);
  AddMinProbabilityOption(app);
  auto baselines = std::make_shared<std::string>("sift,orb");
  app.add_option("--runs", o->runs, "train-policy run folders, one per variant (in table order)")
      ->required();
  app.add_option("--scenes", o->scenes,
                 "Held-out make-scenes folder (seeds never used in training)")
      ->required();
  app.add_option("--baselines", *baselines, "Comma-separated baselines evaluated alongside")
      ->capture_default_str();
  app.add_option("--max-keypoints", o->max_keypoints)->capture_default_str();
  app.add_option("--score-threshold", o->score_threshold,
                 "TraqPoint score threshold (0 = top-k only)")
      ->capture_default_str();
  AddNmsRadiusOption(app, &o->nms_radius);
  app.add_option("--max-frames", o->max_frames, "Frames per scene sequence (0 = all)")
      ->capture_default_str();
  app.add_option("--pairs-per-scene", o->pairs_per_scene, "Pose pairs per scene")
      ->capture_default_str();
  app.add_option("--out", o->out, "Output folder")->required();
  return [o, baselines]() {
    o->baselines = baselines->empty() ? std::vector<std::string>{} : SplitMethods(*baselines);
    RunAblation(*o);
    return PrintSummary(o->out);
  };
}

std::function<int()> SetupSeeds(CLI::App& app) {
  auto o = std::make_shared<SeedsOptions>();
  auto metrics = std::make_shared<std::string>("");
  app.add_option("summaries", o->summaries,
                 "summary.json files (or their folders) of eval ablation / vo / pose / ...")
      ->required();
  app.add_option("--metrics", *metrics, "Comma-separated table columns (default: all)");
  app.add_option("--compare", o->compare,
                 "Group pairs A:B (e.g. full:no_rl full:pairwise): difference of the means, "
                 "pooled std and ratio on every table metric both have");
  app.add_option("--out", o->out, "Output folder")->required();
  return [o, metrics]() {
    if (!metrics->empty()) o->metrics = SplitMethods(*metrics);
    RunSeeds(*o);
    return PrintSummary(o->out);
  };
}

TRAQPOINT_COMMAND("eval pose", "Relative-pose benchmark (AUC@5/10/20) for several methods",
                  SetupPose);
TRAQPOINT_COMMAND("eval homography", "Homography benchmark (HPatches layout or one pair + H file)",
                  SetupHomography);
TRAQPOINT_COMMAND("eval stereo",
                  "Match precision on a rectified stereo pair with a ground-truth disparity map",
                  SetupStereo);
TRAQPOINT_COMMAND("eval vo", "Monocular VO + tracking (ATE, MTE, AKTL) on KITTI/TUM/frames",
                  SetupVo);
TRAQPOINT_COMMAND("eval sfm", "COLMAP reconstruction (registered images, points, track length)",
                  SetupSfm);
TRAQPOINT_COMMAND("eval localize", "PnP localisation of queries against a COLMAP model",
                  SetupLocalize);
TRAQPOINT_COMMAND("eval ablation",
                  "Paper Table 6 at small scale: stage-2 run folders vs baselines on held-out "
                  "scenes (AKTL, ATE, pose AUC)",
                  SetupAblation);
TRAQPOINT_COMMAND("eval seeds",
                  "Mean ± std over seeds: merges summary.json files, runs NAME_sK grouped as NAME",
                  SetupSeeds);

}  // namespace
}  // namespace traqpoint::cli
