// The ablation table's variant labels, read from train-policy config files.
#include "traqpoint/eval/ablation.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "traqpoint/util/check.h"

namespace traqpoint {
namespace {
namespace fs = std::filesystem;

fs::path WriteRun(const std::string& name, const Json& config) {
  const fs::path dir = fs::temp_directory_path() / "traqpoint_ablation_label" / name;
  fs::create_directories(dir);
  std::ofstream(dir / "config.json") << config.dump();
  return dir;
}

TEST(AblationVariant, LabelNamesTheRecipe) {
  Json c = {{"seq_len", 5}, {"num_samples", 256}, {"reward", "track"}, {"rank_reward", true},
            {"dist_reward", true}, {"supervised_only", false}, {"credit", "set"},
            {"grid_logp", "global"}, {"warmup_floor", 0.0}};
  EXPECT_EQ(ReadAblationVariant(WriteRun("paper", c)).label, "5 frames, track (rank+dist), N 256");
  c["credit"] = "covisible";
  c["grid_logp"] = "local";
  c["warmup_floor"] = 0.5;
  c["seq_len"] = 2;
  c["dist_reward"] = false;
  const auto v = ReadAblationVariant(WriteRun("recipe", c));
  EXPECT_EQ(v.name, "recipe");
  EXPECT_EQ(v.label,
            "2 frames, track (rank), N 256, credit covisible, local grid log p, warm-up floor 0.5");
  EXPECT_EQ(v.fields["grid_logp"], "local");
  c = {{"seq_len", 5}, {"num_samples", 256}, {"credit", "set-loo"}, {"set_samples", 8}};
  EXPECT_EQ(ReadAblationVariant(WriteRun("loo", c)).label,
            "5 frames, track (rank+dist), N 256, credit set-loo x8");
  c = {{"seq_len", 5}, {"num_samples", 256}, {"reward_aggregation", "paper"}, {"bn", "frozen"},
       {"pretrain_steps", 120}};
  EXPECT_EQ(ReadAblationVariant(WriteRun("agg", c)).label,
            "5 frames, track (rank+dist), N 256, paper R_i, frozen BN, pretrain 120");
  c = {{"seq_len", 5}, {"num_samples", 256}, {"rank_patch", 5}, {"common", {{"height", 240}}}};
  EXPECT_EQ(ReadAblationVariant(WriteRun("p5", c)).label,
            "5 frames, track (rank+dist), N 256, rank patch 5");
  c["rank_patch"] = 30;  // the default at 240 px
  EXPECT_EQ(ReadAblationVariant(WriteRun("p30", c)).label, "5 frames, track (rank+dist), N 256");
  c["entropy_scale"] = 1.0;  // the reference's entropy weight
  EXPECT_EQ(ReadAblationVariant(WriteRun("e1", c)).label, "5 frames, track (rank+dist), N 256");
  c["entropy_scale"] = 4.0;
  EXPECT_EQ(ReadAblationVariant(WriteRun("e4", c)).label,
            "5 frames, track (rank+dist), N 256, entropy x4");
  c["redetect_radius"] = 3.0;
  c["redetect_topk"] = 256;
  EXPECT_EQ(ReadAblationVariant(WriteRun("rd3", c)).label,
            "5 frames, track (rank+dist), N 256, re-detect 3 px top 256, entropy x4");
  c = {{"seq_len", 5}, {"supervised_only", true}, {"bn", "frozen"}, {"pretrain_steps", 120},
       {"reward_aggregation", "reference"}};
  EXPECT_EQ(ReadAblationVariant(WriteRun("sup", c)).label,
            "no RL (FAST-supervised), frozen BN, pretrain 120");
  c["detector_dims"] = Json::array({4, 16, 32, 64});
  c["detector_head"] = 0;  // --init's
  EXPECT_EQ(ReadAblationVariant(WriteRun("wide", c)).label,
            "no RL (FAST-supervised), frozen BN, pretrain 120, detector 4/16/32/64");
  c["detector_dims"] = Json::array();
  c["detector_head"] = 4;
  EXPECT_EQ(ReadAblationVariant(WriteRun("head", c)).label,
            "no RL (FAST-supervised), frozen BN, pretrain 120, head 4");
  c["warmup_sigma"] = 1.0;
  EXPECT_EQ(ReadAblationVariant(WriteRun("sigma", c)).label,
            "no RL (FAST-supervised), frozen BN, pretrain 120, head 4, FAST sigma 1");
  c.erase("warmup_sigma");
  c["warmup"] = "cells";
  c["warmup_repeat_radius"] = 1;
  EXPECT_EQ(ReadAblationVariant(WriteRun("cells", c)).label,
            "no RL (FAST-supervised), frozen BN, pretrain 120, head 4, cell-wise warm-up, FAST "
            "re-detected within 1 px");
  c["warmup"] = "mse";  // the reference's loss is not named
  c.erase("warmup_repeat_radius");
  EXPECT_EQ(ReadAblationVariant(WriteRun("mse", c)).label,
            "no RL (FAST-supervised), frozen BN, pretrain 120, head 4");
  c["warmup_cells_mix"] = 0.01;
  EXPECT_EQ(ReadAblationVariant(WriteRun("mix", c)).label,
            "no RL (FAST-supervised), frozen BN, pretrain 120, head 4, + 0.01 x cell-wise warm-up");
  // Configs written before these options existed still read.
  const auto old = ReadAblationVariant(
      WriteRun("old", {{"seq_len", 5}, {"num_samples", 128}, {"supervised_only", false}}));
  EXPECT_EQ(old.label, "5 frames, track (rank+dist), N 128");
  EXPECT_THROW(ReadAblationVariant(WriteRun("stage1", {{"stage", "descriptor"}})), Error);
}

}  // namespace
}  // namespace traqpoint
