// End-to-end tests of `traqpoint train-policy` / `train-descriptor` on a tiny generated scene:
// the reward rises, resume after a kill repeats the uninterrupted run, NaN steps are skipped
// and stop the run, 1 process x batch 2 equals 2 processes x batch 1.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <future>
#include <map>
#include <vector>

#include "cli_runner.h"
#include "traqpoint/util/files.h"
#include "traqpoint/util/json.h"

namespace traqpoint {
namespace {
namespace fs = std::filesystem;
using testing::FreshTempDir;
using testing::RunCli;

// One scene of 6 frames at 128x96, generated once for the whole suite.
const fs::path& Scenes() {
  static const fs::path dir = [] {
    const auto d = FreshTempDir("train_scenes");
    const auto r = RunCli("make-scenes --out " + d.string() +
                          " --scenes 1 --frames 6 --width 128 --height 96 --seed 3 --quiet");
    EXPECT_EQ(r.code, 0) << r.output;
    return d;
  }();
  return dir;
}

std::string PolicyFrom(const std::string& init, const fs::path& out, const std::string& extra) {
  return "train-policy --data " + Scenes().string() + " --out " + out.string() + " --init " +
         init + " --height 96 --width 128 --num-samples 64 --workers 1"
         " --min-overlap 0.05 --max-overlap 0.95 --no-augment --quiet --threads 1 " + extra;
}

std::string Policy(const fs::path& out, const std::string& extra) {
  return PolicyFrom("traqpoint-t", out, extra);
}

std::vector<Json> Rows(const fs::path& run) {
  std::vector<Json> rows;
  std::ifstream in(run / "metrics.jsonl");
  std::string line;
  while (std::getline(in, line)) rows.push_back(Json::parse(line));
  return rows;
}

// Float tensors of a TraqPoint model file by name (format: docs/model.md).
std::map<std::string, std::vector<float>> ReadModel(const fs::path& path) {
  const std::string bytes = ReadFile(path);
  uint64_t len = 0;
  std::memcpy(&len, bytes.data() + 16, 8);
  const Json h = Json::parse(bytes.substr(24, len));
  const uint64_t data = (24 + len + 63) / 64 * 64;
  std::map<std::string, std::vector<float>> out;
  for (const auto& t : h["tensors"]) {
    if (t["dtype"] != "float32") continue;
    std::vector<float> v(t["nbytes"].get<uint64_t>() / 4);
    std::memcpy(v.data(), bytes.data() + data + t["offset"].get<uint64_t>(), v.size() * 4);
    out[t["name"].get<std::string>()] = std::move(v);
  }
  return out;
}

TEST(TrainPolicy, TwentyStepsRaiseTheRewardAndWriteTheRunFolder) {
  const auto out = FreshTempDir("train_policy_reward") / "run";
  // Per-point credit averaged over the points raises the training reward (reference
  // aggregation) within 20 steps on every seed tried (1, 2, 3: +0.013 to +0.043); the
  // paper's set credit moves it only within its noise.
  const auto r = RunCli(Policy(out, "--steps 20 --log-every 5 --lr 1e-2 --batch 2 --seed 2 "
                                    "--credit point-mean"));
  ASSERT_EQ(r.code, 0) << r.output;
  const auto rows = Rows(out);
  ASSERT_EQ(rows.size(), 4u);
  EXPECT_EQ(rows.back()["step"], 20);
  for (const char* k : {"loss", "rl_loss", "entropy", "warmup_loss", "mean_reward", "rank_part",
                        "dist_part", "visible_fraction", "lr", "step_time"}) {
    EXPECT_TRUE(rows[0].contains(k)) << k;
  }
  EXPECT_GT(rows.back()["mean_reward"].get<double>(), rows.front()["mean_reward"].get<double>());
  EXPECT_LT(rows.back()["lr"].get<double>(), rows.front()["lr"].get<double>());
  for (const char* f : {"config.json", "curves_reward.png", "curves_loss.png", "checkpoint.pt",
                        "model.tqp", "summary.json", "index.json"}) {
    EXPECT_TRUE(fs::exists(out / f)) << f;
  }
  const Json config = ReadJsonFile(out / "config.json");
  EXPECT_EQ(config["model"]["name"], "traqpoint-t");
  EXPECT_EQ(config["num_samples"], 64);
  // The trained model is a regular model file.
  const auto info = RunCli("model-info --model " + (out / "model.tqp").string());
  EXPECT_EQ(info.code, 0) << info.output;
}

TEST(TrainPolicy, ResumeAfterAKillRepeatsTheUninterruptedRun) {
  const auto dir = FreshTempDir("train_policy_resume");
  const std::string common = "--steps 20 --ckpt-every 5 --log-every 1 --seed 2 --batch 1";
  ASSERT_EQ(RunCli(Policy(dir / "a", common)).code, 0);
  // Dies like kill -9 right after step 12: checkpoint 10 is the last complete one and the
  // metrics rows 11-12 must be dropped on resume.
  const auto killed = RunCli(Policy(dir / "b", common + " --debug-exit-at-step 12"));
  ASSERT_NE(killed.code, 0) << killed.output;
  EXPECT_EQ(ReadJsonFile(dir / "b" / "checkpoint.json")["step"], 10);
  EXPECT_FALSE(fs::exists(dir / "b" / "model.tqp"));
  // Without --resume the folder is refused.
  const auto refused = RunCli(Policy(dir / "b", common));
  EXPECT_NE(refused.code, 0);
  EXPECT_NE(refused.output.find("--resume"), std::string::npos) << refused.output;
  const auto resumed = RunCli(Policy(dir / "b", common + " --resume"));
  ASSERT_EQ(resumed.code, 0) << resumed.output;
  EXPECT_EQ(ReadFile(dir / "a" / "model.tqp"), ReadFile(dir / "b" / "model.tqp"));
  const auto ra = Rows(dir / "a"), rb = Rows(dir / "b");
  ASSERT_EQ(rb.size(), 20u);
  for (size_t i = 0; i < ra.size(); ++i) {
    EXPECT_EQ(ra[i]["step"], rb[i]["step"]);
    EXPECT_EQ(ra[i]["loss"], rb[i]["loss"]) << "row " << i;
  }
}

// SIGTERM (the cleanup handler, then the default action) instead of kill -9: the same
// checkpoint, no temporary file in the run folder, and a bit-exact resume.
TEST(TrainPolicy, ResumeAfterSigtermRepeatsTheUninterruptedRun) {
  const auto dir = FreshTempDir("train_policy_sigterm");
  const std::string common = "--steps 14 --ckpt-every 5 --log-every 1 --seed 3 --batch 1";
  ASSERT_EQ(RunCli(Policy(dir / "a", common)).code, 0);
  const auto killed = RunCli(Policy(dir / "b", common + " --debug-signal-at-step 12"));
  ASSERT_NE(killed.code, 0) << killed.output;
  EXPECT_EQ(ReadJsonFile(dir / "b" / "checkpoint.json")["step"], 10);
  for (const auto& e : fs::recursive_directory_iterator(dir / "b"))
    EXPECT_EQ(e.path().string().find(".tmp."), std::string::npos) << e.path();
  ASSERT_EQ(RunCli(Policy(dir / "b", common + " --resume")).code, 0);
  EXPECT_EQ(ReadFile(dir / "a" / "model.tqp"), ReadFile(dir / "b" / "model.tqp"));
  const auto ra = Rows(dir / "a"), rb = Rows(dir / "b");
  ASSERT_EQ(rb.size(), ra.size());
  for (size_t i = 0; i < ra.size(); ++i) EXPECT_EQ(ra[i]["loss"], rb[i]["loss"]) << "row " << i;
}

// --stop-at-step pauses a run (checkpoint, no model) and --resume finishes it exactly as the
// uninterrupted run; a copy of the paused folder resumed with other stage-2 flags branches a
// second run from the same prefix (how scripts/ablation.sh shares the FAST pretraining).
TEST(TrainPolicy, StopAtStepPausesAndResumeFinishesOrBranches) {
  const auto dir = FreshTempDir("train_policy_pause");
  const std::string common =
      "--steps 12 --ckpt-every 50 --log-every 2 --seed 4 --batch 1 --pretrain-steps 6";
  ASSERT_EQ(RunCli(Policy(dir / "a", common)).code, 0);
  const auto paused = RunCli(Policy(dir / "b", common + " --stop-at-step 6"));
  ASSERT_EQ(paused.code, 0) << paused.output;
  EXPECT_NE(paused.output.find("--resume"), std::string::npos) << paused.output;
  // The checkpoint is written at the pause even though --ckpt-every is larger.
  EXPECT_EQ(ReadJsonFile(dir / "b" / "checkpoint.json")["step"], 6);
  EXPECT_FALSE(fs::exists(dir / "b" / "model.tqp"));
  EXPECT_TRUE(ReadJsonFile(dir / "b" / "summary.json")["paused"].get<bool>());
  EXPECT_EQ(Rows(dir / "b").size(), 3u);
  fs::copy(dir / "b", dir / "c", fs::copy_options::recursive);
  ASSERT_EQ(RunCli(Policy(dir / "b", common + " --resume")).code, 0);
  EXPECT_EQ(ReadFile(dir / "a" / "model.tqp"), ReadFile(dir / "b" / "model.tqp"));
  EXPECT_FALSE(ReadJsonFile(dir / "b" / "summary.json")["paused"].get<bool>());
  // The branch shares the first 6 steps (pretraining alone), then trains with another credit.
  ASSERT_EQ(RunCli(Policy(dir / "c", common + " --resume --credit set-loo --set-samples 2")).code,
            0);
  const auto ra = Rows(dir / "a"), rc = Rows(dir / "c");
  ASSERT_EQ(rc.size(), ra.size());
  for (size_t i = 0; i < 3; ++i) EXPECT_EQ(ra[i]["loss"], rc[i]["loss"]) << "row " << i;
  EXPECT_NE(ra.back()["loss"], rc.back()["loss"]);
  EXPECT_EQ(ReadJsonFile(dir / "c" / "config.json")["credit"], "set-loo");
  EXPECT_NE(ReadFile(dir / "a" / "model.tqp"), ReadFile(dir / "c" / "model.tqp"));
}

// The descriptor cache is keyed by frame and size: a folder filled by another descriptor must
// be refused, not read back (a stage 2 on a new stage 1 would otherwise train on stale maps).
TEST(TrainPolicy, DescriptorCacheOfAnotherModelIsRefused) {
  const auto dir = FreshTempDir("train_policy_cache");
  const std::string cache = " --desc-cache " + (dir / "cache").string();
  ASSERT_EQ(RunCli(Policy(dir / "a", "--steps 2 --batch 1 --seed 1" + cache)).code, 0);
  EXPECT_TRUE(fs::exists(dir / "cache" / "descriptor_fingerprint.txt"));
  // The same descriptor (same preset, same seed) reuses it.
  EXPECT_EQ(RunCli(Policy(dir / "b", "--steps 2 --batch 1 --seed 1" + cache)).code, 0);
  // Another seed gives another random descriptor: refused, naming the flag.
  const auto other = RunCli(Policy(dir / "c", "--steps 2 --batch 1 --seed 2" + cache));
  EXPECT_NE(other.code, 0);
  EXPECT_NE(other.output.find("--desc-cache"), std::string::npos) << other.output;
  EXPECT_NE(other.output.find("another model"), std::string::npos) << other.output;
}

TEST(TrainPolicy, NanStepsAreSkippedCountedAndStopTheRun) {
  const auto dir = FreshTempDir("train_policy_nan");
  auto r = RunCli(Policy(dir / "one", "--steps 6 --log-every 3 --batch 1 --debug-nan-at-step 1"));
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("non-finite"), std::string::npos) << r.output;
  EXPECT_EQ(ReadJsonFile(dir / "one" / "summary.json")["nan_steps"], 1);
  const auto rows = Rows(dir / "one");
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[0]["skipped_in_interval"], 1);
  EXPECT_TRUE(std::isfinite(rows[0]["loss"].get<double>()));
  EXPECT_EQ(rows[1]["skipped_in_interval"], 0);

