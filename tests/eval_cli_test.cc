// End-to-end tests of `eval ablation`, `eval pose --layout scenes` and `bench extract --image`
// on data the test generates (a 6-frame scene at 128x96 and two 4-step stage-2 runs).
#include <gtest/gtest.h>

#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "cli_runner.h"
#include "traqpoint/util/files.h"
#include "traqpoint/util/json.h"

namespace traqpoint {
namespace {
using testing::FreshTempDir;
using testing::RunCli;
namespace fs = std::filesystem;

const fs::path& Work() {
  static const fs::path dir = [] {
    const auto d = FreshTempDir("eval_cli");
    auto r = RunCli("make-scenes --out " + (d / "scenes").string() +
                    " --scenes 1 --frames 6 --width 128 --height 96 --seed 3 --quiet");
    EXPECT_EQ(r.code, 0) << r.output;
    const std::string common = " --data " + (d / "scenes").string() +
                               " --init traqpoint-t --height 96 --width 128 --num-samples 64"
                               " --workers 1 --min-overlap 0.05 --max-overlap 0.95 --no-augment"
                               " --quiet --threads 1 --steps 4 --batch 2";
    r = RunCli("train-policy --out " + (d / "full").string() + common);
    EXPECT_EQ(r.code, 0) << r.output;
    r = RunCli("train-policy --out " + (d / "pairwise").string() + common + " --seq-len 2");
    EXPECT_EQ(r.code, 0) << r.output;
    r = RunCli("train-policy --out " + (d / "no_rl").string() + common + " --supervised-only");
    EXPECT_EQ(r.code, 0) << r.output;
    return d;
  }();
  return dir;
}

TEST(EvalAblation, OneRowPerVariantThenBaselinesWithLabelsFromTheRunConfigs) {
  const fs::path out = Work() / "ablation";
  const auto r = RunCli("eval ablation --runs " + (Work() / "full").string() + " " +
                        (Work() / "pairwise").string() + " " + (Work() / "no_rl").string() +
                        " --scenes " + (Work() / "scenes").string() + " --baselines sift" +
                        " --pairs-per-scene 4 --out " + out.string() + " --threads 1 --quiet");
  ASSERT_EQ(r.code, 0) << r.output;
  const Json s = ReadJsonFile(out / "summary.json");
  ASSERT_EQ(s.size(), 4u) << s.dump();
  EXPECT_EQ(s["full"]["label"], "5 frames, track (rank+dist), N 64");
  EXPECT_EQ(s["pairwise"]["label"], "2 frames, track (rank+dist), N 64");
  EXPECT_EQ(s["no_rl"]["label"], "no RL (FAST-supervised)");
  EXPECT_EQ(s["sift"]["label"], "baseline");
  // SIFT tracks on the generated sequence; every row has the table's metrics.
  EXPECT_GT(s["sift"]["aktl"].get<double>(), 1.0);
  for (const char* k : {"aktl", "ate", "mte", "auc@5", "auc@10", "auc@20", "repeatability",
                        "localization_error_px", "match_precision"})
    EXPECT_TRUE(s["full"].contains(k)) << k;
  // The scenes have depth: detector and matches are judged against the true geometry (by-hand
  // values: eval/KeypointMetrics.*). At 128 x 96 SIFT has a few dozen keypoints, so only
  // the ranges are checked here.
  for (const char* k : {"repeatability", "match_precision"}) {
    EXPECT_GE(s["sift"][k].get<double>(), 0.0) << k;
    EXPECT_LE(s["sift"][k].get<double>(), 100.0) << k;
  }
  EXPECT_LE(s["sift"]["localization_error_px"].get<double>(), 3.0);
  EXPECT_NE(ReadFile(out / "summary.md").find("match prec.@3"), std::string::npos);
  // The table keeps the order given on the command line.
  const std::string md = ReadFile(out / "summary.md");
  const auto pf = md.find("| full |"), pp = md.find("| pairwise |"), pn = md.find("| no_rl |"),
             ps = md.find("| sift |");
  ASSERT_NE(pf, std::string::npos) << md;
  EXPECT_LT(pf, pp);
  EXPECT_LT(pp, pn);
  EXPECT_LT(pn, ps);
  // Per-scene VO outputs and the pose run are kept.
  EXPECT_TRUE(fs::exists(out / "vo" / "scene_0000" / "full" / "tracks.png"));
  EXPECT_TRUE(fs::exists(out / "pose" / "summary.json"));
}

TEST(EvalAblation, RunWithoutModelAndDuplicateNamesAreRefused) {
  const fs::path unfinished = Work() / "unfinished";
  fs::create_directories(unfinished);
  std::ofstream(unfinished / "config.json") << "{\"seq_len\": 5}";
  auto r = RunCli("eval ablation --runs " + unfinished.string() + " --scenes " +
                  (Work() / "scenes").string() + " --out " + (Work() / "bad").string());
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("no model.tqp"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("--resume"), std::string::npos) << r.output;
  r = RunCli("eval ablation --runs " + (Work() / "full").string() + " " +
             (Work() / "full").string() + " --scenes " + (Work() / "scenes").string() +
             " --out " + (Work() / "bad2").string() + " --quiet");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("two run folders are called 'full'"), std::string::npos) << r.output;
}

TEST(EvalPose, ScenesLayoutBuildsPairsWithGroundTruth) {
  const fs::path out = Work() / "pose";
  const auto r = RunCli("eval pose --layout scenes --images " + (Work() / "scenes").string() +
                        " --resize none --pairs-per-scene 3 --methods sift,full=" +
                        (Work() / "full" / "model.tqp").string() + " --out " + out.string() +
                        " --threads 1 --quiet");
  ASSERT_EQ(r.code, 0) << r.output;
  const Json s = ReadJsonFile(out / "summary.json");
  ASSERT_TRUE(s.contains("sift") && s.contains("full")) << s.dump();
  EXPECT_EQ(s["sift"]["num_pairs"].get<int>(), 3);
  // Pairs with depth get repeatability, localisation error and match precision, per pair too.
  for (const char* k : {"repeatability", "localization_error_px", "match_precision"}) {
    ASSERT_TRUE(s["sift"][k].is_number()) << k << " " << s.dump();
    EXPECT_GE(s["sift"][k].get<double>(), 0.0) << k;
  }
  EXPECT_LE(s["sift"]["repeatability"].get<double>(), 100.0);
  EXPECT_NE(ReadFile(out / "summary.md").find("match_precision"), std::string::npos);
  const Json c = ReadJsonFile(out / "config.json");
  EXPECT_EQ(c["pairs"]["per_scene"], 3);
}

TEST(EvalPose, MinProbabilityIsRecordedAndOnlyRemovesMatches) {
  const std::string base = "eval pose --layout scenes --images " + (Work() / "scenes").string() +
                           " --resize none --pairs-per-scene 3 --methods full=" +
                           (Work() / "full" / "model.tqp").string() + " --threads 1 --quiet";
  const fs::path loose = Work() / "pose_p0", strict = Work() / "pose_p9";
  auto r = RunCli(base + " --out " + loose.string() + " --min-probability 0");
  ASSERT_EQ(r.code, 0) << r.output;
  r = RunCli(base + " --out " + strict.string() + " --min-probability 0.9");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NEAR(ReadJsonFile(loose / "config.json")["min_probability"].get<double>(), 0.0, 1e-6);
  EXPECT_NEAR(ReadJsonFile(strict / "config.json")["min_probability"].get<double>(), 0.9, 1e-6);
  const double n0 = ReadJsonFile(loose / "summary.json")["full"]["num_matches"].get<double>();
  const double n9 = ReadJsonFile(strict / "summary.json")["full"]["num_matches"].get<double>();
  EXPECT_GT(n0, n9);
  // The same folder with another threshold is a different configuration: refused, not mixed.
  r = RunCli(base + " --out " + loose.string() + " --min-probability 0.5");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("min_probability"), std::string::npos) << r.output;
  r = RunCli(base + " --out " + (Work() / "pose_bad").string() + " --min-probability 1.5");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("--min-probability"), std::string::npos) << r.output;
}

