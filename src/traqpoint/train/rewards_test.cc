// Tests of the stage-2 rewards against hand-computed values on tiny maps.
#include "traqpoint/train/rewards.h"

#include <gtest/gtest.h>

#include <cmath>

namespace traqpoint {
namespace {

torch::Tensor Uv(std::vector<float> xy) {
  const int64_t n = static_cast<int64_t>(xy.size()) / 2;
  return torch::tensor(xy).view({1, n, 2});
}

TEST(Rewards, RankRewardByHand) {
  const auto logits = torch::arange(16, torch::kFloat).view({1, 1, 4, 4});  // value = 4y + x
  const auto r = RankReward(logits, Uv({1, 1, 2.5f, 0, 3, 3}), 2);
  // (1,1): logit 5 in cell {0,1,4,5}: 3 below -> rank 0.75 -> (0.75-0.2)/0.8
  // (2.5,0): logit 2.5 in cell {2,3,6,7}: 1 below -> 0.25 -> 0.0625
  // (3,3): logit 15 in cell {10,11,14,15}: 3 below
  EXPECT_TRUE(torch::equal(r.count, torch::tensor({3L, 1L, 3L}).view({1, 3})));
  EXPECT_NEAR(r.score[0][0].item<double>(), 0.6875, 1e-6);
  EXPECT_NEAR(r.score[0][1].item<double>(), 0.0625, 1e-6);
  EXPECT_NEAR(r.proj_logit[0][1].item<double>(), 2.5, 1e-6);
  EXPECT_TRUE(torch::equal(r.cell, torch::tensor({0L, 1L, 3L}).view({1, 3})));
}

TEST(Rewards, RankCellClampedByDefaultAndWrapsInParityMode) {
  const auto logits = torch::arange(25, torch::kFloat).view({1, 1, 5, 5});  // value = 5y + x
  // (4,4) on a 5x5 image with 2-px patches: the last patch is clamped to rows/cols 3..4.
  const auto r = RankReward(logits, Uv({4, 4}), 2);
  EXPECT_EQ(r.count.item<int64_t>(), 3);  // {18,19,23,24} below 24
  // Parity: cell (2,0) of a 2-column grid wraps to row 1, column 0 (values {10,11,15,16}).
  const auto p = RankReward(logits, Uv({4, 0}), 2, 0.2, true);
  EXPECT_EQ(p.cell.item<int64_t>(), 2);
  EXPECT_EQ(p.count.item<int64_t>(), 0);  // logit 4 is below all of them
  // ... and (4,4) runs past the end of the grid.
  EXPECT_THROW(RankReward(logits, Uv({4, 4}), 2, 0.2, true), std::exception);
}

TEST(Rewards, DistinctivenessRatioByHand) {
  const auto ref = torch::tensor({1.f, 0.f, 0.f, 1.f, 0.8f, 0.6f}).view({1, 3, 2});
  const auto tgt = torch::tensor({1.f, 0.f, 0.f, 1.f, 0.6f, 0.8f}).view({1, 3, 2});
  const auto ratio = DistinctivenessRatio(ref, tgt);
  EXPECT_NEAR(ratio[0][0].item<double>(), 0.0, 1e-6);
  EXPECT_NEAR(ratio[0][1].item<double>(), 0.0, 1e-6);
  // d(ref2, tgt2) = sqrt(0.08); nearest other = tgt0 at sqrt(0.4)
  EXPECT_NEAR(ratio[0][2].item<double>(), std::sqrt(0.08 / 0.4), 1e-6);
  EXPECT_NEAR(DistinctivenessScore(ratio)[0][2].item<double>(),
              (0.85 - std::sqrt(0.2)) / 0.85, 1e-6);
  // Without tgt0 as a distractor, the nearest other is tgt1 at sqrt(0.8).
  const auto distractor = torch::tensor({false, true, true}).view({1, 3});
  EXPECT_NEAR(DistinctivenessRatio(ref, tgt, distractor)[0][2].item<double>(),
              std::sqrt(0.08 / 0.8), 1e-6);
  EXPECT_EQ(DistinctivenessScore(torch::tensor({0.9f})).item<float>(), 0.f);
  EXPECT_NEAR(RankScore(torch::tensor({0.6f})).item<double>(), 0.5, 1e-6);
}

// A 5x5 toy sequence: reference + 2 targets. K = f 10, c (2,2); reference depth 2 except a
// hole at (0,0); target depth 2.1 except 3 at (2,1) and (1,1). Target 1 is shifted by
// t = (0.2, 0, 0), target 2 is the identity. All descriptors (1,0); target logits = column x.
TrackRewardInputs ToyInputs() {
  TrackRewardInputs in;
  in.coords = Uv({2, 2, 1, 1, 4, 4, 0, 0});
  auto depths = torch::full({1, 3, 5, 5}, 2.1f);
  depths[0][0].fill_(2.f);
  depths[0][0][0][0] = 0.f;
  for (int t = 1; t < 3; ++t) depths[0][t][1][2] = 3.f, depths[0][t][1][1] = 3.f;
  in.depths = depths;
  auto K = torch::tensor({10.f, 0.f, 2.f, 0.f, 10.f, 2.f, 0.f, 0.f, 1.f}).view({1, 1, 3, 3});
  in.intrinsics = K.expand({1, 3, 3, 3}).contiguous();
  auto T = torch::eye(4).view({1, 1, 4, 4}).repeat({1, 2, 1, 1});
  T[0][0][0][3] = 0.2f;
  in.target_from_ref = T;
  auto desc = torch::zeros({1, 3, 2, 5, 5});
  desc.select(2, 0).fill_(1.f);
  in.desc_maps = desc;
  in.logits = torch::arange(5, torch::kFloat).view({1, 1, 1, 1, 5}).expand({1, 3, 1, 5, 5})
                  .contiguous();
  return in;
}

TEST(Rewards, VisibilityByHand) {
  RewardOptions o;
  o.rank_patch = 2;
  const auto r = ComputeTrackReward(ToyInputs(), o);
  // Target 1: (2,2)->(3,2) depth ok; (1,1)->(2,1) depth 3 vs 2 fails; (4,4)->(5,4) outside.
  EXPECT_NEAR(r.uv[0][0][0][0].item<double>(), 3.0, 1e-5);
  EXPECT_NEAR(r.uv[0][0][0][1].item<double>(), 2.0, 1e-5);
  EXPECT_NEAR(r.uv[0][0][2][0].item<double>(), 5.0, 1e-5);
  EXPECT_NEAR(r.z[0][0][0].item<double>(), 2.0, 1e-6);
  const auto vis = r.visible.to(torch::kLong);
  EXPECT_TRUE(torch::equal(vis[0][0], torch::tensor({1L, 0L, 0L, 0L})));
  EXPECT_TRUE(torch::equal(vis[0][1], torch::tensor({1L, 0L, 1L, 0L})));
  EXPECT_FALSE(r.ref_depth_valid[0][3].item<bool>());
  EXPECT_FALSE(r.depth_ok[0][0][1].item<bool>());
  EXPECT_FALSE(r.in_bounds[0][0][2].item<bool>());
  // Out of the image the descriptor samples to zero: cosine 0 fails the check.
  EXPECT_FALSE(r.desc_ok[0][0][2].item<bool>());
  EXPECT_TRUE(r.desc_ok[0][1][2].item<bool>());
  EXPECT_NEAR(r.visible_fraction, 3.0 / 8.0, 1e-9);
  // In view with consistent depth: the same 3 of 8 pairs (every in-view descriptor agrees).
  EXPECT_NEAR(r.in_view_fraction, 3.0 / 8.0, 1e-9);
  // A target-2 descriptor at (4,4) turned away fails the cosine check there: visible drops
  // to 2 of 8, in view stays 3 of 8.
  auto in = ToyInputs();
  in.desc_maps[0][2].select(1, 4).select(1, 4).copy_(torch::tensor({0.f, 1.f}));
  const auto turned = ComputeTrackReward(in, o);
  EXPECT_NEAR(turned.visible_fraction, 2.0 / 8.0, 1e-9);
  EXPECT_NEAR(turned.in_view_fraction, 3.0 / 8.0, 1e-9);
}

// --rank-gate in-view (ours): a pair in view with consistent depth earns the rank term even
// when the descriptor check fails; the distinctiveness term keeps the visible gate.
TEST(Rewards, InViewRankGateIgnoresTheDescriptorCheck) {
  RewardOptions o;
  o.rank_patch = 2;
  auto in = ToyInputs();
  // Point 2's target-2 descriptor turned away: in view, but the cosine check fails there.
  in.desc_maps[0][2].select(1, 4).select(1, 4).copy_(torch::tensor({0.f, 1.f}));
  const auto visible = ComputeTrackReward(in, o);
  EXPECT_FALSE(visible.visible[0][1][2].item<bool>());
  EXPECT_EQ(visible.frame_reward[0][1][2].item<double>(), 0.0);
  o.rank_gate = "in-view";
  const auto in_view = ComputeTrackReward(in, o);
  // Its rank (logit 4 in the clamped patch, rank 0.5) now counts; its ratio score does not.
  EXPECT_NEAR(in_view.rank_score[0][1][2].item<double>(), 0.375, 1e-6);
  EXPECT_EQ(in_view.ratio_score[0][1][2].item<double>(), 0.0);
  EXPECT_NEAR(in_view.frame_reward[0][1][2].item<double>(), 0.375, 1e-6);
  // Every other (point, frame) pair is the same; pairs out of view earn nothing either way.
  auto diff = (in_view.frame_reward - visible.frame_reward).abs();
  diff[0][1][2] = 0;
  EXPECT_EQ(diff.max().item<double>(), 0.0);
  EXPECT_EQ(in_view.rank_score[0][0][2].item<double>(), 0.0);  // outside the image
  EXPECT_EQ(in_view.rank_score[0][0][1].item<double>(), 0.0);  // depth fails
  // R_i of point 2 (in view in target 2 only) rises from 0 to 0.375.
  EXPECT_NEAR(in_view.per_point[0][2].item<double>(), 0.375, 1e-6);
  EXPECT_EQ(visible.per_point[0][2].item<double>(), 0.0);
  o.rank_gate = "everywhere";
  EXPECT_THROW(ComputeTrackReward(in, o), std::exception);
  o.rank_gate = "in-view";
  o.parity = true;
  EXPECT_THROW(ComputeTrackReward(in, o), std::exception);
}

TEST(Rewards, TrackAggregationByHand) {
  RewardOptions o;
  o.rank_patch = 2;
  auto r = ComputeTrackReward(ToyInputs(), o);
  // Point 0: target 1 rank 2/4 -> 0.375, ratio 0 -> 1; target 2 rank 0 -> 0, ratio -> 1.
  // Point 2: target 2 only, clamped patch cols 3..4, logit 4 -> rank 0.5 -> 0.375 + 1.
  EXPECT_NEAR(r.frame_reward[0][0][0].item<double>(), 1.375, 1e-6);
  EXPECT_NEAR(r.frame_reward[0][1][0].item<double>(), 1.0, 1e-6);
  EXPECT_NEAR(r.per_point[0][0].item<double>(), 1.1875, 1e-6);
  EXPECT_NEAR(r.per_point[0][2].item<double>(), 1.375, 1e-6);
  // Default (reference) aggregation: point 1 is in view in both targets and fails both, point
  // 3 has no reference depth; both enter R(A) with 0.
  EXPECT_EQ(r.per_point[0][1].item<double>(), 0.0);
  EXPECT_TRUE(r.counted.all().item<bool>());
  EXPECT_NEAR(r.count[0][2].item<double>(), 1.0, 1e-9);  // in view in target 2 only
  EXPECT_NEAR(r.total.item<double>(), (1.1875 + 1.375) / 4, 1e-6);
  o.use_rank = false;
  EXPECT_NEAR(ComputeTrackReward(ToyInputs(), o).total.item<double>(), 2.0 / 4, 1e-6);
  o.use_rank = true;
  o.use_dist = false;
  EXPECT_NEAR(ComputeTrackReward(ToyInputs(), o).total.item<double>(), (0.1875 + 0.375) / 4,
              1e-6);
  o.use_dist = true;
  o.average_parts = true;
  EXPECT_NEAR(ComputeTrackReward(ToyInputs(), o).total.item<double>(), (1.1875 + 1.375) / 8,
              1e-6);
  // The paper's formula: R(A) over the points visible at least once (0 and 2).
  o.average_parts = false;
  o.aggregation = "paper";
  r = ComputeTrackReward(ToyInputs(), o);
  EXPECT_NEAR(r.total.item<double>(), (1.1875 + 1.375) / 2, 1e-6);
  EXPECT_FALSE(r.counted[0][1].item<bool>());
  o.aggregation = "mean";
  EXPECT_THROW(ComputeTrackReward(ToyInputs(), o), std::exception);
}

// Reference + 4 targets on a 5x5 image, every target shifted by one pixel (t = (0.2,0,0) at
// depth 2, f = 10). Point A (1,1) passes in all 4 targets; point B (1,3) is in view in all 4
// but its target depth is wrong in targets 2-4; point C (4,2) leaves the image in all 4.
// Constant logits give rank 0 and identical descriptors ratio 0, so a visible frame earns 1.
TrackRewardInputs TrackTermInputs() {
  TrackRewardInputs in;
  in.coords = Uv({1, 1, 1, 3, 4, 2});
  auto depths = torch::full({1, 5, 5, 5}, 2.f);
  for (int t = 2; t <= 4; ++t) depths[0][t][3][2] = 3.f;
  in.depths = depths;
  auto K = torch::tensor({10.f, 0.f, 2.f, 0.f, 10.f, 2.f, 0.f, 0.f, 1.f}).view({1, 1, 3, 3});
  in.intrinsics = K.expand({1, 5, 3, 3}).contiguous();
  auto T = torch::eye(4).view({1, 1, 4, 4}).repeat({1, 4, 1, 1});
  T.select(3, 3).select(2, 0).fill_(0.2f);
  in.target_from_ref = T;
  auto desc = torch::zeros({1, 5, 2, 5, 5});
  desc.select(2, 0).fill_(1.f);
  in.desc_maps = desc;
  in.logits = torch::zeros({1, 5, 1, 5, 5});
  return in;
}

TEST(Rewards, ReferenceAggregationPenalisesAPointThatStopsMatching) {
  RewardOptions o;
  o.rank_patch = 2;
  const auto r = ComputeTrackReward(TrackTermInputs(), o);
  ASSERT_TRUE(r.in_bounds.select(2, 1).all().item<bool>());
  ASSERT_FALSE(r.in_bounds.select(2, 2).any().item<bool>());
  EXPECT_EQ(r.visible.select(2, 1).sum().item<int64_t>(), 1);
  EXPECT_NEAR(r.per_point[0][0].item<double>(), 1.0, 1e-6);
  // In view in 4 frames, passing in 1: a quarter of A's reward.
  EXPECT_NEAR(r.per_point[0][1].item<double>(), 0.25, 1e-6);
  // Never in view: left out of R(A).
  EXPECT_FALSE(r.counted[0][2].item<bool>());
  EXPECT_NEAR(r.total.item<double>(), (1.0 + 0.25) / 2, 1e-6);
  // The paper's formula cannot tell B from A.
  o.aggregation = "paper";
  const auto p = ComputeTrackReward(TrackTermInputs(), o);
  EXPECT_NEAR(p.per_point[0][1].item<double>(), 1.0, 1e-6);
  EXPECT_NEAR(p.total.item<double>(), 1.0, 1e-6);
}

TEST(Rewards, ParityModeKeepsPointsWithoutReferenceDepth) {
  RewardOptions o;
  o.rank_patch = 5;  // parity mode needs the image to be a multiple of the patch
  o.parity = true;
  auto in = ToyInputs();
  // The hole point (0,0) unprojects to the camera centre; under the identity pose of target 2
  // K*0 = 0 divided by the clamped z = 1e-6 puts it at pixel (0,0): in bounds; it passes the
  // depth check by default and counts as visible. The default mode drops it.
  const auto r = ComputeTrackReward(in, o);
  EXPECT_FALSE(r.ref_depth_valid[0][3].item<bool>());
  EXPECT_NEAR(r.z[0][1][3].item<double>(), 1e-6, 1e-9);
  EXPECT_NEAR(r.uv[0][1][3][0].item<double>(), 0.0, 1e-5);
  EXPECT_TRUE(r.depth_ok[0][1][3].item<bool>());
  EXPECT_TRUE(r.visible[0][1][3].item<bool>());
  o.parity = false;
  EXPECT_FALSE(ComputeTrackReward(in, o).visible[0][1][3].item<bool>());
}

TEST(Rewards, MatchRewardUsesTheFirstTargetOnly) {
  RewardOptions o;
  o.rank_patch = 2;
  const auto r = ComputeMatchReward(ToyInputs(), o);
  ASSERT_EQ(r.frame_reward.size(1), 1);
  EXPECT_NEAR(r.per_point[0][0].item<double>(), 1.0, 1e-6);
  // In view in target 1: point 0 (matches), point 1 (fails depth), point 3 (no depth).
  EXPECT_NEAR(r.total.item<double>(), 1.0 / 3, 1e-6);
  o.aggregation = "paper";
  EXPECT_NEAR(ComputeMatchReward(ToyInputs(), o).total.item<double>(), 1.0, 1e-6);
}

TEST(Rewards, RedetectScoreByHand) {
  // Three peaks on a map that falls away from the top-left corner (no plateaus): 5 at (1,1),
  // 4 at (6,2), 3 at (2,6).
  auto logits = -0.01f * torch::arange(64, torch::kFloat).view({1, 1, 8, 8});
  logits[0][0][1][1] = 5.f, logits[0][0][2][6] = 4.f, logits[0][0][6][2] = 3.f;
  const auto uv = Uv({1, 1, 2.5f, 1, 2, 6, 6, 4.5f});
  torch::Tensor d;
  const auto two = RedetectScore(logits, uv, 3.0, 2, &d);
  EXPECT_NEAR(two[0][0].item<double>(), 1.0, 1e-6);  // on the strongest peak
  EXPECT_NEAR(two[0][1].item<double>(), 0.5, 1e-6);  // 1.5 px from it
  // (2,6) is the third peak: with two kept it is 5.1 px from (1,1), beyond the radius.
  EXPECT_NEAR(d[0][2].item<double>(), std::sqrt(26.0), 1e-5);
  EXPECT_EQ(two[0][2].item<double>(), 0.0);
  EXPECT_NEAR(two[0][3].item<double>(), 1.0 - 2.5 / 3.0, 1e-6);  // 2.5 px below (6,2)
  const auto three = RedetectScore(logits, uv, 3.0, 3);
  EXPECT_NEAR(three[0][2].item<double>(), 1.0, 1e-6);
  // More maxima asked for than the map has: the missing ones are not points.
  auto flat = torch::full({1, 1, 8, 8}, -1.f);
  flat[0][0][4][4] = 1.f;
  const auto one = RedetectScore(flat, Uv({4, 4, 0, 0}), 3.0, 64);
  EXPECT_NEAR(one[0][0].item<double>(), 1.0, 1e-6);
  EXPECT_GE(one[0][1].item<double>(), 0.0);
}

TEST(Rewards, RedetectRankTermRewardsOnlyTheRepeatedPeak) {
  // TrackTermInputs with one detector peak per target, at A's projection (2,1): A is
  // re-detected in all 4 targets, B's projection (2,3) is 2 px away (score 0 at radius 2).
  auto in = TrackTermInputs();
  in.logits = -0.01f * torch::arange(25, torch::kFloat).view({1, 1, 1, 5, 5}).repeat({1, 5, 1, 1, 1});
  in.logits.select(1, 0).fill_(0.f);
  for (int t = 1; t <= 4; ++t) in.logits[0][t][0][1][2] = 5.f;
  RewardOptions o;
  o.redetect_radius = 2.0;
  o.redetect_topk = 1;
  const auto r = ComputeTrackReward(in, o);
  // A: rank 1 + distinctiveness 1 in each of 4 frames; B: 0 + 1 in the one visible frame.
  EXPECT_NEAR(r.per_point[0][0].item<double>(), 2.0, 1e-6);
  EXPECT_NEAR(r.per_point[0][1].item<double>(), 0.25, 1e-6);
  EXPECT_NEAR(r.mean_rank_part.item<double>(), 4.0 / 5.0, 1e-6);
  // The reference's patch rank (2 px patches) gives A less and B something at the same spot.
  o.redetect_radius = 0;
  o.redetect_topk = 0;
  o.rank_patch = 2;
  const auto p = ComputeTrackReward(in, o);
  EXPECT_LT(p.per_point[0][0].item<double>(), 2.0 - 0.1);
  // No parity variant of the new term.
  o.parity = true;
  o.redetect_radius = 2.0;
  EXPECT_THROW(ComputeTrackReward(in, o), std::exception);
}

TEST(Rewards, RankPatchScalesWithResolution) {
  RewardOptions o;
  EXPECT_EQ(o.RankPatch(480), 60);
  EXPECT_EQ(o.RankPatch(240), 30);
  o.rank_patch = 64;
  EXPECT_EQ(o.RankPatch(192), 64);
}

}  // namespace
}  // namespace traqpoint
