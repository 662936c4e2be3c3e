// End-to-end tests of the `traqpoint` binary's command dispatch.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "cli_runner.h"
#include "traqpoint/features/h5io.h"
#include "traqpoint/util/json.h"

namespace {

using traqpoint::testing::FreshTempDir;
using traqpoint::testing::RunCli;

size_t Count(const std::string& text, const std::string& what) {
  size_t n = 0;
  for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

TEST(Cli, HelpListsCommands) {
  const auto r = RunCli("--help");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.output.find("info"), std::string::npos) << r.output;
}

TEST(Cli, UnknownCommandFails) {
  const auto r = RunCli("no-such-command");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("unknown command"), std::string::npos) << r.output;
}

// --device on the commands that run the network; Debian's libtorch has no CUDA, so cuda is
// refused at once, naming the flag (with a CUDA libtorch and a GPU these commands would run).
TEST(Cli, DeviceFlagIsOnNetworkCommandsAndCudaWithoutCudaIsAClearError) {
  for (const char* cmd : {"extract", "demo", "track", "colmap", "eval vo", "eval pose",
                          "eval sfm", "bench extract", "model-info", "train-policy",
                          "train-descriptor", "bench train"}) {
    const auto help = RunCli(std::string(cmd) + " --help");
    EXPECT_NE(help.output.find("--device"), std::string::npos) << cmd;
  }
  const auto info = RunCli("info");
  if (info.output.find("cuda: available") != std::string::npos) GTEST_SKIP() << "CUDA present";
  for (const char* args : {"bench train --device cuda --iters 1",
                           "model-info --model traqpoint-t --device cuda --runs 1"}) {
    const auto r = RunCli(args);
    EXPECT_NE(r.code, 0) << args;
    EXPECT_NE(r.output.find("--device cuda: this libtorch has no CUDA"), std::string::npos)
        << args << "\n" << r.output;
  }
  const auto bad = RunCli("model-info --model traqpoint-t --device tpu --runs 1");
  EXPECT_NE(bad.code, 0);
  EXPECT_NE(bad.output.find("--device must be cpu, cuda or cuda:N"), std::string::npos)
      << bad.output;
}

// bench train --bn frozen times the recipe's stage-2 regime and, in the same process, the
// NCHW detector path it replaced; a bad --bn names the flag.
TEST(BenchTrain, FrozenBatchNormReportsTheNchwBaselineAndTheRatio) {
  const auto r = RunCli("bench train --model traqpoint-t --bn frozen --height 64 --width 96 "
                        "--iters 1 --warmup 0 --max-matches 64 --threads 1");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("stage 2 baseline (frozen BatchNorm, NCHW detector"), std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("channels-last step"), std::string::npos) << r.output;
  const auto bad = RunCli("bench train --model traqpoint-t --bn batch --iters 1");
  EXPECT_NE(bad.code, 0);
  EXPECT_NE(bad.output.find("--bn must be sequence or frozen"), std::string::npos) << bad.output;
}

