// Tests of the stage-1 losses and correspondences against hand-computed values.
#include "traqpoint/train/descriptor_loss.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <array>
#include <cmath>
#include <set>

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

// The set of (cell0, cell1) rows of a correspondence list.
std::set<std::array<int64_t, 4>> MatchSet(const Correspondences& c) {
  std::set<std::array<int64_t, 4>> s;
  for (int64_t i = 0; i < c.cells0.size(0); ++i) {
    s.insert({c.cells0[i][0].item<int64_t>(), c.cells0[i][1].item<int64_t>(),
              c.cells1[i][0].item<int64_t>(), c.cells1[i][1].item<int64_t>()});
  }
  return s;
}

// A plane z = Z seen by camera 0 and by camera 1 = [R | t] with R about the optical axis and t
// parallel to the plane: depth is Z in both, and H = K (R + t e3^T / Z) K^-1 is the same map.
std::array<double, 9> PlaneHomography(double angle, double tx, double ty, double Z,
                                      const Eigen::Matrix3d& K, torch::Tensor* T) {
  Eigen::Matrix3d R = Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  Eigen::Matrix3d M = R;
  M(0, 2) += tx / Z;
  M(1, 2) += ty / Z;
  const Eigen::Matrix3d H = K * M * K.inverse();
  *T = torch::eye(4, torch::kDouble);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) (*T)[r][c] = R(r, c);
  (*T)[0][3] = tx;
  (*T)[1][3] = ty;
  std::array<double, 9> h;
  for (int i = 0; i < 9; ++i) h[i] = H(i / 3, i % 3);
  return h;
}

TEST(DescriptorLoss, HomographyCorrespondencesAgreeWithDepthOnAPlane) {
  const int H = 96, W = 128;
  Eigen::Matrix3d K;
  K << 100, 0, 63.5, 0, 100, 47.5, 0, 0, 1;
  torch::Tensor Kt = torch::empty({3, 3}, torch::kDouble);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) Kt[r][c] = K(r, c);
  const auto depth = torch::full({H, W}, 2.0, torch::kDouble);
  CoarseCorrespondenceOptions o;
  torch::Tensor T;
  // Identity: every cell matches itself.
  auto id = HomographyCorrespondences({1, 0, 0, 0, 1, 0, 0, 0, 1}, H, W, o);
  ASSERT_EQ(id.cells0.size(0), (H / 4) * (W / 4));
  EXPECT_TRUE(torch::equal(id.cells0, id.cells1));
  // Two cells right and one down (8 px, 4 px at f 100, Z 2): the same list as from depth.
  auto h = PlaneHomography(0.0, 0.16, 0.08, 2.0, K, &T);
  const auto by_h = HomographyCorrespondences(h, H, W, o);
  const auto by_depth = CoarseCorrespondences(depth, depth, Kt, Kt, T, o);
  EXPECT_EQ(by_h.cells0.size(0), (H / 4 - 1) * (W / 4 - 2));
  EXPECT_EQ(MatchSet(by_h), MatchSet(by_depth));
  // A rotation and a sub-cell shift: the homography's one-to-one matches are among the
  // depth ones (which also let a cell take a neighbour's match) and most of them.
  h = PlaneHomography(0.2, 0.05, -0.03, 2.0, K, &T);
  const auto a = MatchSet(HomographyCorrespondences(h, H, W, o));
  const auto b = MatchSet(CoarseCorrespondences(depth, depth, Kt, Kt, T, o));
  std::set<std::array<int64_t, 2>> targets;
  for (const auto& m : a) {
    EXPECT_TRUE(b.count(m)) << m[0] << "," << m[1] << " -> " << m[2] << "," << m[3];
    EXPECT_TRUE(targets.insert({m[2], m[3]}).second) << "image-1 cell used twice";
  }
  EXPECT_GT(a.size(), 0.8 * b.size());
  // Shrinking by 2 maps about 4 cells onto each target: one of them keeps it.
  const auto shrink = HomographyCorrespondences({0.5, 0, 0, 0, 0.5, 0, 0, 0, 1}, H, W, o);
  EXPECT_NEAR(double(shrink.cells0.size(0)), (H / 8) * (W / 8), 0.1 * (H / 8) * (W / 8));
  o.max_matches = 7;
  auto gen = at::detail::createCPUGenerator(1);
  EXPECT_EQ(HomographyCorrespondences(h, H, W, o, gen).cells0.size(0), 7);
  EXPECT_THROW(HomographyCorrespondences({0, 0, 0, 0, 0, 0, 0, 0, 0}, H, W, o), std::exception);
}