  r = RunCli(Policy(dir / "many", "--steps 20 --batch 1 --max-nan-steps 3 --debug-nan-at-step 2 "
                                  "--debug-nan-repeat 100"));
  EXPECT_EQ(r.code, 3) << r.output;
  EXPECT_NE(r.output.find("3 non-finite losses in a row"), std::string::npos) << r.output;
  const Json s = ReadJsonFile(dir / "many" / "summary.json");
  EXPECT_EQ(s["steps_done"], 5);
  EXPECT_TRUE(s["stopped_on_nan"].get<bool>());
}

TEST(TrainPolicy, TwoProcessesWithHalfTheBatchGiveTheSameParameters) {
  const auto dir = FreshTempDir("train_policy_ddp");
  const std::string common = "--steps 3 --log-every 1 --seed 4 --lr 1e-3";
  const auto one = RunCli(Policy(dir / "one", common + " --batch 2"));
  ASSERT_EQ(one.code, 0) << one.output;
  const std::string store = "file://" + (dir / "store").string();
  auto rank = [&](int r) {
    return RunCli(Policy(dir / "two", common + " --batch 2 --world-size 2 --rank " +
                                          std::to_string(r) + " --init-method " + store));
  };
  auto r1 = std::async(std::launch::async, rank, 1);
  const auto r0 = rank(0);
  const auto r1v = r1.get();
  ASSERT_EQ(r0.code, 0) << r0.output;
  ASSERT_EQ(r1v.code, 0) << r1v.output;
  const auto a = ReadModel(dir / "one" / "model.tqp");
  const auto b = ReadModel(dir / "two" / "model.tqp");
  ASSERT_EQ(a.size(), b.size());
  int compared = 0;
  for (const auto& [name, va] : a) {
    if (name.rfind("detector.", 0) != 0 || name.find("running_") != std::string::npos) continue;
    const auto& vb = b.at(name);
    ASSERT_EQ(va.size(), vb.size()) << name;
    for (size_t i = 0; i < va.size(); ++i) {
      EXPECT_NEAR(va[i], vb[i], 1e-5 + 1e-4 * std::abs(va[i])) << name << "[" << i << "]";
    }
    ++compared;
  }
  EXPECT_GT(compared, 10);
  // Both runs report the same mean reward (the same samples on the same sequences).
  EXPECT_NEAR(Rows(dir / "one").back()["mean_reward"].get<double>(),
              Rows(dir / "two").back()["mean_reward"].get<double>(), 1e-5);
}