// --nms-radius reaches the TraqPoint extractor of `eval pose` (fewer keypoints with a wider
// window, the SIFT row unchanged) and is recorded in config.json only when it is not 2.
TEST(EvalPose, NmsRadiusIsRecordedAndThinsOnlyTraqPointKeypoints) {
  const std::string base = "eval pose --layout scenes --images " + (Work() / "scenes").string() +
                           " --resize none --pairs-per-scene 3 --methods sift,full=" +
                           (Work() / "full" / "model.tqp").string() + " --threads 1 --quiet";
  const fs::path r2 = Work() / "pose_nms2", r4 = Work() / "pose_nms4";
  auto r = RunCli(base + " --out " + r2.string());
  ASSERT_EQ(r.code, 0) << r.output;
  r = RunCli(base + " --out " + r4.string() + " --nms-radius 4");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_FALSE(ReadJsonFile(r2 / "config.json").contains("nms_radius"));
  EXPECT_EQ(ReadJsonFile(r4 / "config.json")["nms_radius"].get<int>(), 4);
  const Json s2 = ReadJsonFile(r2 / "summary.json"), s4 = ReadJsonFile(r4 / "summary.json");
  EXPECT_LT(s4["full"]["num_keypoints"].get<double>(),
            0.75 * s2["full"]["num_keypoints"].get<double>());
  EXPECT_EQ(s4["sift"]["num_keypoints"].get<double>(), s2["sift"]["num_keypoints"].get<double>());
}