// Local negatives (ours): pair i's row softmax also runs over neg1[i]'s valid rows, its column
// softmax over neg0[i]'s; left-out rows count for nothing, and none at all is the plain loss.
TEST(DescriptorLoss, LocalNegativesByHand) {
  const double t = 2.0;
  const auto d0 = torch::tensor({1.0, 0.0, 0.0, 1.0}, torch::kDouble).view({2, 2});
  const auto d1 = torch::tensor({0.6, 0.8, 0.0, 1.0}, torch::kDouble).view({2, 2});
  // Pair 0: one valid image-1 negative (1, 0) and one left out; no valid image-0 negative.
  const auto neg1 = torch::tensor({1.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0}, torch::kDouble)
                        .view({2, 2, 2});
  const auto neg0 = torch::tensor({0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0, 0.0}, torch::kDouble)
                        .view({2, 2, 2});
  const auto valid1 = torch::tensor({1, 0, 0, 0}, torch::kBool).view({2, 2});
  const auto valid0 = torch::tensor({0, 0, 0, 0}, torch::kBool).view({2, 2});
  const auto p = DualSoftmaxDiagonalWithNegatives(d0, d1, neg0, neg1, valid0, valid1, t);
  // S = t d0 d1^T = t [[0.6, 0], [0.8, 1]]; row 0 gains t * (d0_0 . (1,0)) = t.
  const double s00 = t * 0.6, s01 = 0.0, s10 = t * 0.8;
  const double row0 = std::exp(s00) + std::exp(s01) + std::exp(t);
  const double col0 = std::exp(s00) + std::exp(s10);
  EXPECT_NEAR(p[0].item<double>(), std::exp(s00) / row0 * std::exp(s00) / col0, 1e-12);
  // Pair 1 has no valid negatives: the plain dual softmax's P_11.
  const auto plain = DualSoftmaxDiagonal(d0, d1, t);
  EXPECT_NEAR(p[1].item<double>(), plain[1].item<double>(), 1e-12);
  const auto none = torch::zeros({2, 2}, torch::kBool);
  const auto same = DualSoftmaxDiagonalWithNegatives(d0, d1, neg0, neg1, none, none, t);
  EXPECT_LT((same - plain).abs().max().item<double>(), 1e-12);
}

TEST(DescriptorLoss, NeighbourDescriptorsAreTheEightCellsAroundInsideTheMap) {
  // A 3 x 4 map whose cell (x, y) holds the one-hot vector of its index y * 4 + x.
  const auto desc = torch::eye(12).t().reshape({12, 3, 4});
  const auto cells = torch::tensor({1L, 1L, 0L, 0L}).view({2, 2});  // (1,1) and the corner (0,0)
  const auto [n, inside] = NeighbourDescriptors(desc, cells, 1);
  ASSERT_EQ(n.sizes(), (std::vector<int64_t>{2, 8, 12}));
  const auto index = n.argmax(2);
  // Order: -x, +x, -y, +y, then (-1,-1), (+1,-1), (-1,+1), (+1,+1).
  const std::vector<int64_t> around11{4, 6, 1, 9, 0, 2, 8, 10};
  for (int k = 0; k < 8; ++k) {
    EXPECT_EQ(index[0][k].item<int64_t>(), around11[k]) << k;
    EXPECT_TRUE(inside[0][k].item<bool>());
  }
  const std::vector<bool> corner{false, true, false, true, false, false, false, true};
  for (int k = 0; k < 8; ++k) EXPECT_EQ(inside[1][k].item<bool>(), corner[k]) << k;
  EXPECT_EQ(index[1][1].item<int64_t>(), 1);
  EXPECT_EQ(index[1][7].item<int64_t>(), 5);
}

// A map that is the same around each match makes its neighbours as good a match as the match
// itself: only the local negatives see that, and their loss pushes the neighbours apart.
TEST(DescriptorLoss, LocalNegativesPenaliseAMapThatIsFlatAroundTheMatches) {
  torch::manual_seed(1);
  // 8 x 8 cells, one match in each 4 x 4 block. `flat` repeats sharp's descriptor at the
  // match over its whole block.
  const auto sharp = torch::randn({16, 8, 8});
  Correspondences corr;
  corr.cells0 = torch::tensor({1L, 1L, 6L, 1L, 1L, 6L, 6L, 6L}).view({4, 2});
  corr.cells1 = corr.cells0.clone();
  auto flat = torch::empty_like(sharp);
  for (int i = 0; i < 4; ++i) {
    const int64_t x = corr.cells0[i][0].item<int64_t>(), y = corr.cells0[i][1].item<int64_t>();
    flat.slice(1, y / 4 * 4, y / 4 * 4 + 4).slice(2, x / 4 * 4, x / 4 * 4 + 4) =
        sharp.select(1, y).select(1, x).view({16, 1, 1});
  }
  const auto match = torch::full({1, 8, 8}, 0.5f);
  DescriptorLossOptions plain, local;
  local.local_negatives = 1;
  auto dual = [&](const torch::Tensor& map, const DescriptorLossOptions& o) {
    return DescriptorPairLoss(map, map, match, match, corr, o).dual_softmax.item<double>();
  };
  // Without local negatives, both maps separate the 4 matches equally well (identical rows).
  EXPECT_NEAR(dual(flat, plain), dual(sharp, plain), 1e-3);
  // With them, each match on the flat map ties with its 8 neighbours: P_ii = 1/81 at most.
  EXPECT_GT(dual(flat, local), 10 * dual(sharp, local));
  EXPECT_GT(dual(flat, local), 0.25 * std::pow(1 - 1.0 / 81, 2) * std::log(81.0) * 0.9);
  auto map = flat.clone().set_requires_grad(true);
  DescriptorPairLoss(map, flat, match, match, corr, local).total.backward();
  // The gradient reaches the neighbours of the matches, not only the matched cells.
  EXPECT_GT(map.grad().select(1, 1).select(1, 2).abs().sum().item<double>(), 0.0);
  DescriptorLossOptions bad;
  bad.local_negatives = -1;
  EXPECT_THROW(bad.Check(), std::exception);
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
