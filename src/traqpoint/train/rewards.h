// Stage-2 rewards as free functions on tensors: visibility from depth + pose + descriptor
// cosine, the rank reward, the ratio-test distinctiveness reward and their per-track
// aggregation (DESIGN.md §4, paper §3.2-3.4). All functions run without gradient.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <string>

namespace traqpoint {

struct RewardOptions {
  double depth_rel_thresh = 0.2;  // |z_proj - z_t| / z_t below this passes (missing depth passes)
  double desc_cos_thresh = 0.5;   // cosine of the frozen descriptors above this passes
  // Rank patch side in px; 0 = the reference's 60 px at 480 px scaled with the image height.
  int rank_patch = 0;
  // Our re-detection rank term (not the paper's; 0 = off, the reference's patch rank). With
  // R > 0 a frame's rank score is clamp(1 - d / R, 0, 1), d the distance in px from the
  // projection to the nearest of the target map's `redetect_topk` strongest local maxima
  // (5x5 windows: extraction's SimpleNms without its re-admission rounds): 1 when the
  // detector would select the same point again, 0 when no selected point lies within R px.
  // The patch rank only asks for a high logit within a 30-60 px patch, which a broad textured
  // region satisfies without any repeatable peak.
  double redetect_radius = 0;
  int redetect_topk = 0;          // maxima kept per target map; 0 = N, the sampled points
  double rank_floor = 0.2;        // R_rank = clamp((rank - floor) / (1 - floor), 0, 1)
  double ratio_max = 0.85;        // R_dist = clamp((max - ratio) / max, 0, 1)
  bool use_rank = true;           // ablation --no-rank-reward
  bool use_dist = true;           // ablation --no-dist-reward
  bool average_parts = false;     // paper: per-frame reward = mean of the parts; reference: sum
  // How the per-frame rewards become R_i and R(A).
  // "reference" (default; the authors' calculate_advanced_rewardv2): R_i = sum of the frame
  //   rewards / number of target frames where the point projects INSIDE the image, a frame
  //   failing the depth or descriptor check contributing 0; R(A) = mean of R_i over the points
  //   inside the image in at least one target; every one of the N projected target descriptors
  //   is a ratio-test distractor (off-image ones sample to zero vectors). A point that stays in
  //   view but stops matching is penalised: the track term. A point without reference depth
  //   (sky) cannot be followed: it counts as in view and failing in every target.
  // "paper" (the paper's formula): R_i = mean over the frames where the point is visible;
  //   R(A) = mean over the points visible in at least one frame; only in-image projections
  //   are distractors. A point matched in 1 of 4 frames scores like one matched in all 4.
  std::string aggregation = "reference";
  // Ours: which (point, frame) pairs earn the rank term. "visible" (the reference): in view,
  // depth consistent and the descriptor check passed. "in-view": in view with consistent
  // depth (and reference depth), whatever the descriptor says. The rank term is the
  // detector's own: under "visible" it is 0 wherever the frozen descriptor fails (about 63%
  // of the in-view pairs of the shipped model, session 24), however repeatable the point.
  // The distinctiveness term keeps the visible gate. No parity mode.
  std::string rank_gate = "visible";
  double w_track = 1.0;           // scales R(A)
  // Reference quirks (parity mode only): points without reference depth are kept (they
  // project from the camera centre); out-of-image points stay ratio-test distractors; depth is
  // read at trunc(u), trunc(v); the rank cell index is not clamped (wraps / throws); in bounds
  // means u < W rather than u <= W - 1. Parity mode always aggregates as "reference".
  bool parity = false;