// `deepen` writes a model whose config has the raised depths and that `extract` uses with
// the original's keypoints (the new block is the identity but for 1e-6); a depth that would
// shrink is refused naming --depths, and nothing is written.
TEST(Cli, DeepenWritesADeeperModelThatExtractsAsTheOriginal) {
  const auto dir = FreshTempDir("deepen");
  const std::string shipped = std::string(TRAQPOINT_SOURCE_DIR) + "/models/traqpoint-s.tqp";
  const auto deep = dir / "deep.tqp";
  auto r = RunCli("deepen " + shipped + " --depths 1,1,2,1 -o " + deep.string());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("305813 -> 342293 parameters"), std::string::npos) << r.output;
  r = RunCli("model-info --model " + deep.string() + " --runs 0");
  ASSERT_EQ(r.code, 0) << r.output;
  const auto at = r.output.find("\"depths\"");
  ASSERT_NE(at, std::string::npos) << r.output;
  std::string depths = r.output.substr(at, 60);
  depths.erase(std::remove_if(depths.begin(), depths.end(), ::isspace), depths.end());
  EXPECT_EQ(depths.rfind("\"depths\":[1,1,2,1]", 0), 0u) << depths;
  cv::Mat img(96, 128, CV_8UC3);
  cv::randu(img, 0, 255);
  cv::GaussianBlur(img, img, cv::Size(5, 5), 1.5);
  cv::imwrite((dir / "img.png").string(), img);
  for (const auto& [name, model] : {std::pair<std::string, std::string>{"a.h5", shipped},
                                    {"b.h5", deep.string()}}) {
    r = RunCli("extract " + (dir / "img.png").string() + " --model " + model +
               " --max-keypoints 100 --quiet -o " + (dir / name).string());
    ASSERT_EQ(r.code, 0) << r.output;
  }
  EXPECT_EQ(traqpoint::ReadFeatures(dir / "a.h5", "img.png").keypoints.rows, 100);
  const cv::Mat ka = traqpoint::ReadFeatures(dir / "a.h5", "img.png").keypoints;
  const cv::Mat kb = traqpoint::ReadFeatures(dir / "b.h5", "img.png").keypoints;
  EXPECT_EQ(cv::norm(ka, kb, cv::NORM_INF), 0.0);  // the detector is not touched
  const cv::Mat da = traqpoint::ReadFeatures(dir / "a.h5", "img.png").descriptors;
  const cv::Mat db = traqpoint::ReadFeatures(dir / "b.h5", "img.png").descriptors;
  EXPECT_LT(cv::norm(da, db, cv::NORM_INF), 1e-4);
  r = RunCli("deepen " + shipped + " --depths 1,0,1,1 -o " + (dir / "bad.tqp").string());
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("--depths: stage 1 has 1 blocks"), std::string::npos) << r.output;
  EXPECT_FALSE(std::filesystem::exists(dir / "bad.tqp"));
}

// The top 200 keypoints of DIR/img.png with `model`, through `extract` into DIR/NAME.h5.
traqpoint::Features ExtractTop200(const std::filesystem::path& dir, const std::string& model,
                                  const std::string& name) {
  const auto out = dir / (name + ".h5");
  const auto e = RunCli("extract " + (dir / "img.png").string() + " --model " + model +
                        " --max-keypoints 200 --quiet -o " + out.string());
  EXPECT_EQ(e.code, 0) << e.output;
  return traqpoint::ReadFeatures(out, "img.png");
}

// `set-detector --shift-average off|on` writes the same weights with the plain or the
// averaged detector (the shipped file has it on): model-info shows the setting only when on,
// the keypoints move, "off" again gives the plain file back (same keypoints and
// descriptors), and a bad value names the flag without writing anything.
TEST(Cli, SetDetectorShiftAverageChangesTheKeypointsOnly) {
  const auto dir = FreshTempDir("set_detector");
  const std::string shipped = std::string(TRAQPOINT_SOURCE_DIR) + "/models/traqpoint-s.tqp";
  const auto plain = dir / "plain.tqp", avg = dir / "avg.tqp", back = dir / "back.tqp";
  auto r = RunCli("set-detector " + shipped + " --shift-average off -o " + plain.string());
  ASSERT_EQ(r.code, 0) << r.output;
  r = RunCli("model-info --model " + plain.string() + " --runs 0");
  EXPECT_EQ(r.output.find("shift_average"), std::string::npos) << r.output;
  r = RunCli("set-detector " + plain.string() + " --shift-average on -o " + avg.string());
  ASSERT_EQ(r.code, 0) << r.output;
  r = RunCli("model-info --model " + avg.string() + " --runs 0");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("\"shift_average\": true"), std::string::npos) << r.output;
  r = RunCli("set-detector " + avg.string() + " --shift-average off -o " + back.string());
  ASSERT_EQ(r.code, 0) << r.output;
  cv::Mat img(128, 160, CV_8UC3);
  cv::randu(img, 0, 255);
  cv::GaussianBlur(img, img, cv::Size(5, 5), 1.5);
  cv::imwrite((dir / "img.png").string(), img);
  const auto extract = [&](const std::string& model, const std::string& name) {
    return ExtractTop200(dir, model, name);
  };
  const auto a = extract(plain.string(), "a"), b = extract(avg.string(), "b"),
             c = extract(back.string(), "c");
  ASSERT_EQ(a.keypoints.rows, 200);
  ASSERT_EQ(b.keypoints.rows, 200);
  EXPECT_GT(cv::norm(a.keypoints, b.keypoints, cv::NORM_INF), 0.5);
  EXPECT_EQ(cv::norm(a.keypoints, c.keypoints, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(a.descriptors, c.descriptors, cv::NORM_INF), 0.0);
  r = RunCli("set-detector " + shipped + " --shift-average maybe -o " + (dir / "bad.tqp").string());
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("--shift-average must be on or off"), std::string::npos) << r.output;
  EXPECT_FALSE(std::filesystem::exists(dir / "bad.tqp"));
}