TEST(TrainDescriptor, TenStepsLowerTheLoss) {
  const auto out = FreshTempDir("train_descriptor") / "run";
  const auto r = RunCli("train-descriptor --data " + Scenes().string() + " --out " +
                        out.string() +
                        " --init traqpoint-t --height 96 --width 128 --batch 2 --steps 10"
                        " --log-every 5 --lr 1e-3 --workers 1 --min-overlap 0.05"
                        " --max-overlap 0.95 --no-augment --quiet --threads 2");
  ASSERT_EQ(r.code, 0) << r.output;
  const auto rows = Rows(out);
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_LT(rows[1]["loss"].get<double>(), rows[0]["loss"].get<double>());
  EXPECT_GT(rows[0]["matches"].get<double>(), 30);
  EXPECT_TRUE(fs::exists(out / "model.tqp"));
}

// Stage 1 resumes too (it used to crash in AdamW::step: the shared final LayerNorm was in the
// optimiser twice, and loading its state twice left a null one), and bit-exactly.
TEST(TrainDescriptor, ResumeAfterAKillRepeatsTheUninterruptedRun) {
  const auto dir = FreshTempDir("train_descriptor_resume");
  auto run = [&](const fs::path& out, const std::string& extra) {
    return RunCli("train-descriptor --data " + Scenes().string() + " --out " + out.string() +
                  " --init traqpoint-t --height 96 --width 128 --batch 2 --steps 8"
                  " --log-every 1 --ckpt-every 3 --lr 1e-3 --seed 4 --workers 1"
                  " --min-overlap 0.05 --max-overlap 0.95 --quiet --threads 1 " + extra);
  };
  ASSERT_EQ(run(dir / "a", "").code, 0);
  const auto killed = run(dir / "b", "--debug-exit-at-step 5");
  ASSERT_NE(killed.code, 0) << killed.output;
  EXPECT_EQ(ReadJsonFile(dir / "b" / "checkpoint.json")["step"], 3);
  const auto resumed = run(dir / "b", "--resume");
  ASSERT_EQ(resumed.code, 0) << resumed.output;
  EXPECT_EQ(ReadFile(dir / "a" / "model.tqp"), ReadFile(dir / "b" / "model.tqp"));
  const auto ra = Rows(dir / "a"), rb = Rows(dir / "b");
  ASSERT_EQ(rb.size(), ra.size());
  for (size_t i = 0; i < ra.size(); ++i) EXPECT_EQ(ra[i]["loss"], rb[i]["loss"]) << "row " << i;
}

