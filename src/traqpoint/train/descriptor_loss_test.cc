// Tests of the stage-1 losses and correspondences against hand-computed values.
#include "traqpoint/train/descriptor_loss.h"

#include <gtest/gtest.h>

#include <cmath>

namespace traqpoint {
namespace {

TEST(DescriptorLoss, DualSoftmaxByHand) {
  const auto d = torch::eye(2);
  const auto P = DualSoftmax(d, d, 20.0);
  const double s = std::exp(20.0) / (std::exp(20.0) + 1.0);
  EXPECT_NEAR(P[0][0].item<double>(), s * s, 1e-6);
  EXPECT_NEAR(P[0][1].item<double>(), std::pow(1.0 / (std::exp(20.0) + 1.0), 2), 1e-12);
}

TEST(DescriptorLoss, DiagonalInLogSpaceEqualsTheFullProductWithTheSameGradients) {
  torch::manual_seed(3);
  const auto base0 = torch::nn::functional::normalize(
      torch::randn({300, 32}, torch::kDouble), torch::nn::functional::NormalizeFuncOptions().dim(1));
  const auto base1 = torch::nn::functional::normalize(
      base0 + 0.3 * torch::randn({300, 32}, torch::kDouble),
      torch::nn::functional::NormalizeFuncOptions().dim(1));
  // Values and focal-loss gradients of both paths on the same inputs; returns |grad d0|max.
  auto same_as_full_product = [](const torch::Tensor& d0, const torch::Tensor& d1, double t) {
    auto a0 = d0.clone().requires_grad_(true), a1 = d1.clone().requires_grad_(true);
    auto b0 = d0.clone().requires_grad_(true), b1 = d1.clone().requires_grad_(true);
    const auto full = DualSoftmax(a0, a1, t).diagonal();
    const auto diag = DualSoftmaxDiagonal(b0, b1, t);
    EXPECT_LT((full - diag).abs().max().item<double>(), 1e-12);
    FocalPositiveLoss(full, 0.25, 2).backward();
    FocalPositiveLoss(diag, 0.25, 2).backward();
    EXPECT_LT((a0.grad() - b0.grad()).abs().max().item<double>(), 1e-12);
    EXPECT_LT((a1.grad() - b1.grad()).abs().max().item<double>(), 1e-12);
    return a0.grad().abs().max().item<double>();
  };
  EXPECT_GT(same_as_full_product(base0, base1, 20.0), 1e-6);  // the loss does reach d0
  // Rows that are not unit vectors take the generic graph: same values and gradients too.
  same_as_full_product(2.0 * base0, base1, 5.0);
}

TEST(DescriptorLoss, FusedDiagonalInFloatMatchesTheFullProduct) {
  // The training case: float32, unit rows, temperature 20, M = 2048 like --max-matches.
  torch::manual_seed(5);
  namespace F = torch::nn::functional;
  const auto n = F::NormalizeFuncOptions().dim(1);
  const auto base0 = F::normalize(torch::randn({2048, 64}), n);
  const auto base1 = F::normalize(base0 + 0.5 * torch::randn({2048, 64}), n);
  auto a0 = base0.clone().requires_grad_(true), a1 = base1.clone().requires_grad_(true);
  auto b0 = base0.clone().requires_grad_(true), b1 = base1.clone().requires_grad_(true);
  const auto la = FocalPositiveLoss(DualSoftmax(a0, a1, 20.0).diagonal(), 0.25, 2);
  const auto lb = FocalPositiveLoss(DualSoftmaxDiagonal(b0, b1, 20.0), 0.25, 2);
  EXPECT_NEAR(la.item<double>(), lb.item<double>(), 1e-5 * std::abs(la.item<double>()));
  la.backward();
  lb.backward();
  const double scale = a0.grad().abs().max().item<double>();
  EXPECT_LT((a0.grad() - b0.grad()).abs().max().item<double>(), 1e-4 * scale);
  EXPECT_LT((a1.grad() - b1.grad()).abs().max().item<double>(), 1e-4 * scale);
}

TEST(DescriptorLoss, FocalTermsByHand) {
  const double l = -std::log(0.5);
  EXPECT_NEAR(FocalPositiveLoss(torch::tensor({0.5f}), 0.25, 2).item<double>(), 0.25 * 0.25 * l,
              1e-7);
  const auto prob = torch::tensor({0.5f, 0.5f});
  const auto target = torch::tensor({1.f, 0.f});
  EXPECT_NEAR(FocalBce(prob, target, 0.25, 2).item<double>(),
              (0.25 * 0.25 * l + 0.75 * 0.25 * l) / 2, 1e-7);
}

TEST(DescriptorLoss, CorrespondencesOfAShiftedCamera) {
  const auto depth = torch::full({16, 16}, 2.f);
  const auto K = torch::tensor({10.f, 0.f, 8.f, 0.f, 10.f, 8.f, 0.f, 0.f, 1.f}).view({3, 3});
  CoarseCorrespondenceOptions o;
  auto c = CoarseCorrespondences(depth, depth, K, K, torch::eye(4), o);
  ASSERT_EQ(c.cells0.size(0), 16);
  EXPECT_TRUE(torch::equal(c.cells0, c.cells1));
  // t_x = 0.8 at depth 2 moves every point by 10 * 0.8 / 2 = 4 px = one cell to the right.
  auto T = torch::eye(4);
  T[0][3] = 0.8f;
  c = CoarseCorrespondences(depth, depth, K, K, T, o);
  ASSERT_EQ(c.cells0.size(0), 12);  // the last column leaves the image
  EXPECT_TRUE(torch::equal(c.cells1.select(1, 0), c.cells0.select(1, 0) + 1));
  EXPECT_TRUE(torch::equal(c.cells1.select(1, 1), c.cells0.select(1, 1)));
  // A hole in the second depth map removes the matches into it.
  auto depth1 = depth.clone();
  depth1.slice(0, 0, 4).slice(1, 4, 8).fill_(0.f);  // cell (1,0) of image 1
  c = CoarseCorrespondences(depth, depth1, K, K, T, o);
  EXPECT_EQ(c.cells0.size(0), 11);
  o.max_matches = 5;
  auto gen = at::detail::createCPUGenerator(1);
  EXPECT_EQ(CoarseCorrespondences(depth, depth1, K, K, T, o, gen).cells0.size(0), 5);
}

TEST(DescriptorLoss, PairLossPartsAndGradient) {
  torch::manual_seed(0);
  auto desc0 = torch::randn({8, 4, 4}).set_requires_grad(true);
  auto desc1 = torch::randn({8, 4, 4});
  const auto match0 = torch::full({1, 4, 4}, 0.5f), match1 = torch::full({1, 4, 4}, 0.5f);
  Correspondences corr;
  corr.cells0 = torch::tensor({0L, 0L, 1L, 2L, 3L, 3L}).view({3, 2});
  corr.cells1 = corr.cells0.clone();
  DescriptorLossOptions o;
  const auto parts = DescriptorPairLoss(desc0, desc1, match0, match1, corr, o);
  EXPECT_NEAR(parts.total.item<double>(),
              5 * parts.dual_softmax.item<double>() + parts.matchability.item<double>(), 1e-6);
  // Matchability 0.5 everywhere: 3 positives and 13 negatives per map.
  const double l = -std::log(0.5);
  EXPECT_NEAR(parts.matchability.item<double>(),
              (3 * 0.25 * 0.25 * l + 13 * 0.75 * 0.25 * l) / 16, 1e-6);
  parts.total.backward();
  EXPECT_GT(desc0.grad().abs().sum().item<double>(), 0.0);
  // Identical descriptors at the matches give a much smaller dual-softmax term.
  const auto same = DescriptorPairLoss(desc1, desc1, match0, match1, corr, o);
  EXPECT_LT(same.dual_softmax.item<double>(), parts.dual_softmax.item<double>());
}

}  // namespace
}  // namespace traqpoint