// `set-detector --edge-ratio R --edge-step S` keeps the weights and the averaging: model-info
// shows the settings, extraction drops keypoints (fewer of the top 200 survive on an image
// with few corners, or they move), "--edge-ratio 0" gives the first file's keypoints back,
// and a bad value names the flag without writing anything.
TEST(Cli, SetDetectorEdgeRatioIsUsedByExtraction) {
  const auto dir = FreshTempDir("set_detector_edge");
  const std::string shipped = std::string(TRAQPOINT_SOURCE_DIR) + "/models/traqpoint-s.tqp";
  const auto none = dir / "none.tqp", edge = dir / "edge.tqp", off = dir / "off.tqp";
  // The shipped file may have an edge test of its own: start from the same weights without.
  auto r = RunCli("set-detector " + shipped + " --edge-ratio 0 -o " + none.string());
  ASSERT_EQ(r.code, 0) << r.output;
  r = RunCli("set-detector " + none.string() + " --edge-ratio 5 --edge-step 2 -o " + edge.string());
  ASSERT_EQ(r.code, 0) << r.output;
  r = RunCli("model-info --model " + edge.string() + " --runs 0");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("\"edge_ratio\": 5"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("\"edge_step\": 2"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("\"shift_average\": true"), std::string::npos) << r.output;
  r = RunCli("set-detector " + edge.string() + " --edge-ratio 0 -o " + off.string());
  ASSERT_EQ(r.code, 0) << r.output;
  r = RunCli("model-info --model " + off.string() + " --runs 0");
  EXPECT_EQ(r.output.find("edge_ratio"), std::string::npos) << r.output;
  // Bars and blobs: the bars' long edges are where the test bites.
  cv::Mat img(128, 160, CV_8UC3, cv::Scalar(40, 40, 40));
  for (int i = 0; i < 6; ++i)
    cv::line(img, {10, 12 + 18 * i}, {150, 20 + 18 * i}, cv::Scalar(220, 220, 220), 2);
  for (int i = 0; i < 5; ++i) cv::circle(img, {20 + 28 * i, 118}, 4, cv::Scalar(255, 255, 255), -1);
  cv::imwrite((dir / "img.png").string(), img);
  const auto extract = [&](const std::string& model, const std::string& name) {
    return ExtractTop200(dir, model, name);
  };
  const auto a = extract(none.string(), "a"), b = extract(edge.string(), "b"),
             c = extract(off.string(), "c");
  ASSERT_GT(a.keypoints.rows, 0);
  ASSERT_GT(b.keypoints.rows, 0);
  EXPECT_TRUE(b.keypoints.rows < a.keypoints.rows ||
              cv::norm(a.keypoints, b.keypoints, cv::NORM_INF) > 0.5);
  ASSERT_EQ(a.keypoints.rows, c.keypoints.rows);
  EXPECT_EQ(cv::norm(a.keypoints, c.keypoints, cv::NORM_INF), 0.0);
  for (const std::string& bad : {"--edge-ratio 0.5", "--edge-step -1"}) {
    r = RunCli("set-detector " + shipped + " " + bad + " -o " + (dir / "bad.tqp").string());
    EXPECT_NE(r.code, 0) << bad;
    EXPECT_NE(r.output.find(bad.substr(0, bad.find(' '))), std::string::npos) << r.output;
    EXPECT_FALSE(std::filesystem::exists(dir / "bad.tqp"));
  }
}

// `set-detector --corner-window W` moves each extracted keypoint to the image's corner point
// near it: on rectangles with known corners, the keypoints near a corner get closer to it,
// none moves by more than the window, the scores stay, the descriptors are sampled where
// the points moved, "--corner-window 0" gives the plain keypoints back, and a bad value
// names the flag without writing anything.
TEST(Cli, SetDetectorCornerWindowMovesKeypointsOntoCorners) {
  const auto dir = FreshTempDir("set_detector_corner");
  const std::string shipped = std::string(TRAQPOINT_SOURCE_DIR) + "/models/traqpoint-s.tqp";
  const auto none = dir / "none.tqp", corner = dir / "corner.tqp", off = dir / "off.tqp";
  auto r = RunCli("set-detector " + shipped + " --corner-window 0 -o " + none.string());
  ASSERT_EQ(r.code, 0) << r.output;
  r = RunCli("set-detector " + none.string() + " --corner-window 3 -o " + corner.string());
  ASSERT_EQ(r.code, 0) << r.output;
  r = RunCli("model-info --model " + corner.string() + " --runs 0");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("\"corner_window\": 3"), std::string::npos) << r.output;
  r = RunCli("set-detector " + corner.string() + " --corner-window 0 -o " + off.string());
  ASSERT_EQ(r.code, 0) << r.output;
  // Filled rectangles: the rectangle over pixels x0..x1 has its step edges at x0 - 0.5 and
  // x1 + 0.5, so its corners lie between pixel centres.
  cv::Mat img(128, 160, CV_8UC3, cv::Scalar(30, 30, 30));
  std::vector<cv::Point2f> corners;
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 3; ++j) {
      const int x0 = 10 + 38 * i, y0 = 10 + 40 * j, x1 = x0 + 19, y1 = y0 + 21;
      cv::rectangle(img, {x0, y0}, {x1, y1}, cv::Scalar(200, 210, 190), cv::FILLED);
      for (float x : {x0 - 0.5f, x1 + 0.5f})
        for (float y : {y0 - 0.5f, y1 + 0.5f}) corners.emplace_back(x, y);
    }
  cv::imwrite((dir / "img.png").string(), img);
  const auto a = ExtractTop200(dir, none.string(), "a");
  const auto b = ExtractTop200(dir, corner.string(), "b");
  const auto c = ExtractTop200(dir, off.string(), "c");
  ASSERT_GT(a.keypoints.rows, 0);
  ASSERT_EQ(a.keypoints.rows, b.keypoints.rows);
  ASSERT_EQ(a.keypoints.rows, c.keypoints.rows);
  EXPECT_EQ(cv::norm(a.scores, b.scores, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(a.keypoints, c.keypoints, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(a.descriptors, c.descriptors, cv::NORM_INF), 0.0);
  double before = 0, after = 0;
  int near = 0, moved = 0;
  for (int k = 0; k < a.keypoints.rows; ++k) {
    const cv::Point2f pa(a.keypoints.at<float>(k, 0), a.keypoints.at<float>(k, 1));
    const cv::Point2f pb(b.keypoints.at<float>(k, 0), b.keypoints.at<float>(k, 1));
    EXPECT_LE(std::max(std::abs(pb.x - pa.x), std::abs(pb.y - pa.y)), 3.0f + 1e-4f) << k;
    if (cv::norm(pb - pa) > 1e-3) {
      ++moved;
      EXPECT_GT(cv::norm(a.descriptors.row(k), b.descriptors.row(k), cv::NORM_INF), 0.0) << k;
    }
    for (const auto& t : corners)
      if (cv::norm(pa - t) < 2.5) {
        ++near;
        before += cv::norm(pa - t);
        after += cv::norm(pb - t);
      }
  }
  ASSERT_GT(near, 8);
  EXPECT_GT(moved, 0);
  EXPECT_LT(after / near, 0.5 * before / near) << near << " keypoints near a corner";
  for (const std::string& bad : {"--corner-window 9", "--corner-window -2"}) {
    r = RunCli("set-detector " + shipped + " " + bad + " -o " + (dir / "bad.tqp").string());
    EXPECT_NE(r.code, 0) << bad;
    EXPECT_NE(r.output.find("--corner-window"), std::string::npos) << r.output;
    EXPECT_FALSE(std::filesystem::exists(dir / "bad.tqp"));
  }
}

TEST(Cli, ThreadsFlagIsApplied) {
  const auto r = RunCli("info --threads 1");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.output.find("threads: 1"), std::string::npos) << r.output;
}

