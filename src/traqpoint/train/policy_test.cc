// Tests of the stage-2 policy pieces against hand-computed values.
#include "traqpoint/train/policy.h"

#include <gtest/gtest.h>

#include <cmath>

namespace traqpoint {
namespace {

TEST(Policy, LogPolicyNormalisesEachImage) {
  const auto logits = torch::randn({2, 1, 4, 6});
  const auto lp = LogPolicy(logits);
  const auto sums = lp.exp().sum({1, 2, 3});
  EXPECT_NEAR(sums[0].item<double>(), 1.0, 1e-5);
  EXPECT_NEAR(sums[1].item<double>(), 1.0, 1e-5);
  // Differences of log-probs equal differences of logits inside one image.
  EXPECT_NEAR((lp[0][0][1][2] - lp[0][0][3][5]).item<double>(),
              (logits[0][0][1][2] - logits[0][0][3][5]).item<double>(), 1e-5);
}

TEST(Policy, HybridSamplerDrawsOnePointPerCellAndReadsGlobalLogProbs) {
  const auto logits = torch::randn({2, 1, 8, 12}).set_requires_grad(true);
  HybridSamplerOptions o;
  o.grid_cell = 4;
  o.num_global = 5;
  auto gen = at::detail::createCPUGenerator(7);
  const auto s = HybridSample(logits, o, gen);
  ASSERT_EQ(s.num_grid, 6);
  ASSERT_EQ(s.coords.size(1), 11);
  const auto c = s.coords.to(torch::kLong);
  for (int b = 0; b < 2; ++b) {
    for (int k = 0; k < 6; ++k) {
      const int64_t x = c[b][k][0].item<int64_t>(), y = c[b][k][1].item<int64_t>();
      EXPECT_EQ((y / 4) * 3 + x / 4, k) << "grid sample " << k << " outside its cell";
    }
  }
  const auto lp = LogPolicy(logits.detach());
  for (int b = 0; b < 2; ++b) {
    for (int k = 0; k < 11; ++k) {
      EXPECT_FLOAT_EQ(s.log_probs[b][k].item<float>(),
                      lp[b][0][c[b][k][1].item<int64_t>()][c[b][k][0].item<int64_t>()]
                          .item<float>());
    }
  }
  EXPECT_TRUE(s.log_probs.requires_grad());
}

TEST(Policy, LocalGridLogProbsAreThoseOfTheCellDraw) {
  torch::manual_seed(4);
  const auto logits = torch::randn({2, 1, 8, 12}).set_requires_grad(true);
  HybridSamplerOptions o;
  o.grid_cell = 4;
  o.num_global = 5;
  o.local_grid_logp = true;
  const auto s = HybridSample(logits, o, at::detail::createCPUGenerator(7));
  o.local_grid_logp = false;
  const auto global = HybridSample(logits, o, at::detail::createCPUGenerator(7));
  ASSERT_TRUE(torch::equal(s.coords, global.coords));  // the draw itself is unchanged
  const auto c = s.coords.to(torch::kLong);
  const auto l = logits.detach();
  for (int b = 0; b < 2; ++b) {
    for (int k = 0; k < 11; ++k) {
      const int64_t x = c[b][k][0].item<int64_t>(), y = c[b][k][1].item<int64_t>();
      if (k < 6) {
        const auto cell = l[b][0].slice(0, y / 4 * 4, y / 4 * 4 + 4).slice(1, x / 4 * 4,
                                                                            x / 4 * 4 + 4);
        const double expect = l[b][0][y][x].item<double>() - cell.exp().sum().log().item<double>();
        EXPECT_NEAR(s.log_probs[b][k].item<double>(), expect, 1e-5) << b << "," << k;
      } else {
        EXPECT_FLOAT_EQ(s.log_probs[b][k].item<float>(), global.log_probs[b][k].item<float>());
      }
    }
  }
  // A grid sample's gradient stays in its cell: d/dlogits of the first sample of image 0.
  s.log_probs[0][0].backward();
  const auto g = logits.grad()[0][0];
  EXPECT_GT(g.slice(0, 0, 4).slice(1, 0, 4).abs().sum().item<double>(), 0.0);
  EXPECT_EQ(g.slice(0, 4, 8).abs().sum().item<double>(), 0.0);
  EXPECT_EQ(g.slice(1, 4, 12).abs().sum().item<double>(), 0.0);
}

TEST(Policy, GlobalGridLogProbsPullEveryCellToEqualMassUnderAConstantReward) {
  // The paper's estimator reads a grid sample's log-probability from the global softmax, but
  // draws it from its cell's softmax. With a constant reward R (no baseline) the gradient of
  // R * sum log p over a cell is then R * (1 - N_grid * P(cell)) for every draw: a textured
  // cell holding more than 1/N_grid of the mass is pushed down and a flat one (sky) up, until
  // all cells hold equal mass. This is the flat map. With the cell's log-softmax the cell sums
  // are 0 (the score function of the distribution actually sampled), and a baseline that
  // removes the constant part of R removes the pull as well.
  const auto logits = torch::zeros({1, 1, 8, 16});
  logits.slice(3, 0, 8).fill_(2.0);  // left cell: 64 e^2 / (64 e^2 + 64) = 0.881 of the mass
  const double p_left = std::exp(2.0) / (std::exp(2.0) + 1.0);
  HybridSamplerOptions o;
  o.grid_cell = 8;
  o.num_global = 0;
  for (bool local : {false, true}) {
    o.local_grid_logp = local;
    for (int draw = 0; draw < 3; ++draw) {
      const auto l = logits.clone().set_requires_grad(true);
      const auto s = HybridSample(l, o, at::detail::createCPUGenerator(11 + draw));
      ReinforceLoss(torch::ones({1}), s.log_probs).backward();  // -R sum log p, R = 1
      const auto g = l.grad()[0][0];
      const double left = g.slice(1, 0, 8).sum().item<double>();
      const double right = g.slice(1, 8, 16).sum().item<double>();
      // Descent moves mass from the left cell to the right one (global), or not at all.
      EXPECT_NEAR(left, local ? 0.0 : 2 * p_left - 1, 1e-5) << "draw " << draw;
      EXPECT_NEAR(right, local ? 0.0 : 1 - 2 * p_left, 1e-5) << "draw " << draw;
    }
  }
}

TEST(Policy, HybridSamplerPicksThePeakOfEachCell) {
  auto logits = torch::zeros({1, 1, 4, 4});
  logits[0][0][1][0] = 60;  // cell 0
  logits[0][0][0][3] = 60;  // cell 1
  logits[0][0][3][1] = 60;  // cell 2
  logits[0][0][2][2] = 60;  // cell 3
  HybridSamplerOptions o;
  o.grid_cell = 2;
  o.num_global = 0;
  const auto s = HybridSample(logits, o);
  const auto expected = torch::tensor({0.f, 1.f, 3.f, 0.f, 1.f, 3.f, 2.f, 2.f}).view({1, 4, 2});
  EXPECT_TRUE(torch::equal(s.coords, expected)) << s.coords;
}

TEST(Policy, GlobalSamplesFollowTheSoftmax) {
  // Fixed map of 8 pixels; 20000 draws; chi-square with 7 degrees of freedom.
  const auto logits = torch::tensor({0.f, 1.f, 2.f, -1.f, 0.5f, 1.5f, -0.5f, 0.f}).view({1, 1, 2, 4});
  HybridSamplerOptions o;
  o.grid_cell = 8;  // larger than the image: no grid samples
  o.num_global = 20000;
  auto gen = at::detail::createCPUGenerator(123);
  const auto s = HybridSample(logits, o, gen);
  ASSERT_EQ(s.num_grid, 0);
  const auto c = s.coords.to(torch::kLong);
  const auto flat = (c.select(2, 1) * 4 + c.select(2, 0)).view({-1});
  const auto counts = torch::bincount(flat, {}, 8).to(torch::kDouble);
  const auto expected = torch::softmax(logits.view({-1}).to(torch::kDouble), 0) * 20000.0;
  const double chi2 = ((counts - expected).pow(2) / expected).sum().item<double>();
  EXPECT_LT(chi2, 24.32) << "chi-square " << chi2 << " (p < 0.001 at 7 dof)";
}

TEST(Policy, SpatialEntropyByHand) {
  // 4x4 map on a 2x2 grid of 2x2 cells (unnormalised on purpose: cells are renormalised).
  const auto p = torch::tensor({1.f, 1.f, 3.f, 0.f,  //
                                1.f, 1.f, 0.f, 0.f,  //
                                2.f, 2.f, 2.f, 1.f,  //
                                0.f, 0.f, 1.f, 0.f})
                     .view({1, 1, 4, 4});
  // cells: uniform over 4 -> log 4; one-hot -> 0; two equal -> log 2; (.5,.25,.25,0) -> 1.5 log 2
  const double expected = (2 + 0 + 1 + 1.5) / 4.0 * std::log(2.0);
  EXPECT_NEAR(SpatialEntropy(p, 2).item<double>(), expected, 1e-6);
}

TEST(Policy, ReinforceLossByHand) {
  const auto reward = torch::tensor({0.5f, 1.f});
  const auto lp = torch::tensor({-1.f, -2.f, -3.f, -1.f}).view({2, 2});
  EXPECT_NEAR(ReinforceLoss(reward, lp).item<double>(), 2.75, 1e-6);
}

TEST(Policy, LeaveOneOutReinforceLossByHand) {
  // One sequence, three sets: R = [0.6, 0.4, 0.5]; baselines (mean of the others) [0.45,
  // 0.55, 0.5] -> advantages [0.15, -0.15, 0].
  const auto r = torch::tensor({0.6f, 0.4f, 0.5f}).view({1, 3});
  auto s = torch::tensor({-10.f, -20.f, -30.f}).view({1, 3}).requires_grad_(true);
  const auto loss = LeaveOneOutReinforceLoss(r, s);
  EXPECT_NEAR(loss.item<double>(), -(0.15 * -10 + -0.15 * -20) / 3, 1e-5);
  loss.backward();
  EXPECT_NEAR(s.grad()[0][0].item<double>(), -0.05, 1e-6);
  EXPECT_NEAR(s.grad()[0][1].item<double>(), 0.05, 1e-6);
  EXPECT_NEAR(s.grad()[0][2].item<double>(), 0.0, 1e-6);
  // What the sets of a sequence share (an easy and a hard sequence) gives no gradient; the
  // baseline-free set loss would push every sample of the easy one up.
  auto s2 = torch::tensor({-10.f, -20.f, -5.f, -7.f}).view({2, 2}).requires_grad_(true);
  const auto shared = torch::tensor({0.9f, 0.9f, 0.1f, 0.1f}).view({2, 2});
  LeaveOneOutReinforceLoss(shared, s2).backward();
  EXPECT_EQ(s2.grad().abs().sum().item<double>(), 0.0);
  EXPECT_NE(ReinforceLoss(shared.select(1, 0), s2.detach()).item<double>(), 0.0);
  EXPECT_THROW(LeaveOneOutReinforceLoss(r.narrow(1, 0, 1), s.detach().narrow(1, 0, 1)),
               std::exception);
  EXPECT_THROW(LeaveOneOutReinforceLoss(r, s.detach().view({3})), std::exception);
}

TEST(Policy, PointReinforceLossByHand) {
  // R = [[1, 0], [0.5, 0.5]], mean 0.5 -> advantages [[0.5, -0.5], [0, 0]].
  const auto r = torch::tensor({1.f, 0.f, 0.5f, 0.5f}).view({2, 2});
  const auto lp = torch::tensor({-1.f, -3.f, -2.f, -2.f}).view({2, 2});
  // -(0.5 * -1 + -0.5 * -3 + 0) / 2 = -(1) / 2
  EXPECT_NEAR(PointReinforceLoss(r, lp).item<double>(), -0.5, 1e-6);
  EXPECT_NEAR(PointReinforceLoss(r, lp, /*mean_over_points=*/true).item<double>(), -0.25, 1e-6);
  EXPECT_THROW(PointReinforceLoss(r.view({4}), lp), std::exception);
}

TEST(Policy, MaskedPointCreditUsesOnlyTheCreditedPoints) {
  // R = [[1, 0.5, 0]], only the first two credited: baseline 0.75 (not 0.5), advantages
  // [0.25, -0.25, 0]; the uncredited point gets no gradient however low its reward.
  const auto r = torch::tensor({1.f, 0.5f, 0.f}).view({1, 3});
  auto lp = torch::tensor({-1.f, -2.f, -4.f}).view({1, 3}).requires_grad_(true);
  const auto mask = torch::tensor({true, true, false}).view({1, 3});
  const auto loss = PointReinforceLoss(r, lp, true, mask);
  // -(0.25 * -1 + -0.25 * -2) / 3
  EXPECT_NEAR(loss.item<double>(), -0.25 / 3, 1e-6);
  loss.backward();
  EXPECT_NEAR(lp.grad()[0][0].item<double>(), -0.25 / 3, 1e-6);
  EXPECT_NEAR(lp.grad()[0][1].item<double>(), 0.25 / 3, 1e-6);
  EXPECT_EQ(lp.grad()[0][2].item<double>(), 0.0);
  // Nothing credited: no loss, no NaN.
  const auto none = PointReinforceLoss(r, lp.detach(), true, torch::zeros({1, 3}, torch::kBool));
  EXPECT_EQ(none.item<double>(), 0.0);
  EXPECT_THROW(PointReinforceLoss(r, lp, true, mask.view({3})), std::exception);
}

TEST(Policy, PolicyGradientMatchesFiniteDifferences) {
  torch::manual_seed(3);
  auto logits = torch::randn({2, 1, 4, 4}, torch::kDouble);
  const auto coords = torch::tensor({0., 0., 3., 1., 2., 2., 1., 3., 0., 3., 3., 3.},
                                    torch::kDouble)
                          .view({2, 3, 2});
  const auto reward = torch::tensor({0.3, 0.8}, torch::kDouble);
  auto loss_fn = [&](const torch::Tensor& l) {
    const auto lp = GatherAtPixels(LogPolicy(l), coords);
    const auto policy = LogPolicy(l).exp();
    return ReinforceLoss(reward, lp) - 0.01 * SpatialEntropy(policy, 2) +
           2.0 * WarmupLoss(l, torch::full_like(l, 0.3), false);
  };
  auto x = logits.clone().set_requires_grad(true);
  loss_fn(x).backward();
  const auto g = x.grad();
  const double eps = 1e-6;
  auto flat = logits.view({-1});
  for (int64_t i = 0; i < flat.numel(); ++i) {
    auto plus = logits.clone(), minus = logits.clone();
    plus.view({-1})[i] += eps;
    minus.view({-1})[i] -= eps;
    const double fd =
        (loss_fn(plus).item<double>() - loss_fn(minus).item<double>()) / (2 * eps);
    EXPECT_NEAR(g.view({-1})[i].item<double>(), fd, 1e-6) << "element " << i;
  }
}

TEST(Policy, FastWarmupTargetOfASinglePixel) {
  // One bright pixel on black: FAST fires there only; the target is the 13x13 sigma-2 Gaussian.
  auto img = torch::zeros({1, 3, 40, 40});
  img.select(2, 20).select(2, 17).fill_(1.0);  // (x=17, y=20)
  const auto t = FastWarmupTarget(img);
  ASSERT_EQ(t.sizes(), (std::vector<int64_t>{1, 1, 40, 40}));
  EXPECT_NEAR(t[0][0][20][17].item<double>(), 1.0, 1e-6);
  EXPECT_NEAR(t[0][0][20][19].item<double>(), std::exp(-4.0 / 8.0), 1e-5);
  EXPECT_NEAR(t[0][0][21][18].item<double>(), std::exp(-2.0 / 8.0), 1e-5);
  EXPECT_EQ(t[0][0][20][24].item<double>(), 0.0);  // outside the 13x13 window
  EXPECT_EQ(t.max().item<double>(), 1.0);
  // A flat image has no corner: all zeros (no division by zero).
  EXPECT_EQ(FastWarmupTarget(torch::full({1, 3, 16, 16}, 0.5)).abs().sum().item<double>(), 0.0);
  // --warmup-sigma 1: the same corner, a peak 4x narrower in area.
  const auto sharp = FastWarmupTarget(img, 20, 1.0);
  EXPECT_NEAR(sharp[0][0][20][17].item<double>(), 1.0, 1e-6);
  EXPECT_NEAR(sharp[0][0][20][19].item<double>(), std::exp(-4.0 / 2.0), 1e-5);
  EXPECT_NEAR(sharp[0][0][21][18].item<double>(), std::exp(-2.0 / 2.0), 1e-5);
  EXPECT_LT(sharp.sum().item<double>(), 0.3 * t.sum().item<double>());
}

TEST(Policy, CellWarmupLossByHand) {
  // One 8x8 cell (plus a 3-px strip the loss leaves out), zero logits: 65 equal classes.
  auto logits = torch::zeros({1, 1, 8, 11}, torch::requires_grad());
  auto corners = torch::zeros({1, 1, 8, 11});
  EXPECT_NEAR(CellWarmupLoss(logits, corners).item<double>(), std::log(65.0), 1e-6);
  corners[0][0][8 - 3][10] = 99.f;  // in the strip past the last whole cell: ignored
  EXPECT_NEAR(CellWarmupLoss(logits, corners).item<double>(), std::log(65.0), 1e-6);
  // Two corners in the cell: the class is the stronger one's pixel (x=5, y=2).
  corners[0][0][6][1] = 20.f;
  corners[0][0][2][5] = 40.f;
  torch::Tensor l = torch::zeros({1, 1, 8, 11});
  l[0][0][2][5] = 3.f;
  l[0][0][6][1] = 1.f;
  // -log softmax of the corner pixel over its 64 logits and the "no corner" logit 0.
  const double denom = std::exp(3.0) + std::exp(1.0) + 62 + 1;
  EXPECT_NEAR(CellWarmupLoss(l, corners).item<double>(), -std::log(std::exp(3.0) / denom),
              1e-6);
  // A cell without a corner asks for "no corner": -log(1 / (1 + sum exp(l))).
  EXPECT_NEAR(CellWarmupLoss(l, torch::zeros_like(l)).item<double>(), std::log(denom), 1e-6);
  // Two cells: the mean of the two cross-entropies; the gradient raises the corner's logit.
  auto two = torch::zeros({1, 1, 8, 16}, torch::requires_grad());
  auto c2 = torch::zeros({1, 1, 8, 16});
  c2[0][0][4][12] = 25.f;
  const auto loss = CellWarmupLoss(two, c2);
  EXPECT_NEAR(loss.item<double>(), std::log(65.0), 1e-6);
  loss.backward();
  EXPECT_LT(two.grad()[0][0][4][12].item<double>(), 0.0);
  EXPECT_GT(two.grad()[0][0][4][11].item<double>(), 0.0);
  EXPECT_GT(two.grad()[0][0][0][0].item<double>(), 0.0);  // the empty cell pushes its logits down
  // A lone strong peak: the softmax probability equals sigmoid(logit).
  auto peak = torch::full({1, 1, 8, 8}, -30.f);
  peak[0][0][3][3] = 2.f;
  auto c1 = torch::zeros({1, 1, 8, 8});
  c1[0][0][3][3] = 1.f;
  EXPECT_NEAR(std::exp(-CellWarmupLoss(peak, c1).item<double>()), 1 / (1 + std::exp(-2.0)),
              1e-6);
  EXPECT_THROW(CellWarmupLoss(torch::zeros({1, 1, 7, 16}), torch::zeros({1, 1, 7, 16})),
               std::exception);
  EXPECT_THROW(CellWarmupLoss(torch::zeros({1, 1, 8, 8}), torch::zeros({1, 1, 8, 9})),
               std::exception);
}

TEST(Policy, FastCornerMapHoldsTheResponseAndFeedsTheBlurredTarget) {
  auto img = torch::zeros({1, 3, 40, 40});
  img.select(2, 20).select(2, 17).fill_(1.0);
  const auto c = FastCornerMap(img);
  EXPECT_EQ((c > 0).sum().item<int64_t>(), 1);
  EXPECT_GE(c[0][0][20][17].item<double>(), 20.0);  // FAST's score: at least the threshold
  EXPECT_TRUE(torch::equal(BlurredCornerTarget(c), FastWarmupTarget(img)));
}

TEST(Policy, RepeatableCornersKeepWhatTheTargetsFindAgain) {
  // Two frames 40x30, depth 2 m, fx = fy = 100; the target camera sits 0.1 m to the left
  // (x_target = x_ref + 0.1), so a point moves 100 * 0.1 / 2 = 5 px to the right.
  const int64_t h = 30, w = 40;
  auto maps = torch::zeros({1, 2, 1, h, w});
  auto depths = torch::full({1, 2, h, w}, 2.f);
  const auto K = torch::tensor({100.f, 0.f, 20.f, 0.f, 100.f, 15.f, 0.f, 0.f, 1.f}).view({3, 3});
  const auto intr = K.expand({1, 2, 3, 3}).contiguous();
  auto T = torch::eye(4).view({1, 1, 4, 4}).clone();
  T[0][0][0][3] = 0.1f;
  auto ref = maps[0][0][0];
  auto tgt = maps[0][1][0];
  ref[10][5] = 30.f;  // A: re-detected 1 px off its projection (10, 10) -> kept
  tgt[11][10] = 25.f;
  ref[20][8] = 30.f;  // B: no target corner near (20, 13) -> dropped
  tgt[20][16] = 25.f;  //    (3 px off: outside radius 1)
  ref[5][37] = 30.f;  // C: projects to x = 42, off the image -> no evidence, kept
  ref[25][3] = 30.f;  // D: target depth 1 m there (an occluder) -> not in view, kept
  depths[0][1][25][8] = 1.f;
  ref[2][2] = 30.f;  // E: no reference depth -> cannot be projected, kept
  depths[0][0][2][2] = 0.f;
  double kept = 0;
  const auto out = RepeatableCorners(maps, depths, intr, T, 1, 0.2, &kept);
  ASSERT_EQ(out.sizes(), (std::vector<int64_t>{1, 1, h, w}));
  EXPECT_EQ(out[0][0][10][5].item<double>(), 30.0);
  EXPECT_EQ(out[0][0][20][8].item<double>(), 0.0);
  EXPECT_EQ(out[0][0][5][37].item<double>(), 30.0);
  EXPECT_EQ(out[0][0][25][3].item<double>(), 30.0);
  EXPECT_EQ(out[0][0][2][2].item<double>(), 30.0);
  EXPECT_EQ((out > 0).sum().item<int64_t>(), 4);
  EXPECT_NEAR(kept, 4.0 / 5.0, 1e-12);
  // Radius 3 finds B's neighbour too.
  EXPECT_EQ(RepeatableCorners(maps, depths, intr, T, 3)[0][0][20][8].item<double>(), 30.0);
  // With a third frame that misses A while A is in view, A goes: every in-view target counts.
  auto maps3 = torch::cat({maps, torch::zeros({1, 1, 1, h, w})}, 1);
  auto T3 = torch::cat({T, torch::eye(4).view({1, 1, 4, 4})}, 1);
  const auto out3 = RepeatableCorners(maps3, torch::cat({depths, depths.slice(1, 0, 1)}, 1),
                                      K.expand({1, 3, 3, 3}).contiguous(), T3, 1);
  EXPECT_EQ(out3[0][0][10][5].item<double>(), 0.0);
  EXPECT_THROW(RepeatableCorners(maps.slice(1, 0, 1), depths.slice(1, 0, 1),
                                 intr.slice(1, 0, 1), T.slice(1, 0, 0), 1),
               std::exception);
}

TEST(Policy, CrossViewCellLossByHand) {
  // 16x28 frames: 2 x 3 whole 8x8 blocks (columns 24-27 are past the last block). Depth 2 m,
  // fx = fy = 100; the target camera sits 0.16 m to the left, so a reference pixel lands
  // 100 * 0.16 / 2 = 8 px to the right: block columns 0 and 1 land inside the target, column 2
  // (x 16-23 -> 24-31) leaves it, so 4 of the 6 blocks are seen.
  const int64_t h = 16, w = 28;
  const double a = 4.0;  // a peak's logit; every other pixel has 0, as the "no corner" class
  auto depths = torch::full({1, 2, h, w}, 2.f);
  const auto K = torch::tensor({100.f, 0.f, 14.f, 0.f, 100.f, 8.f, 0.f, 0.f, 1.f}).view({3, 3});
  auto T = torch::eye(4).view({1, 1, 4, 4}).clone();
  T[0][0][0][3] = 0.16f;
  auto ref = torch::zeros({1, 1, h, w});
  auto tgt = torch::zeros({1, 1, 1, h, w});
  ref[0][0][3][2] = a;  // block (0,0): the target fires where it lands, (3, 10)
  tgt[0][0][0][3][10] = a;
  ref[0][0][10][12] = a;  // block (1,1): the target fires 1 px right of its landing (10, 20)
  tgt[0][0][0][10][21] = a;
  ref.set_requires_grad(true);
  double seen = 0;
  const auto loss = CrossViewCellLoss(ref, tgt, depths, K.expand({1, 2, 3, 3}).contiguous(), T,
                                      0.2, 8, &seen);
  EXPECT_NEAR(seen, 4.0 / 6.0, 1e-12);
  // Only block (1,1) differs: its two distributions swap the peak's and one plain pixel's
  // probabilities, e^a / Z and 1 / Z with Z = e^a + 64, so KL = a (e^a - 1) / Z; mean over 4.
  const double z = std::exp(a) + 64;
  const double kl = a * (std::exp(a) - 1) / z;
  EXPECT_NEAR(loss.item<double>(), kl / 4, 1e-4 * kl);
  loss.backward();
  const auto g = ref.grad()[0][0];
  // Descent lowers the logit where only the reference fires and raises it where the target does.
  EXPECT_GT(g[10][12].item<double>(), 0);
  EXPECT_LT(g[10][13].item<double>(), 0);
  EXPECT_EQ(g.slice(1, 16).abs().sum().item<double>(), 0.0);  // unseen blocks: no gradient
  EXPECT_LT(g.slice(0, 0, 8).slice(1, 0, 8).abs().max().item<double>(), 1e-6);  // agreed
  {
    torch::NoGradGuard no_grad;
    // An occluder (target depth 1 m) where (10, 12) lands: block (1,1) is no longer seen.
    auto occluded = depths.clone();
    occluded[0][1][10][20] = 1.f;
    double seen_occ = 0;
    EXPECT_NEAR(CrossViewCellLoss(ref, tgt, occluded, K.expand({1, 2, 3, 3}).contiguous(), T,
                                  0.2, 8, &seen_occ)
                    .item<double>(),
                0.0, 1e-6);
    EXPECT_NEAR(seen_occ, 3.0 / 6.0, 1e-12);
    // A second target identical to the first leaves the mean unchanged ...
    const auto K3 = K.expand({1, 3, 3, 3}).contiguous();
    const auto d3 = torch::cat({depths, depths.slice(1, 1)}, 1);
    EXPECT_NEAR(CrossViewCellLoss(ref, torch::cat({tgt, tgt}, 1), d3, K3, torch::cat({T, T}, 1))
                    .item<double>(),
                kl / 4, 1e-4 * kl);
    // ... and one under the identity pose that shows the reference's own map sees all 6 blocks
    // and agrees with it: in block (1,1) q = (q_target + p) / 2 gives both pixels
    // (e^a + 1) / (2 Z), so KL = q (2 log((e^a + 1) / 2) - a); the other blocks add 0.
    double seen_all = 0;
    const auto both = CrossViewCellLoss(ref, torch::cat({tgt, ref.detach().unsqueeze(1)}, 1), d3,
                                        K3, torch::cat({T, torch::eye(4).view({1, 1, 4, 4})}, 1),
                                        0.2, 8, &seen_all);
    EXPECT_NEAR(seen_all, 1.0, 1e-12);
    const double q = (std::exp(a) + 1) / (2 * z);
    const double kl_mix = q * (2 * std::log((std::exp(a) + 1) / 2) - a);
    EXPECT_NEAR(both.item<double>(), kl_mix / 6, 1e-4 * kl_mix);
    // No depth in the reference: nothing is seen and the loss is 0.
    double seen_none = 1;
    EXPECT_EQ(CrossViewCellLoss(ref, tgt, torch::cat({torch::zeros({1, 1, h, w}),
                                                      depths.slice(1, 1)}, 1),
                                K.expand({1, 2, 3, 3}).contiguous(), T, 0.2, 8, &seen_none)
                  .item<double>(),
              0.0);
    EXPECT_EQ(seen_none, 0.0);
  }
  EXPECT_THROW(CrossViewCellLoss(ref, tgt.squeeze(1), depths, K.expand({1, 2, 3, 3}), T),
               std::exception);
  EXPECT_THROW(CrossViewCellLoss(ref, tgt, depths.slice(1, 0, 1), K.expand({1, 2, 3, 3}), T),
               std::exception);
}

TEST(Policy, WarmupLossByHand) {
  const auto logits = torch::zeros({1, 1, 2, 2});
  EXPECT_NEAR(WarmupLoss(logits, torch::zeros({1, 1, 2, 2}), false).item<double>(), 0.25, 1e-7);
  EXPECT_NEAR(WarmupLoss(logits, torch::ones({1, 1, 2, 2}), true).item<double>(), std::log(2.0),
              1e-6);
}

TEST(Policy, ScheduleByHand) {
  auto w = Stage2WeightsAt(0, 100);
  EXPECT_DOUBLE_EQ(w.rl, 0.1);
  EXPECT_DOUBLE_EQ(w.warmup, 10.0);
  EXPECT_DOUBLE_EQ(w.entropy, 0.015);
  w = Stage2WeightsAt(5, 100);
  EXPECT_NEAR(w.rl, 0.55, 1e-12);
  EXPECT_NEAR(w.warmup, 5.0, 1e-12);
  w = Stage2WeightsAt(10, 100);
  EXPECT_DOUBLE_EQ(w.rl, 1.0);
  EXPECT_DOUBLE_EQ(w.warmup, 0.0);
  EXPECT_NEAR(Stage2WeightsAt(50, 100).entropy, 0.010, 1e-12);
  EXPECT_NEAR(Stage2WeightsAt(100, 100).entropy, 0.005, 1e-12);
}

TEST(Policy, WarmupFloorHoldsTheWarmupWeightAfterTheWarmup) {
  Stage2ScheduleOptions o;
  o.warmup_floor = 0.5;
  EXPECT_DOUBLE_EQ(Stage2WeightsAt(0, 100, o).warmup, 10.0);
  EXPECT_NEAR(Stage2WeightsAt(5, 100, o).warmup, 5.0, 1e-12);
  EXPECT_NEAR(Stage2WeightsAt(9, 100, o).warmup, 1.0, 1e-12);
  EXPECT_DOUBLE_EQ(Stage2WeightsAt(10, 100, o).warmup, 0.5);
  EXPECT_DOUBLE_EQ(Stage2WeightsAt(99, 100, o).warmup, 0.5);
  EXPECT_DOUBLE_EQ(Stage2WeightsAt(99, 100, o).rl, 1.0);  // the RL ramp is unchanged
  o.warmup_floor = -1;
  EXPECT_THROW(Stage2WeightsAt(50, 100, o), std::exception);
}

TEST(Policy, PretrainStepsRunTheWarmupAloneThenTheScheduleOnTheRest) {
  Stage2ScheduleOptions o;
  o.pretrain_steps = 20;
  for (int64_t t : {0, 19}) {
    const auto w = Stage2WeightsAt(t, 120, o);
    EXPECT_DOUBLE_EQ(w.rl, 0.0);
    EXPECT_DOUBLE_EQ(w.entropy, 0.0);
    EXPECT_DOUBLE_EQ(w.warmup, 10.0);
  }
  // Then the paper's schedule over the remaining 100 steps: step 25 is its step 5.
  EXPECT_NEAR(Stage2WeightsAt(25, 120, o).rl, 0.55, 1e-12);
  EXPECT_NEAR(Stage2WeightsAt(25, 120, o).warmup, 5.0, 1e-12);
  EXPECT_DOUBLE_EQ(Stage2WeightsAt(20, 120, o).entropy, 0.015);
  EXPECT_NEAR(Stage2WeightsAt(70, 120, o).entropy, 0.010, 1e-12);
  EXPECT_DOUBLE_EQ(Stage2WeightsAt(30, 120, o).warmup, 0.0);
  EXPECT_EQ(Stage2WarmupEnd(120, o), 30);
  EXPECT_EQ(Stage2WarmupEnd(100), 10);
  o.pretrain_steps = -1;
  EXPECT_THROW(Stage2WeightsAt(0, 100, o), std::exception);
}

}  // namespace
}  // namespace traqpoint