// --homography-fraction: that share of the pairs are warped photo crops with correspondences
// from the homography; the demo's photos are held out (naming the flag when nothing is left).
TEST(TrainDescriptor, WarpedPhotoPairsReplaceTheirShareOfThePairs) {
  const auto dir = FreshTempDir("train_descriptor_warped");
  auto run = [&](const fs::path& out, const std::string& extra) {
    return RunCli("train-descriptor --data " + Scenes().string() + " --out " + out.string() +
                  " --init traqpoint-t --height 96 --width 128 --batch 2 --steps 6"
                  " --log-every 1 --lr 1e-3 --seed 2 --workers 1 --min-overlap 0.05"
                  " --max-overlap 0.95 --quiet --threads 1 " + extra);
  };
  const std::string mate = " --homography-packages mate-backgrounds";
  const auto all = run(dir / "all", "--homography-fraction 1" + mate);
  ASSERT_EQ(all.code, 0) << all.output;
  for (const auto& row : Rows(dir / "all")) {
    EXPECT_EQ(row["warped_pairs"].get<double>(), 2.0);
    EXPECT_GT(row["matches"].get<double>(), 100);  // most of the 32 x 24 cells
    EXPECT_TRUE(std::isfinite(row["loss"].get<double>()));
  }
  const Json config = ReadJsonFile(dir / "all" / "config.json");
  EXPECT_GT(config["homography_photos"].get<int>(), 0);

  const auto half = run(dir / "half", "--homography-fraction 0.5" + mate);
  ASSERT_EQ(half.code, 0) << half.output;
  double warped = 0;
  for (const auto& row : Rows(dir / "half")) warped += row["warped_pairs"].get<double>();
  EXPECT_GT(warped, 0);
  EXPECT_LT(warped, 12);

  // lomiri-wallpapers-16.04 installs its photos straight into the demo's folder.
  const auto held = run(dir / "held", "--homography-fraction 0.5 "
                                      "--homography-packages lomiri-wallpapers-16.04");
  EXPECT_NE(held.code, 0);
  EXPECT_NE(held.output.find("--homography-holdout"), std::string::npos) << held.output;
  const auto bad = run(dir / "bad", "--homography-fraction 1.5" + mate);
  EXPECT_NE(bad.code, 0);
  EXPECT_NE(bad.output.find("--homography-fraction"), std::string::npos) << bad.output;
}

// --local-negatives R: trains, records the option in config.json (only when set) and refuses
// a negative radius naming the flag.
TEST(TrainDescriptor, LocalNegativesTrainAndAreRecorded) {
  const auto dir = FreshTempDir("train_descriptor_local");
  auto run = [&](const fs::path& out, const std::string& extra) {
    return RunCli("train-descriptor --data " + Scenes().string() + " --out " + out.string() +
                  " --init traqpoint-t --height 96 --width 128 --batch 2 --steps 4"
                  " --log-every 2 --lr 1e-3 --seed 2 --workers 1 --min-overlap 0.05"
                  " --max-overlap 0.95 --no-augment --quiet --threads 1 " + extra);
  };
  const auto plain = run(dir / "plain", "");
  ASSERT_EQ(plain.code, 0) << plain.output;
  const auto local = run(dir / "local", "--local-negatives 1");
  ASSERT_EQ(local.code, 0) << local.output;
  EXPECT_FALSE(ReadJsonFile(dir / "plain" / "config.json").contains("local_negatives"));
  EXPECT_EQ(ReadJsonFile(dir / "local" / "config.json")["local_negatives"], 1);
  // Same seed, same pairs: the neighbours only add competitors, so each positive is less
  // probable and the dual-softmax term larger at step 2.
  const auto a = Rows(dir / "plain"), b = Rows(dir / "local");
  ASSERT_EQ(a.size(), 2u);
  ASSERT_EQ(b.size(), 2u);
  EXPECT_EQ(a[0]["matches"], b[0]["matches"]);
  EXPECT_LT(b[0]["positive_prob"].get<double>(), a[0]["positive_prob"].get<double>());
  const auto bad = run(dir / "bad", "--local-negatives -1");
  EXPECT_NE(bad.code, 0);
  EXPECT_NE(bad.output.find("--local-negatives"), std::string::npos) << bad.output;
}

// The tensors of a model file whose names start with prefix ("detector." / "descriptor.").
std::map<std::string, std::vector<float>> Branch(const fs::path& model, const std::string& prefix) {
  std::map<std::string, std::vector<float>> out;
  for (auto& [name, v] : ReadModel(model)) {
    if (name.rfind(prefix, 0) == 0) out[name] = v;
  }
  return out;
}