TEST(Cli, SubcommandHelp) {
  const auto r = RunCli("info --help");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.output.find("--threads"), std::string::npos) << r.output;
}

TEST(Cli, QuietSilencesProgressBars) {
  // .ci/run sets TRAQPOINT_QUIET for the whole suite; this test is about the flag alone.
  ::unsetenv("TRAQPOINT_QUIET");
  const auto dir = FreshTempDir("quiet");
  const std::string args = " --scenes 1 --frames 3 --width 64 --height 48 --seed 1 --threads 1";
  const auto loud = RunCli("make-scenes --out " + (dir / "a").string() + args);
  ASSERT_EQ(loud.code, 0) << loud.output;
  EXPECT_EQ(Count(loud.output, "100% 3/3"), 1u) << "the final line is printed once\n"
                                                << loud.output;
  const auto quiet = RunCli("make-scenes --out " + (dir / "b").string() + args + " --quiet");
  ASSERT_EQ(quiet.code, 0) << quiet.output;
  EXPECT_EQ(quiet.output.find("%"), std::string::npos) << quiet.output;
  EXPECT_NE(quiet.output.find("wrote 1 scenes"), std::string::npos) << quiet.output;
}

TEST(Demo, ThresholdOnlyRemovesTraqPointMatchesAndIsRecorded) {
  // Procedural pairs (the image folder does not exist), the shipped model, two thresholds.
  const auto dir = FreshTempDir("demo_threshold");
  const std::string args = " --image-dir " + (dir / "no_photos").string() +
                           " --pairs 1 --max-keypoints 512 --threads 1 --quiet";
  int matches[2] = {0, 0};
  const char* thresholds[2] = {"0", "0.3"};
  for (int k = 0; k < 2; ++k) {
    const auto out = dir / ("p" + std::to_string(k));
    const auto r = RunCli("demo --out " + out.string() + args + " --min-probability " +
                          thresholds[k]);
    ASSERT_EQ(r.code, 0) << r.output;
    EXPECT_NE(r.output.find(std::string("P >= ") + (k ? "0.300" : "0.000")), std::string::npos)
        << r.output;
    const traqpoint::Json s = traqpoint::ReadJsonFile(out / "summary.json");
    EXPECT_NEAR(s["min_probability"].get<double>(), std::atof(thresholds[k]), 1e-6);
    ASSERT_EQ(s["results"].size(), 2u) << s.dump();  // TraqPoint, then SIFT
    matches[k] = s["results"][0]["matches"].get<int>();
    EXPECT_GT(s["results"][1]["inlier_ratio"].get<double>(), 0.5) << s.dump();
  }
  EXPECT_GT(matches[0], matches[1]);
  EXPECT_GT(matches[1], 0);
}

