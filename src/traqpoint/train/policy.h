// Stage-2 policy pieces as free functions on tensors: hybrid sampler, REINFORCE loss, spatial
// entropy, FAST warm-up target and the loss-weight schedules (DESIGN.md §4, paper §3.3-3.5).
#pragma once

#include <torch/torch.h>

#include <cstdint>

namespace traqpoint {

// Global log-softmax over all H*W pixels of each image (named apart from the model layer's
// GlobalLogSoftmax so train links on its own): [B,1,H,W] -> [B,1,H,W]. This is the
// policy pi_theta; every sample's log-probability is read from it.
torch::Tensor LogPolicy(const torch::Tensor& logits);

struct HybridSamplerOptions {
  int grid_cell = 40;         // px side of a grid cell (reference: 40 at 480 px, 16 at 192 px)
  int num_global = 112;       // extra samples drawn with replacement from the global softmax
  // false (paper, reference): every log-probability is read from the global log-softmax.
  // true: a grid sample's log-probability is that of the draw that made it, the log-softmax
  // of its cell, so its credit moves mass inside the cell only (global samples unchanged).
  bool local_grid_logp = false;
  bool Check() const;         // throws naming the bad field
};

struct PolicySample {
  torch::Tensor coords;     // [B,N,2] float (x,y), integer-valued pixel positions
  torch::Tensor log_probs;  // [B,N] log pi(x) from the GLOBAL log-softmax (grid samples: the
                            // cell's, with local_grid_logp); carries the gradient
  int64_t num_grid = 0;     // the first num_grid points are one per cell, row-major cell order
};

// One categorical sample per grid cell from the softmax of that cell's logits, then
// `num_global` samples from the global softmax. Cells tile the top-left
// floor(H/G)*G x floor(W/G)*G region (the remainder strip only gets global samples).
// `gen` makes the draw reproducible (one generator per step in the training loop).
PolicySample HybridSample(const torch::Tensor& logits, const HybridSamplerOptions& options,
                          c10::optional<at::Generator> gen = c10::nullopt);

// Reads log_policy [B,1,H,W] at integer coords [B,N,2] (x,y) -> [B,N].
torch::Tensor GatherAtPixels(const torch::Tensor& map, const torch::Tensor& coords);

// Spatial entropy of the policy pooled on a grid x grid layout of cells: each cell's
// probabilities are renormalised (sum + 1e-8), H_cell = -sum p log(p + 1e-8), result = mean over
// cells and batch (a scalar). Rewards spreading mass inside every region rather than
// collapsing onto a few pixels. H and W must be multiples of `grid`.
torch::Tensor SpatialEntropy(const torch::Tensor& policy, int grid = 16);

// REINFORCE without baseline: -mean_b(R_b * sum_i log p_bi). reward [B] (no gradient),
// log_probs [B,N].
torch::Tensor ReinforceLoss(const torch::Tensor& reward, const torch::Tensor& log_probs);
// Set credit with a leave-one-out baseline over K action sets drawn on the same sequence:
// -mean_{b,k}((R_bk - mean_{k' != k} R_bk') * sum_i log p_bki). rewards [B,K] (no gradient),
// log_prob_sums [B,K] (sum over the N samples of set k). The baseline removes what the K sets
// share, the sequence's difficulty, so only the difference between sets drives the policy;
// it is unbiased because a set's baseline does not depend on that set. K must be >= 2.
torch::Tensor LeaveOneOutReinforceLoss(const torch::Tensor& rewards,
                                       const torch::Tensor& log_prob_sums);
// Per-sample credit: -mean_b sum_i (R_bi - mean(R)) log p_bi, R = per_point [B,N] (detached);
// mean_over_points divides by N.
// mask [B,N] bool (optional) keeps only the credited points: the baseline is the mean of R
// over them and the others contribute nothing.
torch::Tensor PointReinforceLoss(const torch::Tensor& per_point, const torch::Tensor& log_probs,
                                 bool mean_over_points = false,
                                 const torch::Tensor& mask = {});

// Warm-up target: cv::FAST (threshold 20, non-max suppression) corners of the RGB [0,1]
// images [B,3,H,W] rendered as ones, GaussianBlur 13x13 sigma 2, divided by the max.
// Returns [B,1,H,W] float.
torch::Tensor FastWarmupTarget(const torch::Tensor& rgb01, int fast_threshold = 20,
                               double sigma = 2.0);

// The corners behind that target: cv::FAST (non-max suppression) on the RGB [0,1] images
// [B,3,H,W], as a map [B,1,H,W] float holding each corner's FAST response at its pixel (at
// least 1) and 0 elsewhere.
torch::Tensor FastCornerMap(const torch::Tensor& rgb01, int fast_threshold = 20);

// corners [B,1,H,W] (> 0 at a corner) -> the blurred target of FastWarmupTarget (13x13
// Gaussian of the given sigma over the corner pixels, divided by each map's max).
torch::Tensor BlurredCornerTarget(const torch::Tensor& corners, double sigma = 2.0);

// Ours: the corners of frame 0 that FAST finds again where the geometry says they go.
// corner_maps [B,F,1,H,W] (FastCornerMap of every frame), depths [B,F,H,W] (metres, 0 =
// missing), intrinsics [B,F,3,3], target_from_ref [B,F-1,4,4]. A reference corner with depth
// is projected into each target; where it lands inside the image with a consistent depth
// (|z - z_t| / z_t < depth_rel_thresh, or no target depth) it is "in view", and it is
// re-detected when a target corner lies within `radius` px (Chebyshev distance to the rounded
// projection). Kept: the corners re-detected in every target where they are in view, and the
// corners in view in none (no evidence either way: dropping them would teach the detector
// where the training cameras keep points in view). Returns frame 0's map with the dropped
// corners zeroed, [B,1,H,W]; `kept_fraction` (optional) receives kept / all corners.
torch::Tensor RepeatableCorners(const torch::Tensor& corner_maps, const torch::Tensor& depths,
                                const torch::Tensor& intrinsics,
                                const torch::Tensor& target_from_ref, int radius,
                                double depth_rel_thresh = 0.2,
                                double* kept_fraction = nullptr);

// Ours, after SuperPoint's detector loss: the logits [B,1,H,W] of each cell x cell block plus
// a "no corner" logit fixed at 0 form a softmax over cell^2 + 1 classes; the class is the
// pixel of the block's strongest corner (corners [B,1,H,W], > 0 at a corner, the value its
// strength) or "no corner". Mean cross-entropy over the blocks; rows and columns past the last
// whole block are left out. Unlike the blurred target it asks for the exact pixel, and a lone
// peak's softmax probability equals sigmoid(logit), so extraction's scores keep their meaning.
torch::Tensor CellWarmupLoss(const torch::Tensor& logits, const torch::Tensor& corners,
                             int cell = 8);

// Ours: cross-view consistency of the detector's own peaks, from the ground-truth geometry.
// ref_logits [B,1,H,W] (with gradient); target_logits [B,F-1,1,H,W] (treated as constants);
// depths [B,F,H,W] (metres, 0 = missing), intrinsics [B,F,3,3], target_from_ref [B,F-1,4,4].
// Every reference pixel with depth is projected into each target; it is "seen" there when it
// lands inside the image, in front of the camera, on a target depth within depth_rel_thresh
// of its own (occluded or depthless landings are not seen). The target logits are sampled
// bilinearly at the landings, so each reference cell x cell block gets the target's view of
// the same surface, and CellWarmupLoss's softmax (cell^2 pixels + a "no corner" logit at 0)
// turns both into distributions. The loss is KL(q || p) with p the reference block's softmax
// and q the mean of the warped softmaxes over the targets that see all of the block's pixels,
// averaged over the blocks seen by at least one target (0 when none is). A detector that
// fires on the same surface point in every view, to the pixel, has loss 0; FAST's corners,
// which move with the image's sampling, do not. `seen_fraction` (optional) receives the share
// of blocks that entered the mean.
torch::Tensor CrossViewCellLoss(const torch::Tensor& ref_logits,
                                const torch::Tensor& target_logits, const torch::Tensor& depths,
                                const torch::Tensor& intrinsics,
                                const torch::Tensor& target_from_ref,
                                double depth_rel_thresh = 0.2, int cell = 8,
                                double* seen_fraction = nullptr);

// Warm-up loss between sigmoid(logits) and the target: MSE by default (reference), BCE on the
// logits when `bce` (the paper's wording).
torch::Tensor WarmupLoss(const torch::Tensor& logits, const torch::Tensor& target, bool bce);

// Loss-term weights at step t of a run of total_steps (reference schedule).
struct Stage2Weights {
  double rl = 1.0;        // 0.1 -> 1 linearly over the warm-up, then 1
  double warmup = 0.0;    // 10 -> 0 linearly over the warm-up, then 0 (or the floor)
  double entropy = 0.0;   // lambda: 0.015 -> 0.005 linearly over the whole run
};

struct Stage2ScheduleOptions {
  double warmup_fraction = 0.1;   // share of steps with the FAST warm-up
  double warmup_weight0 = 10.0;   // warm-up weight at step 0
  double rl_weight0 = 0.1;        // RL weight at step 0
  double lambda0 = 0.015;         // entropy weight at step 0
  double lambda1 = 0.005;         // entropy weight at the last step
  // Warm-up weight never below this (0 = the paper's schedule). A floor keeps the detector
  // anchored to the FAST map while RL re-ranks it (a regulariser for short CPU runs).
  double warmup_floor = 0.0;
  // Steps of FAST supervision alone (RL and entropy weights 0, warm-up weight warmup_weight0)
  // before the paper's schedule starts; the schedule then runs over the remaining steps. The
  // paper's warm-up alone does not take hold on a small batch: the RL gradient (norm 8-29)
  // is clipped together with the warm-up's and drowns it.
  int64_t pretrain_steps = 0;
  bool Check() const;
};

// warmup cutoff = floor(total_steps * warmup_fraction) (55000 -> 5500 as in the reference).
Stage2Weights Stage2WeightsAt(int64_t step, int64_t total_steps,
                              const Stage2ScheduleOptions& options = {});
// First step after the warm-up (pretrain steps + the decaying warm-up): from here on the
// warm-up weight is the floor and the RL weight 1.
int64_t Stage2WarmupEnd(int64_t total_steps, const Stage2ScheduleOptions& options = {});

}  // namespace traqpoint