TEST(TrainPolicy, ResetDetectorKeepsTheDescriptorAndRestartsThePolicy) {
  const auto dir = FreshTempDir("train_policy_reset");
  // Stage 1 from the preset under seed 5: a trained descriptor, the seed-5 random detector.
  ASSERT_EQ(RunCli("train-descriptor --data " + Scenes().string() + " --out " +
                   (dir / "s1").string() +
                   " --init traqpoint-t --height 96 --width 128 --batch 2 --steps 2 --seed 5"
                   " --workers 1 --min-overlap 0.05 --max-overlap 0.95 --no-augment --quiet"
                   " --threads 1")
                .code,
            0);
  const std::string steps = "--steps 3 --batch 1 --lr 1e-2 --seed 5";
  ASSERT_EQ(RunCli(PolicyFrom((dir / "s1" / "model.tqp").string(), dir / "a", steps)).code, 0);
  // The reset detector under seed 5 is the stage-1 run's own initial detector: same run.
  ASSERT_EQ(RunCli(PolicyFrom((dir / "s1" / "model.tqp").string(), dir / "b",
                              steps + " --reset-detector")).code, 0);
  const auto det_a = Branch(dir / "a" / "model.tqp", "detector.");
  ASSERT_FALSE(det_a.empty());
  EXPECT_EQ(det_a, Branch(dir / "b" / "model.tqp", "detector."));
  // Starting from a's trained policy, the reset throws that policy away (c = b again) but
  // keeps a's descriptor, which is s1's.
  ASSERT_EQ(RunCli(PolicyFrom((dir / "a" / "model.tqp").string(), dir / "c",
                              steps + " --reset-detector")).code, 0);
  ASSERT_EQ(RunCli(PolicyFrom((dir / "a" / "model.tqp").string(), dir / "d", steps)).code, 0);
  EXPECT_EQ(det_a, Branch(dir / "c" / "model.tqp", "detector."));
  EXPECT_NE(det_a, Branch(dir / "d" / "model.tqp", "detector."));
  const auto desc = Branch(dir / "s1" / "model.tqp", "descriptor.");
  ASSERT_FALSE(desc.empty());
  EXPECT_EQ(desc, Branch(dir / "c" / "model.tqp", "descriptor."));
  EXPECT_EQ(ReadJsonFile(dir / "c" / "config.json")["reset_detector"], true);

  // A keypoint branch of another width on the same descriptor.
  const auto e = RunCli(PolicyFrom((dir / "s1" / "model.tqp").string(), dir / "e",
                                   steps + " --reset-detector --detector-dims 4,16,32,64 "
                                           "--detector-head 4"));
  ASSERT_EQ(e.code, 0) << e.output;
  EXPECT_EQ(desc, Branch(dir / "e" / "model.tqp", "descriptor."));
  const Json e_cfg = ReadJsonFile(dir / "e" / "config.json");
  EXPECT_EQ(e_cfg["detector_dims"], Json::parse("[4, 16, 32, 64]"));
  EXPECT_EQ(e_cfg["detector_head"], 4);
  EXPECT_FALSE(ReadJsonFile(dir / "c" / "config.json").contains("detector_dims"));
  const Json model_cfg = e_cfg["model"]["detector"];
  EXPECT_EQ(model_cfg["block_dims"], Json::parse("[4, 16, 32, 64]"));
  EXPECT_EQ(model_cfg["head_dim"], 4);
  size_t wide = 0, narrow = 0;
  for (const auto& [k, v] : Branch(dir / "e" / "model.tqp", "detector.")) wide += v.size();
  for (const auto& [k, v] : det_a) narrow += v.size();
  EXPECT_NE(wide, narrow);
  const auto info = RunCli("model-info --model " + (dir / "e" / "model.tqp").string());
  ASSERT_EQ(info.code, 0) << info.output;
  // The widths need the reset, and four of them.
  const auto no_reset = RunCli(PolicyFrom((dir / "s1" / "model.tqp").string(), dir / "f",
                                          steps + " --detector-dims 4,16,32,64"));
  EXPECT_NE(no_reset.code, 0);
  EXPECT_NE(no_reset.output.find("--reset-detector"), std::string::npos) << no_reset.output;
  const auto three = RunCli(PolicyFrom((dir / "s1" / "model.tqp").string(), dir / "g",
                                       steps + " --reset-detector --detector-dims 4,16,32"));
  EXPECT_NE(three.code, 0);
  EXPECT_NE(three.output.find("--detector-dims"), std::string::npos) << three.output;
}