TEST(Demo, RefineRadiusMovesOnlyTraqPointPointsAndIsRecorded) {
  // One procedural pair, the shipped model, without and with match refinement: the matches
  // are the same (refinement runs after matching), their errors are not, SIFT is untouched.
  const auto dir = FreshTempDir("demo_refine");
  const std::string args = " --image-dir " + (dir / "no_photos").string() +
                           " --pairs 1 --max-keypoints 512 --threads 1 --quiet";
  traqpoint::Json s[2];
  const char* radius[2] = {"0", "3"};
  for (int k = 0; k < 2; ++k) {
    const auto out = dir / ("r" + std::to_string(k));
    const auto r = RunCli("demo --out " + out.string() + args + " --refine-radius " + radius[k]);
    ASSERT_EQ(r.code, 0) << r.output;
    EXPECT_EQ(r.output.find("refined within") != std::string::npos, k == 1) << r.output;
    s[k] = traqpoint::ReadJsonFile(out / "summary.json");
    EXPECT_NEAR(s[k]["refine_radius"].get<double>(), std::atof(radius[k]), 1e-6);
    ASSERT_EQ(s[k]["results"].size(), 2u) << s[k].dump();
  }
  const auto& tp0 = s[0]["results"][0];
  const auto& tp1 = s[1]["results"][0];
  EXPECT_EQ(tp0["matches"], tp1["matches"]);
  EXPECT_GT(tp0["matches"].get<int>(), 0);
  EXPECT_NE(tp0["mean_error_px"].get<double>(), tp1["mean_error_px"].get<double>());
  EXPECT_EQ(s[0]["results"][1]["mean_error_px"], s[1]["results"][1]["mean_error_px"]);
  EXPECT_EQ(s[0]["results"][1]["inliers"], s[1]["results"][1]["inliers"]);
  // A radius that is not a number of pixels is refused, naming the flag.
  const auto bad = RunCli("demo --out " + (dir / "bad").string() + args + " --refine-radius -2");
  EXPECT_NE(bad.code, 0);
  EXPECT_NE(bad.output.find("--refine-radius"), std::string::npos) << bad.output;
}

