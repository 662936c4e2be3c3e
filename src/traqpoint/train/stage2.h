// One stage-2 training step as a function of a detector: sample, reward, REINFORCE + entropy
// + FAST warm-up, with the reference schedules. Model- and data-agnostic so the CLI loop, the
// benchmark and the tests share it.
#pragma once

#include <torch/torch.h>

#include <functional>
#include <string>

#include "traqpoint/train/policy.h"
#include "traqpoint/train/rewards.h"

namespace traqpoint {

struct Stage2Options {
  HybridSamplerOptions sampler;    // grid cell 40 px at 480 px + 112 global samples
  RewardOptions reward;
  Stage2ScheduleOptions schedule;
  std::string reward_type = "track";  // "track" (paper) | "match" (plain pairwise ablation)
  bool supervised_only = false;    // ablation: warm-up loss only, no RL (weight kept at its max)
  bool warmup_bce = false;         // BCE warm-up (paper) instead of MSE (reference)
  double warmup_sigma = 2.0;       // blur of the FAST warm-up target, px (reference: 2)
  // Ours: the warm-up as a cell-wise softmax over 8x8 blocks (CellWarmupLoss) instead of the
  // regression to the blurred map; warmup_sigma and warmup_bce do not apply.
  bool warmup_cells = false;
  // Ours: > 0 adds this weight x the cell-wise loss to the regression (with warmup_cells off).
  double warmup_cells_mix = 0;
  // Ours: > 0 keeps only the FAST corners of the reference frame that are re-detected within
  // this many px in the sequence's targets where they are in view (RepeatableCorners).
  int warmup_repeat_radius = 0;
  // Ours: > 0 adds this weight x CrossViewCellLoss (the reference frame's cell-wise softmax
  // against the targets' logits warped by the ground-truth depth and pose) to the warm-up
  // loss, so the detector learns to fire on the same surface point in every view.
  double consistency_weight = 0;
  // REINFORCE credit assignment. "set" (paper and reference): every sample of a sequence is
  // weighted by the set reward R(A). "point" (our variance reduction for short CPU runs):
  // sample i is weighted by its own track reward R_i minus the batch mean of R_i, so points
  // that track worse than average are pushed down. "point-mean": the same averaged over the
  // N points instead of summed, so the entropy term keeps its weight whatever N is.
  // "covisible": point-mean over the points that project into at least one target inside the
  // image with consistent depth (baseline = their mean reward); the others get no credit.
  // "set-loo": the paper's set reward, but `set_samples` action sets are drawn per sequence and
  // each is credited with its R(A) minus the mean R of the other sets (leave-one-out
  // baseline). Same objective as "set", far lower variance: without a baseline every sampled
  // point is pushed up by R(A) ~ 0.5 while the signal is the small difference between sets.
  std::string credit = "set";
  int set_samples = 4;             // action sets per sequence for "set-loo" (>= 2)
  int entropy_grid = 16;           // spatial entropy pooling grid
  // The detector's BatchNorm uses its running statistics (eval mode), so a frame's logits do
  // not depend on the other frames of the forward: the reference frame is run with gradient
  // and the targets without (the map RL optimises is the map extraction uses; 1/5 of the
  // backward). false: all frames in one train-mode forward, as the reference.
  bool frozen_bn = false;
  bool Check() const;
};

// One batch of sequences; frame 0 is the reference.
struct Stage2Batch {
  torch::Tensor images;           // [B,F,3,H,W] RGB in [0,1]
  torch::Tensor depths;           // [B,F,H,W] metres, 0 = missing
  torch::Tensor intrinsics;       // [B,F,3,3]
  torch::Tensor target_from_ref;  // [B,F-1,4,4]
  torch::Tensor desc_maps;        // [B,F,D,h,w] frozen descriptors (computed once, cached)
};

struct Stage2StepResult {
  torch::Tensor loss;         // scalar with gradient to the detector
  double rl_loss = 0;         // -mean(R sum log p)
  double entropy = 0;         // H(P)
  double warmup_loss = 0;     // MSE/BCE to the FAST map (or the cell-wise cross-entropy)
  double warmup_kept = 1;     // fraction of the FAST corners kept by warmup_repeat_radius
  double consistency_loss = 0;  // CrossViewCellLoss (when consistency_weight > 0)
  double consistency_seen = 0;  // share of reference blocks it averaged over
  double mean_reward = 0;     // mean over the batch of R(A)
  double rank_part = 0;       // mean rank reward over visible (point, frame)
  double dist_part = 0;       // mean distinctiveness reward over visible (point, frame)
  double visible_fraction = 0;
  double in_view_fraction = 0;  // TrackRewardResult::in_view_fraction, mean over the sets
  Stage2Weights weights;
  double seconds_forward = 0, seconds_reward = 0;
};

// logits_fn maps images [B*F,3,H,W] to logits [B*F,1,H,W] (all frames in one batch, so
// training-mode BatchNorm sees them together, as in the reference).
using LogitsFn = std::function<torch::Tensor(const torch::Tensor&)>;

// Spearman rank correlation of two tensors with the same number of values (ties broken by
// position): how far train-mode BatchNorm reorders a detector map against eval mode.
double RankCorrelation(const torch::Tensor& a, const torch::Tensor& b);

Stage2StepResult Stage2Loss(const LogitsFn& logits_fn, const Stage2Batch& batch, int64_t step,
                            int64_t total_steps, const Stage2Options& options,
                            c10::optional<at::Generator> gen = c10::nullopt);

}  // namespace traqpoint