TEST(TrainPolicy, PretrainAndFrozenBatchNormLogTheDetectorMap) {
  const auto dir = FreshTempDir("train_policy_frozen_bn");
  const std::string common =
      "--steps 8 --log-every 2 --batch 1 --seed 4 --pretrain-steps 2 --bn frozen";
  const auto r = RunCli(Policy(dir / "a", common + " --lr 1e-2"));
  ASSERT_EQ(r.code, 0) << r.output;
  const auto rows = Rows(dir / "a");
  ASSERT_EQ(rows.size(), 4u);
  // Steps 1-2 are FAST supervision alone.
  EXPECT_EQ(rows[0]["w_rl"].get<double>(), 0.0);
  EXPECT_EQ(rows[0]["w_warmup"].get<double>(), 10.0);
  EXPECT_EQ(rows[1]["w_rl"].get<double>(), 1.0);  // 6 steps left: a warm-up of 0 steps
  for (const auto& row : rows) {
    for (const char* k : {"logit_min", "logit_median", "logit_max", "logit_range", "keypoints",
                          "keypoints_score_0.5", "bn_train_eval_rank_corr"}) {
      ASSERT_TRUE(row.contains(k)) << k;
    }
    EXPECT_GT(row["keypoints"].get<double>(), 0);
    EXPECT_LE(row["keypoints_score_0.5"].get<double>(), row["keypoints"].get<double>());
    EXPECT_GE(row["logit_range"].get<double>(), 0);
    EXPECT_LE(std::abs(row["bn_train_eval_rank_corr"].get<double>()), 1.0 + 1e-9);
  }
  const Json config = ReadJsonFile(dir / "a" / "config.json");
  EXPECT_EQ(config["bn"], "frozen");
  EXPECT_EQ(config["pretrain_steps"], 2);
  EXPECT_EQ(config["reward_aggregation"], "reference");
  EXPECT_TRUE(fs::exists(dir / "a" / "curves_keypoints.png"));
  EXPECT_TRUE(fs::exists(dir / "a" / "curves_detector.png"));
  // With the statistics frozen after step 2, the detector's BatchNorm running means are those
  // of step 2: a run killed there and resumed with a learning rate of ~0 (other weights, so
  // other statistics if they were still updated) ends with a's.
  const std::string b = common + " --ckpt-every 2";
  ASSERT_NE(RunCli(Policy(dir / "b", b + " --lr 1e-2 --debug-exit-at-step 2")).code, 0);
  ASSERT_EQ(RunCli(Policy(dir / "b", b + " --resume --lr 1e-12 --lr-min 0")).code, 0);
  auto running = [](const fs::path& model) {
    std::map<std::string, std::vector<float>> out;
    for (auto& [name, v] : ReadModel(model)) {
      if (name.find("detector.") == 0 && name.find("running_mean") != std::string::npos) {
        out[name] = v;
      }
    }
    return out;
  };
  const auto ra = running(dir / "a" / "model.tqp");
  ASSERT_FALSE(ra.empty());
  EXPECT_EQ(ra, running(dir / "b" / "model.tqp"));
  // A bad value names the flag.
  const auto bad = RunCli(Policy(dir / "c", "--steps 4 --bn batch"));
  EXPECT_NE(bad.code, 0);
  EXPECT_NE(bad.output.find("--bn"), std::string::npos) << bad.output;
}

// --entropy-scale multiplies the reference's entropy weight schedule (0.015 -> 0.005) at
// every step and is recorded in the run's config.
TEST(TrainPolicy, EntropyScaleMultipliesTheEntropyWeight) {
  const auto dir = FreshTempDir("train_policy_entropy_scale");
  const std::string common = "--steps 4 --log-every 1 --batch 1 --seed 4";
  ASSERT_EQ(RunCli(Policy(dir / "ref", common)).code, 0);
  const auto r = RunCli(Policy(dir / "x4", common + " --entropy-scale 4"));
  ASSERT_EQ(r.code, 0) << r.output;
  const auto ref = Rows(dir / "ref"), x4 = Rows(dir / "x4");
  ASSERT_EQ(ref.size(), 4u);
  ASSERT_EQ(x4.size(), 4u);
  EXPECT_NEAR(ref[0]["entropy_weight"].get<double>(), 0.015, 1e-9);
  for (size_t i = 0; i < ref.size(); ++i) {
    EXPECT_NEAR(x4[i]["entropy_weight"].get<double>(),
                4 * ref[i]["entropy_weight"].get<double>(), 1e-9) << "row " << i;
  }
  const Json config = ReadJsonFile(dir / "x4" / "config.json");
  EXPECT_EQ(config["entropy_scale"].get<double>(), 4.0);
  EXPECT_NEAR(config["entropy_weight"][0].get<double>(), 0.06, 1e-12);
  EXPECT_NEAR(config["entropy_weight"][1].get<double>(), 0.02, 1e-12);
  const auto bad = RunCli(Policy(dir / "bad", common + " --entropy-scale -1"));
  EXPECT_NE(bad.code, 0);
  EXPECT_NE(bad.output.find("--entropy-scale"), std::string::npos) << bad.output;
}

// --warmup-sigma sets the FAST target's blur: recorded only when set (so older configs still
// match on --resume), it changes the warm-up loss of the same frames, and a bad value names
// the flag. The supervised baseline under frozen BN also trains without descriptors.
TEST(TrainPolicy, WarmupSigmaChangesTheTargetAndIsRecordedOnlyWhenSet) {
  const auto dir = FreshTempDir("train_policy_warmup_sigma");
  const std::string common = "--steps 2 --log-every 1 --batch 1 --seed 4 --supervised-only";
  ASSERT_EQ(RunCli(Policy(dir / "ref", common)).code, 0);
  const auto r = RunCli(Policy(dir / "s1", common + " --warmup-sigma 1"));
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_FALSE(ReadJsonFile(dir / "ref" / "config.json").contains("warmup_sigma"));
  EXPECT_EQ(ReadJsonFile(dir / "s1" / "config.json")["warmup_sigma"].get<double>(), 1.0);
  const auto ref = Rows(dir / "ref"), s1 = Rows(dir / "s1");
  ASSERT_EQ(ref.size(), 2u);
  ASSERT_EQ(s1.size(), 2u);
  // Step 0 sees the same frames and weights in both runs; only the target differs.
  EXPECT_NE(ref[0]["warmup_loss"].get<double>(), s1[0]["warmup_loss"].get<double>());
  const auto frozen = RunCli(Policy(dir / "fz", common + " --warmup-sigma 1 --bn frozen"));
  ASSERT_EQ(frozen.code, 0) << frozen.output;
  EXPECT_TRUE(fs::exists(dir / "fz" / "model.tqp"));
  const auto bad = RunCli(Policy(dir / "bad", common + " --warmup-sigma 5"));
  EXPECT_NE(bad.code, 0);
  EXPECT_NE(bad.output.find("--warmup-sigma"), std::string::npos) << bad.output;
}

