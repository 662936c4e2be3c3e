// One stage-2 training step (see stage2.h).
#include "traqpoint/train/stage2.h"

#include <cmath>
#include <vector>

#include "traqpoint/util/check.h"
#include "traqpoint/util/timer.h"

namespace traqpoint {

bool Stage2Options::Check() const {
  sampler.Check();
  reward.Check();
  schedule.Check();
  THROW_CHECK(reward_type == "track" || reward_type == "match",
              "--reward must be track or match, not ", reward_type);
  THROW_CHECK_GT(entropy_grid, 0, "entropy_grid");
  THROW_CHECK(credit == "set" || credit == "point" || credit == "point-mean" ||
                  credit == "covisible" || credit == "set-loo",
              "--credit must be set, set-loo, point, point-mean or covisible, not ", credit);
  if (credit == "set-loo")
    THROW_CHECK_GE(set_samples, 2, "--set-samples must be >= 2 with --credit set-loo");
  THROW_CHECK(!(warmup_cells && warmup_bce), "the cell-wise warm-up has no BCE variant");
  THROW_CHECK_GE(warmup_repeat_radius, 0, "warmup_repeat_radius");
  THROW_CHECK(consistency_weight >= 0 && std::isfinite(consistency_weight),
              "consistency_weight must be >= 0, got ", consistency_weight);
  THROW_CHECK(warmup_cells_mix >= 0 && !(warmup_cells && warmup_cells_mix > 0),
              "warmup_cells_mix adds the cell-wise loss to the regression (not to itself)");
  return true;
}

double RankCorrelation(const torch::Tensor& a, const torch::Tensor& b) {
  THROW_CHECK_EQ(a.numel(), b.numel(), "RankCorrelation: sizes differ");
  auto ranks = [](const torch::Tensor& x) {
    const auto order = x.flatten().argsort();
    auto r = torch::empty_like(order);
    r.index_put_({order}, torch::arange(order.numel(), order.options()));
    auto d = r.to(torch::kDouble);
    return d - d.mean();
  };
  const auto ra = ranks(a), rb = ranks(b);
  return ((ra * rb).sum() / (ra.norm() * rb.norm()).clamp_min(1e-12)).item<double>();
}

Stage2StepResult Stage2Loss(const LogitsFn& logits_fn, const Stage2Batch& batch, int64_t step,
                            int64_t total_steps, const Stage2Options& o,
                            c10::optional<at::Generator> gen) {
  o.Check();
  THROW_CHECK_EQ(batch.images.dim(), 5, "images must be [B,F,3,H,W]");
  const int64_t b = batch.images.size(0), f = batch.images.size(1);
  const int64_t h = batch.images.size(3), w = batch.images.size(4);
  Stage2StepResult res;
  Timer timer;
  torch::Tensor logits_all, ref_logits;  // [B,F,1,H,W] and [B,1,H,W] (with gradient)
  if (o.frozen_bn) {
    ref_logits = logits_fn(batch.images.select(1, 0));
    // Frozen statistics: a frame's logits do not depend on the others. The supervised
    // baseline's FAST loss reads the reference frame only, so it runs no target at all unless
    // the cross-view term asks for them.
    if (!o.supervised_only || o.consistency_weight > 0) {
      torch::NoGradGuard no_grad;
      const auto targets = logits_fn(batch.images.slice(1, 1).reshape({b * (f - 1), 3, h, w}));
      logits_all = torch::cat(
          {ref_logits.detach().unsqueeze(1), targets.view({b, f - 1, 1, h, w})}, 1);
    }
  } else {
    logits_all = logits_fn(batch.images.reshape({b * f, 3, h, w})).view({b, f, 1, h, w});
    ref_logits = logits_all.select(1, 0);
  }
  res.seconds_forward = timer.Seconds();
  timer.Reset();
  res.weights = Stage2WeightsAt(step, total_steps, o.schedule);
  torch::Tensor corners;  // the FAST corners the warm-up asks for, [B,1,H,W]
  if (o.warmup_repeat_radius > 0) {
    THROW_CHECK_GE(f, 2, "a re-detected FAST warm-up needs sequences of >= 2 frames");
    const auto maps = FastCornerMap(batch.images.reshape({b * f, 3, h, w})).view({b, f, 1, h, w});
    corners = RepeatableCorners(maps, batch.depths, batch.intrinsics, batch.target_from_ref,
                                o.warmup_repeat_radius, o.reward.depth_rel_thresh,
                                &res.warmup_kept);
  } else {
    corners = FastCornerMap(batch.images.select(1, 0));
  }
  auto warm = o.warmup_cells
                  ? CellWarmupLoss(ref_logits, corners)
                  : WarmupLoss(ref_logits, BlurredCornerTarget(corners, o.warmup_sigma),
                               o.warmup_bce);
  if (o.warmup_cells_mix > 0)
    warm = warm + o.warmup_cells_mix * CellWarmupLoss(ref_logits, corners);
  res.warmup_loss = warm.item<double>();  // the FAST term alone, comparable across runs
  if (o.consistency_weight > 0) {
    THROW_CHECK_GE(f, 2, "the cross-view consistency term needs sequences of >= 2 frames");
    const auto cons = CrossViewCellLoss(ref_logits, logits_all.slice(1, 1), batch.depths,
                                        batch.intrinsics, batch.target_from_ref,
                                        o.reward.depth_rel_thresh, 8, &res.consistency_seen);
    res.consistency_loss = cons.item<double>();
    warm = warm + o.consistency_weight * cons;
  }
  if (o.supervised_only) {
    // Baseline without RL: the detector regresses the FAST map for the whole run, and the
    // weights reported are the ones used (not the RL schedule's).
    res.weights.rl = 0.0;
    res.weights.entropy = 0.0;
    res.weights.warmup = o.schedule.warmup_weight0;
    res.loss = res.weights.warmup * warm;
    res.seconds_reward = timer.Seconds();
    return res;
  }
  TrackRewardInputs in;
  in.depths = batch.depths;
  in.intrinsics = batch.intrinsics;
  in.target_from_ref = batch.target_from_ref;
  in.desc_maps = batch.desc_maps;
  in.logits = logits_all.detach();
  auto reward_of = [&](const PolicySample& s) {
    in.coords = s.coords;
    return o.reward_type == "match" ? ComputeMatchReward(in, o.reward)
                                    : ComputeTrackReward(in, o.reward);
  };
  // One action set per sequence; set-loo draws further sets on the same sequences (the
  // network ran once; sampling and rewards are cheap), each credited against the others.
  const int sets = o.credit == "set-loo" ? o.set_samples : 1;
  std::vector<PolicySample> samples;
  std::vector<TrackRewardResult> rewards;
  for (int k = 0; k < sets; ++k) {
    samples.push_back(HybridSample(ref_logits, o.sampler, gen));
    rewards.push_back(reward_of(samples.back()));
  }
  const auto& sample = samples.front();
  const auto& reward = rewards.front();
  std::vector<torch::Tensor> set_rewards, logp_sums;
  double rank_sum = 0, dist_sum = 0, visible_sum = 0, in_view_sum = 0;
  for (int k = 0; k < sets; ++k) {
    set_rewards.push_back(rewards[k].total.view({-1}));
    logp_sums.push_back(samples[k].log_probs.sum(1));
    rank_sum += rewards[k].mean_rank_part.mean().item<double>();
    dist_sum += rewards[k].mean_dist_part.mean().item<double>();
    visible_sum += rewards[k].visible_fraction;
    in_view_sum += rewards[k].in_view_fraction;
  }
  const auto all_rewards = torch::stack(set_rewards, 1);  // [B,K]
  res.seconds_reward = timer.Seconds();
  const auto policy = LogPolicy(ref_logits).exp();
  const auto ent = SpatialEntropy(policy, o.entropy_grid);
  torch::Tensor rl;
  if (o.credit == "set-loo") {
    rl = LeaveOneOutReinforceLoss(all_rewards, torch::stack(logp_sums, 1));
  } else if (o.credit == "set") {
    rl = ReinforceLoss(reward.total, sample.log_probs);
  } else if (o.credit == "covisible") {
    // Only points that project into some target with consistent depth are credited: whether a
    // point leaves the view is the camera's doing, and crediting it teaches a spatial prior
    // (mass moves to where the training trajectories keep points in view).
    THROW_CHECK(reward.in_bounds.defined() && reward.depth_ok.defined());
    const auto covisible = (reward.in_bounds & reward.depth_ok).any(1);  // [B,N]
    rl = PointReinforceLoss(reward.per_point, sample.log_probs, true, covisible);
  } else {
    rl = PointReinforceLoss(reward.per_point, sample.log_probs, o.credit == "point-mean");
  }
  res.loss = res.weights.rl * (rl - res.weights.entropy * ent) + res.weights.warmup * warm;
  res.rl_loss = rl.item<double>();
  res.entropy = ent.item<double>();
  res.mean_reward = all_rewards.mean().item<double>();
  res.rank_part = rank_sum / sets;
  res.dist_part = dist_sum / sets;
  res.visible_fraction = visible_sum / sets;
  res.in_view_fraction = in_view_sum / sets;
  return res;
}

}  // namespace traqpoint