  bool Check() const;  // throws naming the bad field
  int RankPatch(int64_t image_height) const;
};

// Bilinear sample (align_corners=True, grid 2p/(S-1)-1 in IMAGE pixels) of map [B,C,h,w] at
// uv [B,N,2] of an image of size image_h x image_w. Returns [B,N,C]; zeros outside.
torch::Tensor SampleBilinear(const torch::Tensor& map, const torch::Tensor& uv, int64_t image_h,
                             int64_t image_w);

// Value of map [B,H,W] at the pixel of uv [B,N,2]: nearest (round) or trunc (reference);
// indices clamped into the image. Returns [B,N].
torch::Tensor SamplePixel(const torch::Tensor& map, const torch::Tensor& uv, bool truncate);

// Back-projects pixels uv [B,N,2] with depth [B,N] through K [B,3,3] -> camera points [B,N,3].
torch::Tensor Unproject(const torch::Tensor& uv, const torch::Tensor& depth, const torch::Tensor& K);

// Projects camera points [B,N,3] by T [B,4,4] (target_from_ref) and K [B,3,3].
// uv [B,N,2]; z [B,N] unclamped (the division uses max(z, 1e-6)).
struct Projection {
  torch::Tensor uv;
  torch::Tensor z;
};
Projection ProjectPoints(const torch::Tensor& points, const torch::Tensor& T, const torch::Tensor& K);

// Rank of the target logit at each projection inside its patch of the target logit map.
struct RankResult {
  torch::Tensor proj_logit;  // [B,N] bilinear logit at uv
  torch::Tensor cell;        // [B,N] int64 row-major patch index
  torch::Tensor count;       // [B,N] int64 patch values strictly below proj_logit
  torch::Tensor rank;        // [B,N] count / patch^2
  torch::Tensor score;       // [B,N] clamp((rank - floor) / (1 - floor), 0, 1)
};
// Patch = the cell floor(u/P), floor(v/P) of a P-px grid; by default the cell's top-left is
// clamped so the patch stays inside the image; parity mode reproduces the reference's
// unclamped row-major index. logits [B,1,H,W].
RankResult RankReward(const torch::Tensor& logits, const torch::Tensor& uv, int patch,
                      double rank_floor = 0.2, bool parity = false);

// Re-detection score of projections uv [B,N,2] on target logits [B,1,H,W]: the `topk`
// strongest local maxima of the map (SimpleNms of the scores, radius 2, no extra rounds) are
// the points the detector would select; score = clamp(1 - d / radius, 0, 1), d the distance
// to the nearest of them ([B,N]). `distance` (optional) receives d.
torch::Tensor RedetectScore(const torch::Tensor& logits, const torch::Tensor& uv, double radius,
                            int64_t topk, torch::Tensor* distance = nullptr);

// Ratio test among the N projected target descriptors: ratio_i = d(ref_i, tgt_i) /
// (min_{m != i, distractor_m} d(ref_i, tgt_m) + 1e-8), Euclidean on L2-normalised descriptors
// [B,N,D]. distractor [B,N] bool selects which targets may be distractors (undefined = all).
// exact = false uses torch's matmul-based distances (parity mode).
torch::Tensor DistinctivenessRatio(const torch::Tensor& ref_desc, const torch::Tensor& tgt_desc,
                                   const torch::Tensor& distractor = {}, bool exact = true);
// clamp((ratio_max - ratio) / ratio_max, 0, 1)
torch::Tensor DistinctivenessScore(const torch::Tensor& ratio, double ratio_max = 0.85);
// clamp((rank - floor) / (1 - floor), 0, 1)
torch::Tensor RankScore(const torch::Tensor& rank, double rank_floor = 0.2);

struct TrackRewardInputs {
  torch::Tensor coords;           // [B,N,2] sampled reference pixels (x,y)
  torch::Tensor depths;           // [B,F,H,W] metres, <= 0 = missing; frame 0 = reference
  torch::Tensor intrinsics;       // [B,F,3,3] pixel intrinsics per frame
  torch::Tensor target_from_ref;  // [B,F-1,4,4] reference-camera -> target-camera coordinates
  torch::Tensor desc_maps;        // [B,F,D,h,w] frozen dense descriptors (any stride)
  torch::Tensor logits;           // [B,F,1,H,W] detector logits (used as constants)
};

// Everything the reward computes; per-target tensors are [B,T,N] with T = F-1.
struct TrackRewardResult {
  torch::Tensor ref_points;       // [B,N,3]
  torch::Tensor ref_depth;        // [B,N]
  torch::Tensor ref_depth_valid;  // [B,N] bool
  torch::Tensor ref_desc;         // [B,N,D] bilinear, not normalised
  torch::Tensor uv;               // [B,T,N,2]
  torch::Tensor z;                // [B,T,N] projected depth, clamped at 1e-6
  torch::Tensor in_bounds, target_depth, depth_ok, similarity, desc_ok, visible;
  // in bounds & depth consistent & reference depth: the camera's part of visibility, without
  // the descriptor check (in_view_fraction; the rank term's gate under rank_gate "in-view")
  torch::Tensor in_view;
  torch::Tensor proj_logit, cell, rank_count, rank, rank_score, ratio, ratio_score;
  torch::Tensor frame_reward;     // [B,T,N]
  torch::Tensor count;            // [B,N] frames R_i divides by (reference: in view; paper: visible)
  torch::Tensor accumulated;      // [B,N] sum of frame rewards
  torch::Tensor per_point;        // [B,N] R_i (0 where count is 0)
  torch::Tensor counted;          // [B,N] bool: the point enters R(A) (count > 0)
  torch::Tensor total;            // [B] R(A) * w_track
  torch::Tensor mean_rank_part;   // [B] mean rank score over the (point, frame) pairs of its gate
  torch::Tensor mean_dist_part;   // [B] mean distinctiveness score over visible (point, frame)
  double visible_fraction = 0;    // visible (point, frame) pairs / all pairs
  // (point, frame) pairs whose projection lies in the image with consistent depth (and with
  // reference depth) / all pairs: the camera's part of visibility, without the descriptor check. visible_fraction
  // falling while this holds means the sampled points fail the descriptor check more often;
  // both falling, that they leave the view (or are occluded) more often.
  double in_view_fraction = 0;
};

// The track-aware reward of the sampled reference points over the F-1 target frames.
TrackRewardResult ComputeTrackReward(const TrackRewardInputs& in, const RewardOptions& options);

// Plain pairwise match reward (ablation --reward match): only the first target frame; a point
// earns 1 when it is visible there and its own projection is the nearest target descriptor.
TrackRewardResult ComputeMatchReward(const TrackRewardInputs& in, const RewardOptions& options);

}  // namespace traqpoint