// --warmup-cells and --warmup-repeat-radius (ours) reach the warm-up loss of the same frames,
// are recorded in config.json (the radius only when set), the kept share of the FAST corners
// goes into the metrics, and bad combinations name the flag.
TEST(TrainPolicy, CellWiseAndReDetectedWarmUpsAreUsedAndRecorded) {
  const auto dir = FreshTempDir("train_policy_warmup_cells");
  const std::string common =
      "--steps 2 --log-every 1 --batch 1 --seed 4 --supervised-only --bn frozen";
  ASSERT_EQ(RunCli(Policy(dir / "ref", common)).code, 0);
  const auto r = RunCli(Policy(dir / "cells", common + " --warmup-cells"));
  ASSERT_EQ(r.code, 0) << r.output;
  const auto rr = RunCli(Policy(dir / "rep", common + " --warmup-cells --warmup-repeat-radius 1"));
  ASSERT_EQ(rr.code, 0) << rr.output;
  EXPECT_EQ(ReadJsonFile(dir / "ref" / "config.json")["warmup"], "mse");
  EXPECT_EQ(ReadJsonFile(dir / "cells" / "config.json")["warmup"], "cells");
  EXPECT_FALSE(ReadJsonFile(dir / "cells" / "config.json").contains("warmup_repeat_radius"));
  EXPECT_EQ(ReadJsonFile(dir / "rep" / "config.json")["warmup_repeat_radius"].get<int>(), 1);
  const auto ref = Rows(dir / "ref"), cells = Rows(dir / "cells"), rep = Rows(dir / "rep");
  ASSERT_EQ(cells.size(), 2u);
  ASSERT_EQ(rep.size(), 2u);
  // A cross-entropy over 65 classes starts near log 65, far above the MSE of a sparse map.
  EXPECT_GT(cells[0]["warmup_loss"].get<double>(), 10 * ref[0]["warmup_loss"].get<double>());
  EXPECT_FALSE(cells[0].contains("warmup_kept"));
  const double kept = rep[0]["warmup_kept"].get<double>();
  EXPECT_GT(kept, 0.0);
  EXPECT_LT(kept, 1.0);  // generated scenes move: some corners are not found again
  EXPECT_NE(rep[0]["warmup_loss"].get<double>(), cells[0]["warmup_loss"].get<double>());
  EXPECT_TRUE(fs::exists(dir / "rep" / "model.tqp"));
  // --warmup-cells-mix: the MSE plus a share of the cell-wise loss, recorded only when set.
  const auto mix = RunCli(Policy(dir / "mix", common + " --warmup-cells-mix 0.01"));
  ASSERT_EQ(mix.code, 0) << mix.output;
  EXPECT_EQ(ReadJsonFile(dir / "mix" / "config.json")["warmup_cells_mix"].get<double>(), 0.01);
  EXPECT_FALSE(ReadJsonFile(dir / "cells" / "config.json").contains("warmup_cells_mix"));
  EXPECT_NEAR(Rows(dir / "mix")[0]["warmup_loss"].get<double>(),
              ref[0]["warmup_loss"].get<double>() + 0.01 * cells[0]["warmup_loss"].get<double>(),
              1e-4 * ref[0]["warmup_loss"].get<double>());
  // --consistency-weight: the cross-view term goes into the metrics and the config (only when
  // set); the FAST part of the warm-up is the cell-wise run's. (The fresh detector's map is
  // flat, so the term is tiny here; Stage2.CrossViewConsistency* checks how it is weighted.)
  const auto cv = RunCli(Policy(dir / "cv", common + " --warmup-cells --consistency-weight 0.5"));
  ASSERT_EQ(cv.code, 0) << cv.output;
  EXPECT_EQ(ReadJsonFile(dir / "cv" / "config.json")["consistency_weight"].get<double>(), 0.5);
  EXPECT_FALSE(ReadJsonFile(dir / "cells" / "config.json").contains("consistency_weight"));
  const auto cvr = Rows(dir / "cv");
  ASSERT_EQ(cvr.size(), 2u);
  EXPECT_NEAR(cvr[0]["warmup_loss"].get<double>(), cells[0]["warmup_loss"].get<double>(),
              1e-5 * cells[0]["warmup_loss"].get<double>());
  EXPECT_GT(cvr[0]["consistency_loss"].get<double>(), 0.0);
  EXPECT_GT(cvr[0]["consistency_seen"].get<double>(), 0.0);
  EXPECT_LE(cvr[0]["consistency_seen"].get<double>(), 1.0);
  EXPECT_FALSE(cells[0].contains("consistency_loss"));
  for (const std::string bad_flags :
       {" --warmup-cells --warmup-bce", " --warmup-repeat-radius 9",
        " --warmup-cells --warmup-sigma 1", " --warmup-cells-mix -1",
        " --warmup-cells-mix 0.1 --warmup-cells",
        " --consistency-weight -1"}) {
    const auto bad = RunCli(Policy(dir / "bad", common + bad_flags));
    EXPECT_NE(bad.code, 0) << bad_flags;
    EXPECT_NE(bad.output.find(bad_flags.substr(1, bad_flags.find(' ', 1) - 1)),
              std::string::npos)
        << bad.output;
  }
}