TEST(Demo, FlowWindowRefinesEveryMethodsMatchesAndIsRecorded) {
  // The same pair without and with Lucas-Kanade refinement: the matches are the same for both
  // methods, the errors of both change (it works on any keypoints), the flag is recorded.
  const auto dir = FreshTempDir("demo_flow");
  const std::string args = " --image-dir " + (dir / "no_photos").string() +
                           " --pairs 1 --max-keypoints 512 --threads 1 --quiet";
  traqpoint::Json s[2];
  const char* window[2] = {"0", "15"};
  for (int k = 0; k < 2; ++k) {
    const auto out = dir / ("w" + std::to_string(k));
    const auto r = RunCli("demo --out " + out.string() + args + " --flow-window " + window[k]);
    ASSERT_EQ(r.code, 0) << r.output;
    EXPECT_EQ(r.output.find("Lucas-Kanade") != std::string::npos, k == 1) << r.output;
    s[k] = traqpoint::ReadJsonFile(out / "summary.json");
    EXPECT_EQ(s[k]["flow_window"].get<int>(), std::atoi(window[k]));
    ASSERT_EQ(s[k]["results"].size(), 2u) << s[k].dump();
  }
  for (int m = 0; m < 2; ++m) {
    const auto& a = s[0]["results"][m];
    const auto& b = s[1]["results"][m];
    EXPECT_EQ(a["matches"], b["matches"]) << m;
    EXPECT_GT(a["matches"].get<int>(), 0) << m;
    EXPECT_NE(a["mean_error_px"].get<double>(), b["mean_error_px"].get<double>()) << m;
  }
  const auto bad = RunCli("demo --out " + (dir / "bad").string() + args + " --flow-window 14");
  EXPECT_NE(bad.code, 0);
  EXPECT_NE(bad.output.find("--flow-window must be 0 (off) or odd"), std::string::npos)
      << bad.output;
}