// A frame of the generated scene and a copy shifted left by 8 px (two descriptor cells) with a
// constant disparity map: the oracle rows exist for the TraqPoint model only, and a right
// keypoint at the true position of each left one is matched at least as often within 1 px as
// the model's own keypoints are.
TEST(EvalStereo, OracleRowsForDenseMethodsOnly) {
  const fs::path dir = Work() / "stereo";
  fs::create_directories(dir);
  fs::path frame;
  for (const auto& e : fs::recursive_directory_iterator(Work() / "scenes"))
    if (e.path().parent_path().filename() == "images" &&
        (frame.empty() || e.path() < frame))
      frame = e.path();
  ASSERT_FALSE(frame.empty());
  const cv::Mat left = cv::imread(frame.string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(left.empty()) << frame;
  cv::Mat right = cv::Mat::zeros(left.size(), left.type());
  left.colRange(8, left.cols).copyTo(right.colRange(0, left.cols - 8));
  cv::Mat disparity(left.size(), CV_8U, cv::Scalar(8));
  disparity.colRange(0, 8).setTo(0);
  cv::imwrite((dir / "l.png").string(), left);
  cv::imwrite((dir / "r.png").string(), right);
  cv::imwrite((dir / "d.png").string(), disparity);
  const auto r = RunCli("eval stereo --left " + (dir / "l.png").string() + " --right " +
                        (dir / "r.png").string() + " --disparity " + (dir / "d.png").string() +
                        " --methods sift,full=" + (Work() / "full" / "model.tqp").string() +
                        " --out " + (dir / "out").string() + " --threads 1 --quiet");
  ASSERT_EQ(r.code, 0) << r.output;
  const Json s = ReadJsonFile(dir / "out" / "summary.json");
  EXPECT_TRUE(s["sift"]["oracle_prec@1px"].is_null()) << s["sift"].dump();
  const Json& full = s["full"];
  ASSERT_TRUE(full["oracle_prec@1px"].is_number()) << full.dump();
  EXPECT_GT(full["oracle_matches"].get<double>(), 0);
  EXPECT_GE(full["oracle_prec@1px"].get<double>(), full["prec@1px"].get<double>()) << full.dump();
  EXPECT_GE(full["oracle_prec@3px"].get<double>(), full["oracle_prec@1px"].get<double>());
  EXPECT_GE(full["repeat@3px"].get<double>(), full["repeat@1px"].get<double>());
}

// COLMAP's worker threads seed their random generators from the clock, so `eval sfm` runs
// COLMAP on one thread by default: the same matches give the same reconstruction every run.
TEST(EvalSfm, OneColmapThreadGivesTheSameReconstructionEveryRun) {
  const auto dir = FreshTempDir("eval_sfm_repeat");
  const auto made = RunCli("make-scenes --out " + (dir / "scenes").string() +
                           " --scenes 1 --frames 16 --width 640 --height 480 --seed 2000"
                           " --trajectories orbit --quiet --threads 1");
  ASSERT_EQ(made.code, 0) << made.output;
  const fs::path images = dir / "scenes" / "scene_0000" / "images";
  const std::string cmd = "eval sfm --images " + images.string() +
                          " --methods sift --init-min-inliers 30 --threads 2 --quiet --out ";
  std::vector<Json> runs;
  for (const char* name : {"a", "b"}) {
    const auto r = RunCli(cmd + (dir / name).string());
    ASSERT_EQ(r.code, 0) << r.output;
    runs.push_back(ReadJsonFile(dir / name / "summary.json")["sift"]);
  }
  EXPECT_GE(runs[0]["registered_images"].get<double>(), 12.0) << runs[0].dump();
  EXPECT_GT(runs[0]["num_points"].get<double>(), 500.0) << runs[0].dump();
  EXPECT_EQ(runs[0], runs[1]);  // every statistic, to the last digit
  // The kept command lines show the thread count COLMAP was given.
  for (const char* step : {"mapper", "matches_importer"}) {
    const fs::path cmd_file = dir / "a" / "sift" / "logs" / (std::string(step) + ".log.cmd");
    const std::string line = ReadFile(cmd_file);
    EXPECT_NE(line.find("num_threads 1 "), std::string::npos) << line;
  }
  const auto bad = RunCli(cmd + (dir / "bad").string() + " --colmap-threads -1");
  EXPECT_NE(bad.code, 0);
  EXPECT_NE(bad.output.find("--colmap-threads"), std::string::npos) << bad.output;
  // --flow-window places the matched keypoints by Lucas-Kanade before COLMAP: some move, the
  // reconstruction still registers the frames, the config records it.
  const auto flow = RunCli(cmd + (dir / "flow").string() + " --flow-window 11");
  ASSERT_EQ(flow.code, 0) << flow.output;
  const Json f = ReadJsonFile(dir / "flow" / "summary.json")["sift"];
  EXPECT_GT(f["flow_placed_keypoints"].get<double>(), 100.0) << f.dump();
  EXPECT_GE(f["registered_images"].get<double>(), 12.0) << f.dump();
  EXPECT_EQ(ReadJsonFile(dir / "flow" / "config.json")["flow_window"].get<int>(), 11);
  const auto even = RunCli(cmd + (dir / "even").string() + " --flow-window 10");
  EXPECT_NE(even.code, 0);
  EXPECT_NE(even.output.find("--flow-window"), std::string::npos) << even.output;
}

TEST(BenchExtract, PhotoOptionAndKeypointCounts) {
  const fs::path img = Work() / "photo.png";
  cv::Mat m(120, 160, CV_8UC3);
  cv::randu(m, 0, 255);
  cv::imwrite(img.string(), m);
  const auto r = RunCli("bench extract --image " + img.string() +
                        " --width 128 --height 96 --repeats 1 --methods sift,orb --quiet");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("sift  "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("1.00x SIFT  ("), std::string::npos) << r.output;
  EXPECT_NE(r.output.find(" keypoints)"), std::string::npos) << r.output;
  const auto proc = RunCli("bench extract --procedural --width 128 --height 96 --repeats 1 "
                           "--methods orb --quiet");
  ASSERT_EQ(proc.code, 0) << proc.output;
  EXPECT_NE(proc.output.find("orb  "), std::string::npos) << proc.output;
  // --ops: one more extraction with the op table (libtorch methods only).
  const auto ops = RunCli("bench extract --procedural --width 128 --height 96 --repeats 1 "
                          "--methods traqpoint-t,orb --ops 4 --quiet");
  ASSERT_EQ(ops.code, 0) << ops.output;
  const auto table = ops.output.find("ms per extraction");
  ASSERT_NE(table, std::string::npos) << ops.output;
  EXPECT_NE(ops.output.find(" calls ", table), std::string::npos) << ops.output;
  EXPECT_LT(table, ops.output.find("orb  ")) << ops.output;  // under traqpoint-t's line
  const auto bad = RunCli("bench extract --image /nonexistent.png --repeats 1 --quiet");
  EXPECT_NE(bad.code, 0);
  EXPECT_NE(bad.output.find("/nonexistent.png"), std::string::npos) << bad.output;
}

}  // namespace
}  // namespace traqpoint