// --redetect-radius replaces the reference's patch rank by the re-detection score: the same
// seed and samples give another rank part, and the run's config records the term.
TEST(TrainPolicy, RedetectRadiusReplacesTheRankTermAndIsRecorded) {
  const auto dir = FreshTempDir("train_policy_redetect");
  const std::string common = "--steps 3 --log-every 1 --batch 1 --seed 4";
  ASSERT_EQ(RunCli(Policy(dir / "ref", common)).code, 0);
  const auto r = RunCli(Policy(dir / "rd", common + " --redetect-radius 3"));
  ASSERT_EQ(r.code, 0) << r.output;
  const auto ref = Rows(dir / "ref"), rd = Rows(dir / "rd");
  ASSERT_EQ(ref.size(), 3u);
  ASSERT_EQ(rd.size(), 3u);
  EXPECT_NE(ref[0]["rank_part"].get<double>(), rd[0]["rank_part"].get<double>());
  // The distinctiveness term and the visibility do not change on the same first samples.
  EXPECT_EQ(ref[0]["visible_fraction"].get<double>(), rd[0]["visible_fraction"].get<double>());
  EXPECT_EQ(ref[0]["dist_part"].get<double>(), rd[0]["dist_part"].get<double>());
  const Json config = ReadJsonFile(dir / "rd" / "config.json");
  EXPECT_EQ(config["redetect_radius"].get<double>(), 3.0);
  EXPECT_EQ(config["redetect_topk"].get<int>(), config["num_samples"].get<int>());
  EXPECT_FALSE(ReadJsonFile(dir / "ref" / "config.json").contains("redetect_radius"));
  for (const std::string bad_flags :
       {" --redetect-radius -1", " --redetect-topk 8", " --redetect-radius 3 --reward match"}) {
    const auto bad = RunCli(Policy(dir / "bad", common + bad_flags));
    EXPECT_NE(bad.code, 0) << bad_flags;
    EXPECT_NE(bad.output.find(bad_flags.substr(1, bad_flags.find(' ', 1) - 1)),
              std::string::npos)
        << bad.output;
  }
}

// --rank-gate in-view lets in-view pairs that fail the descriptor check earn the rank term:
// on the same seed and samples the visibility and the distinctiveness part are unchanged, the
// rank part is another (averaged over the in-view pairs), and the config records the gate.
TEST(TrainPolicy, InViewRankGateIsUsedAndRecorded) {
  const auto dir = FreshTempDir("train_policy_rank_gate");
  const std::string common = "--steps 2 --log-every 1 --batch 1 --seed 4";
  ASSERT_EQ(RunCli(Policy(dir / "ref", common)).code, 0);
  const auto r = RunCli(Policy(dir / "gate", common + " --rank-gate in-view"));
  ASSERT_EQ(r.code, 0) << r.output;
  const auto ref = Rows(dir / "ref"), gate = Rows(dir / "gate");
  ASSERT_EQ(ref.size(), 2u);
  ASSERT_EQ(gate.size(), 2u);
  EXPECT_EQ(ref[0]["visible_fraction"].get<double>(), gate[0]["visible_fraction"].get<double>());
  EXPECT_EQ(ref[0]["in_view_fraction"].get<double>(), gate[0]["in_view_fraction"].get<double>());
  EXPECT_EQ(ref[0]["dist_part"].get<double>(), gate[0]["dist_part"].get<double>());
  EXPECT_GT(gate[0]["in_view_fraction"].get<double>(), gate[0]["visible_fraction"].get<double>());
  EXPECT_NE(ref[0]["rank_part"].get<double>(), gate[0]["rank_part"].get<double>());
  EXPECT_EQ(ReadJsonFile(dir / "gate" / "config.json")["rank_gate"].get<std::string>(), "in-view");
  EXPECT_FALSE(ReadJsonFile(dir / "ref" / "config.json").contains("rank_gate"));
  for (const std::string bad_flags :
       {" --rank-gate all", " --rank-gate in-view --reward match",
        " --rank-gate in-view --no-rank-reward"}) {
    const auto bad = RunCli(Policy(dir / "bad", common + bad_flags));
    EXPECT_NE(bad.code, 0) << bad_flags;
    EXPECT_NE(bad.output.find("--rank-gate"), std::string::npos) << bad.output;
  }
}

TEST(TrainCli, MissingDataSaysHowToMakeScenes) {
  const auto r = RunCli("train-descriptor --init traqpoint-t --out /tmp/traqpoint_no_run");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("make-scenes"), std::string::npos) << r.output;
  const auto b = RunCli("train-policy --data " + Scenes().string() +
                        " --init traqpoint-t --out /tmp/traqpoint_no_run --batch 3 "
                        "--world-size 2");
  EXPECT_NE(b.code, 0);
  EXPECT_NE(b.output.find("--world-size"), std::string::npos) << b.output;
}

}  // namespace
}  // namespace traqpoint