TEST(Demo, ScoreThresholdDropsOnlyTraqPointKeypointsAndIsRecorded) {
  // One procedural pair, the shipped model, without and with a score threshold: TraqPoint keeps
  // fewer keypoints (its scores are calibrated, so a high threshold keeps few), SIFT the same.
  const auto dir = FreshTempDir("demo_score");
  const std::string args = " --image-dir " + (dir / "no_photos").string() +
                           " --pairs 1 --max-keypoints 512 --threads 1 --quiet";
  traqpoint::Json s[2];
  const char* threshold[2] = {"0", "0.4"};
  for (int k = 0; k < 2; ++k) {
    const auto out = dir / ("t" + std::to_string(k));
    const auto r = RunCli("demo --out " + out.string() + args + " --score-threshold " +
                          threshold[k]);
    ASSERT_EQ(r.code, 0) << r.output;
    EXPECT_EQ(r.output.find("keypoints scoring >") != std::string::npos, k == 1) << r.output;
    s[k] = traqpoint::ReadJsonFile(out / "summary.json");
    EXPECT_NEAR(s[k]["score_threshold"].get<double>(), std::atof(threshold[k]), 1e-6);
    ASSERT_EQ(s[k]["results"].size(), 2u) << s[k].dump();
  }
  EXPECT_EQ(s[0]["results"][0]["keypoints0"].get<int>(), 512);
  EXPECT_LT(s[1]["results"][0]["keypoints0"].get<int>(), 512);
  EXPECT_EQ(s[0]["results"][1]["keypoints0"], s[1]["results"][1]["keypoints0"]);
  EXPECT_EQ(s[0]["results"][1]["inliers"], s[1]["results"][1]["inliers"]);
  // A threshold outside [0, 1) is refused, naming the flag.
  const auto bad = RunCli("demo --out " + (dir / "bad").string() + args + " --score-threshold 1.5");
  EXPECT_NE(bad.code, 0);
  EXPECT_NE(bad.output.find("--score-threshold"), std::string::npos) << bad.output;
}

TEST(Demo, SavePairsWritesEachPairAndItsHomography) {
  // --save-pairs: image 1 is image 0 warped by the written H, so other tools can rerun the
  // pair; without the flag nothing but drawings and summaries is written.
  const auto dir = FreshTempDir("demo_save_pairs");
  const std::string args = " --image-dir " + (dir / "no_photos").string() +
                           " --pairs 1 --max-keypoints 256 --threads 1 --quiet";
  const auto r = RunCli("demo --out " + (dir / "saved").string() + args + " --save-pairs");
  ASSERT_EQ(r.code, 0) << r.output;
  const auto stem = dir / "saved" / "procedural_0";
  const cv::Mat i0 = cv::imread(stem.string() + "_0.png"), i1 = cv::imread(stem.string() + "_1.png");
  ASSERT_FALSE(i0.empty());
  ASSERT_FALSE(i1.empty());
  EXPECT_EQ(i0.size(), cv::Size(640, 480));
  std::ifstream in(stem.string() + "_H.txt");
  cv::Matx33d H;
  for (int k = 0; k < 9; ++k) ASSERT_TRUE(in >> H.val[k]) << "entry " << k;
  EXPECT_DOUBLE_EQ(H(2, 2), 1.0);
  EXPECT_GT(cv::norm(cv::Mat(H - cv::Matx33d::eye())), 0.01);
  cv::Mat warped;
  cv::warpPerspective(i0, warped, cv::Mat(H), i0.size(), cv::INTER_LINEAR, cv::BORDER_CONSTANT,
                      cv::Scalar::all(0));
  cv::Mat diff;
  cv::absdiff(warped, i1, diff);
  EXPECT_LE(cv::norm(diff, cv::NORM_INF), 1.0);
  const auto plain = RunCli("demo --out " + (dir / "plain").string() + args);
  ASSERT_EQ(plain.code, 0) << plain.output;
  EXPECT_FALSE(std::filesystem::exists(dir / "plain" / "procedural_0_H.txt"));
  EXPECT_TRUE(std::filesystem::exists(dir / "plain" / "summary.json"));
}

}  // namespace
