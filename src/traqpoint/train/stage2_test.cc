// Tests of the stage-2 step on a toy sequence with a tiny detector: loss composition, the
// reward rising over 20 steps, and resume-from-checkpoint reproducing an uninterrupted run.
#include "traqpoint/train/stage2.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "traqpoint/train/checkpoint.h"

namespace traqpoint {
namespace {

// A two-layer conv stand-in for the policy network.
struct TinyDetectorImpl : torch::nn::Module {
  TinyDetectorImpl() {
    c1 = register_module("c1", torch::nn::Conv2d(torch::nn::Conv2dOptions(3, 8, 3).padding(1)));
    c2 = register_module("c2", torch::nn::Conv2d(8, 1, 1));
  }
  torch::Tensor forward(const torch::Tensor& x) { return c2(torch::relu(c1(x))); }
  torch::nn::Conv2d c1{nullptr}, c2{nullptr};
};
TORCH_MODULE(TinyDetector);

// 2 sequences x 3 frames of 32x32 random texture; targets see the same image under the
// identity pose, so visibility holds and the reward depends only on the detector.
Stage2Batch ToyBatch() {
  torch::manual_seed(5);
  Stage2Batch b;
  const auto img = torch::rand({2, 1, 3, 32, 32});
  b.images = img.expand({2, 3, 3, 32, 32}).contiguous();
  b.depths = torch::full({2, 3, 32, 32}, 2.f);
  const auto K = torch::tensor({30.f, 0.f, 16.f, 0.f, 30.f, 16.f, 0.f, 0.f, 1.f}).view({1, 1, 3, 3});
  b.intrinsics = K.expand({2, 3, 3, 3}).contiguous();
  b.target_from_ref = torch::eye(4).view({1, 1, 4, 4}).expand({2, 2, 4, 4}).contiguous();
  const auto desc = torch::randn({2, 1, 8, 8, 8});
  b.desc_maps = desc.expand({2, 3, 8, 8, 8}).contiguous();
  return b;
}

Stage2Options ToyOptions() {
  Stage2Options o;
  o.sampler.grid_cell = 8;
  o.sampler.num_global = 16;
  o.reward.rank_patch = 8;
  o.entropy_grid = 16;
  return o;
}

TEST(Stage2, LossCombinesTheTermsWithTheSchedule) {
  torch::manual_seed(0);
  TinyDetector det;
  const auto batch = ToyBatch();
  const auto o = ToyOptions();
  auto fn = [&](const torch::Tensor& x) { return det->forward(x); };
  const auto r = Stage2Loss(fn, batch, 1, 20, o, StepGenerator(1, 1));
  // step 1 of 20: warm-up cutoff 2 -> rl 0.55, warm-up 5, lambda 0.015 - 0.01 / 20.
  EXPECT_NEAR(r.weights.rl, 0.55, 1e-12);
  EXPECT_NEAR(r.weights.warmup, 5.0, 1e-12);
  const double expected =
      0.55 * (r.rl_loss - r.weights.entropy * r.entropy) + 5.0 * r.warmup_loss;
  EXPECT_NEAR(r.loss.item<double>(), expected, 1e-4 * std::abs(expected));
  // Identity pose, constant depth, identical descriptors: a point is dropped only when it
  // lies past the last pixel centre (u or v in (31, 32)), about 6% of the image for a
  // near-uniform policy. The exact share depends on the sampled points, which move with
  // the CPU's floating-point kernels, so the bound leaves room for that.
  EXPECT_GT(r.visible_fraction, 0.8);
  EXPECT_LE(r.visible_fraction, 1.0);
  EXPECT_GE(r.in_view_fraction, r.visible_fraction);  // visible = in view + descriptor check
  EXPECT_LE(r.in_view_fraction, 1.0);
  r.loss.backward();
  EXPECT_GT(det->c1->weight.grad().abs().sum().item<double>(), 0.0);
  // Supervised baseline: only the warm-up term.
  auto sup = o;
  sup.supervised_only = true;
  const auto s = Stage2Loss(fn, batch, 1, 20, sup, StepGenerator(1, 1));
  EXPECT_NEAR(s.loss.item<double>(), 10.0 * s.warmup_loss, 1e-6);
  // It reports the weights it used: the warm-up's at its maximum, no RL, no entropy (the
  // metrics' w_warmup read 0 after the first 10% of a supervised run before session 20).
  const auto late = Stage2Loss(fn, batch, 15, 20, sup, StepGenerator(1, 1));
  EXPECT_EQ(late.weights.warmup, 10.0);
  EXPECT_EQ(late.weights.rl, 0.0);
  EXPECT_EQ(late.weights.entropy, 0.0);
  // --warmup-sigma reaches the target: the loss is the one against the sigma-1 FAST map.
  sup.warmup_sigma = 1.0;
  const auto sharp = Stage2Loss(fn, batch, 1, 20, sup, StepGenerator(1, 1));
  torch::NoGradGuard no_grad;
  const auto ref = batch.images.select(1, 0);
  const double by_hand = WarmupLoss(fn(ref), FastWarmupTarget(ref, 20, 1.0), false).item<double>();
  EXPECT_NEAR(sharp.warmup_loss, by_hand, 1e-6 * std::abs(by_hand));
  EXPECT_NE(sharp.warmup_loss, s.warmup_loss);
}

TEST(Stage2, CellWiseAndReDetectedWarmUpsReachTheLoss) {
  torch::manual_seed(0);
  TinyDetector det;
  auto batch = ToyBatch();
  auto fn = [&](const torch::Tensor& x) { return det->forward(x); };
  auto sup = ToyOptions();
  sup.supervised_only = true;
  sup.frozen_bn = true;
  const auto ref = batch.images.select(1, 0);
  // --warmup-cells: the cell-wise cross-entropy against frame 0's FAST corners.
  sup.warmup_cells = true;
  const auto cells = Stage2Loss(fn, batch, 1, 20, sup, StepGenerator(1, 1));
  {
    torch::NoGradGuard no_grad;
    const double by_hand = CellWarmupLoss(fn(ref), FastCornerMap(ref)).item<double>();
    EXPECT_NEAR(cells.warmup_loss, by_hand, 1e-6 * by_hand);
    EXPECT_NEAR(cells.loss.item<double>(), 10.0 * by_hand, 1e-5 * by_hand);
    EXPECT_EQ(cells.warmup_kept, 1.0);
  }
  // --warmup-repeat-radius: the toy targets are frame 0 under the identity pose, so every
  // corner is found again and the loss is unchanged ...
  sup.warmup_repeat_radius = 1;
  const auto same = Stage2Loss(fn, batch, 1, 20, sup, StepGenerator(1, 1));
  EXPECT_EQ(same.warmup_kept, 1.0);
  EXPECT_NEAR(same.warmup_loss, cells.warmup_loss, 1e-6 * cells.warmup_loss);
  // ... until a target frame in which every corner is in view shows none of them (a flat
  // grey): then no corner is kept and every cell asks for "no corner".
  batch.images.select(1, 2).fill_(0.5);
  const auto fewer = Stage2Loss(fn, batch, 1, 20, sup, StepGenerator(1, 1));
  EXPECT_EQ(fewer.warmup_kept, 0.0);
  EXPECT_NE(fewer.warmup_loss, cells.warmup_loss);
  torch::NoGradGuard no_grad;
  const auto maps = FastCornerMap(batch.images.reshape({6, 3, 32, 32})).view({2, 3, 1, 32, 32});
  const auto kept = RepeatableCorners(maps, batch.depths, batch.intrinsics,
                                      batch.target_from_ref, 1);
  const double by_hand = CellWarmupLoss(fn(ref), kept).item<double>();
  EXPECT_NEAR(fewer.warmup_loss, by_hand, 1e-6 * by_hand);
  // The regression target is built from the same kept corners.
  sup.warmup_cells = false;
  const auto mse = Stage2Loss(fn, batch, 1, 20, sup, StepGenerator(1, 1));
  const double mse_by_hand =
      WarmupLoss(fn(ref), BlurredCornerTarget(kept, 2.0), false).item<double>();
  EXPECT_NEAR(mse.warmup_loss, mse_by_hand, 1e-6 * mse_by_hand);
  // --warmup-cells-mix adds the cell-wise term to the regression.
  sup.warmup_cells_mix = 0.5;
  const auto mix = Stage2Loss(fn, batch, 1, 20, sup, StepGenerator(1, 1));
  EXPECT_NEAR(mix.warmup_loss, mse_by_hand + 0.5 * by_hand, 1e-6 * by_hand);
  sup.warmup_cells = true;
  EXPECT_THROW(Stage2Loss(fn, batch, 1, 20, sup, StepGenerator(1, 1)), std::exception);
}

TEST(Stage2, FrozenBatchNormRunsTheTargetsWithoutGradientAndChangesNothingElse) {
  // With a detector whose output does not depend on the other images of the batch, running
  // the reference with gradient and the targets without gives the same loss and gradient.
  torch::manual_seed(0);
  TinyDetector det;
  const auto batch = ToyBatch();
  auto o = ToyOptions();
  std::vector<int64_t> grad_frames;
  auto fn = [&](const torch::Tensor& x) {
    if (torch::GradMode::is_enabled()) grad_frames.push_back(x.size(0));
    return det->forward(x);
  };
  const auto joint = Stage2Loss(fn, batch, 5, 20, o, StepGenerator(1, 1));
  joint.loss.backward();
  const auto g_joint = det->c1->weight.grad().clone();
  det->zero_grad();
  EXPECT_EQ(grad_frames, std::vector<int64_t>({6}));  // 2 sequences x 3 frames
  grad_frames.clear();
  o.frozen_bn = true;
  const auto split = Stage2Loss(fn, batch, 5, 20, o, StepGenerator(1, 1));
  split.loss.backward();
  EXPECT_EQ(grad_frames, std::vector<int64_t>({2}));  // the reference frames only
  EXPECT_NEAR(split.loss.item<double>(), joint.loss.item<double>(),
              1e-5 * std::abs(joint.loss.item<double>()));
  EXPECT_NEAR(split.mean_reward, joint.mean_reward, 1e-6);
  EXPECT_LT((det->c1->weight.grad() - g_joint).abs().max().item<double>(),
            1e-4 * g_joint.abs().max().item<double>() + 1e-7);
  // The supervised baseline reads the reference frames only: under frozen statistics the
  // targets are not run at all, and the loss is the one of the joint forward.
  std::vector<int64_t> all_frames;
  auto counting = [&](const torch::Tensor& x) {
    all_frames.push_back(x.size(0));
    return det->forward(x);
  };
  o.supervised_only = true;
  const auto sup_split = Stage2Loss(counting, batch, 5, 20, o, StepGenerator(1, 1));
  EXPECT_EQ(all_frames, std::vector<int64_t>({2}));
  all_frames.clear();
  o.frozen_bn = false;
  const auto sup_joint = Stage2Loss(counting, batch, 5, 20, o, StepGenerator(1, 1));
  EXPECT_EQ(all_frames, std::vector<int64_t>({6}));
  EXPECT_NEAR(sup_split.warmup_loss, sup_joint.warmup_loss, 1e-6 * sup_joint.warmup_loss);
}

TEST(Stage2, CrossViewConsistencyRunsTheTargetsAndAddsItsTermToTheWarmUp) {
  torch::manual_seed(0);
  TinyDetector det;
  auto batch = ToyBatch();
  // The toy targets show frame 0 under the identity pose; a flat grey target frame makes the
  // views disagree, so the term is > 0.
  batch.images.select(1, 2).fill_(0.5);
  std::vector<int64_t> grad_frames, all_frames;
  auto fn = [&](const torch::Tensor& x) {
    all_frames.push_back(x.size(0));
    if (torch::GradMode::is_enabled()) grad_frames.push_back(x.size(0));
    return det->forward(x);
  };
  auto o = ToyOptions();
  o.supervised_only = true;
  o.frozen_bn = true;
  o.warmup_cells = true;
  const auto plain = Stage2Loss(fn, batch, 1, 20, o, StepGenerator(1, 1));
  EXPECT_EQ(plain.consistency_loss, 0.0);
  all_frames.clear();
  grad_frames.clear();
  o.consistency_weight = 0.5;
  const auto cons = Stage2Loss(fn, batch, 1, 20, o, StepGenerator(1, 1));
  // The reference frames with gradient, then the 2 x 2 targets without.
  EXPECT_EQ(grad_frames, std::vector<int64_t>({2}));
  EXPECT_EQ(all_frames, std::vector<int64_t>({2, 4}));
  EXPECT_NEAR(cons.warmup_loss, plain.warmup_loss, 1e-6 * plain.warmup_loss);
  torch::NoGradGuard no_grad;
  const auto ref = fn(batch.images.select(1, 0));
  const auto tgt = fn(batch.images.slice(1, 1).reshape({4, 3, 32, 32})).view({2, 2, 1, 32, 32});
  double seen = 0;
  const double by_hand = CrossViewCellLoss(ref, tgt, batch.depths, batch.intrinsics,
                                           batch.target_from_ref, 0.2, 8, &seen)
                             .item<double>();
  EXPECT_GT(by_hand, 0.0);
  EXPECT_NEAR(cons.consistency_loss, by_hand, 1e-6 * by_hand);
  EXPECT_NEAR(cons.consistency_seen, seen, 1e-12);
  EXPECT_NEAR(cons.loss.item<double>(), 10.0 * (plain.warmup_loss + 0.5 * by_hand),
              1e-5 * cons.loss.item<double>());
  o.consistency_weight = -1;
  EXPECT_THROW(Stage2Loss(fn, batch, 1, 20, o), std::exception);
}

std::vector<double> Train(TinyDetector det, torch::optim::Optimizer& opt, int64_t from,
                          int64_t to, int64_t total, const Stage2Options& o) {
  const auto batch = ToyBatch();
  std::vector<double> rewards;
  auto fn = [&](const torch::Tensor& x) { return det->forward(x); };
  for (int64_t step = from; step < to; ++step) {
    opt.zero_grad();
    const auto r = Stage2Loss(fn, batch, step, total, o, StepGenerator(42, step));
    r.loss.backward();
    torch::nn::utils::clip_grad_norm_(det->parameters(), 1.0);
    opt.step();
    rewards.push_back(r.mean_reward);
  }
  return rewards;
}

TEST(Stage2, TwentyStepsRaiseTheMeanReward) {
  torch::manual_seed(0);
  TinyDetector det;
  torch::optim::AdamW opt(det->parameters(), torch::optim::AdamWOptions(1e-2).weight_decay(1e-4));
  auto o = ToyOptions();
  o.schedule.warmup_fraction = 0;  // pure RL: the warm-up would pull towards FAST corners
  const auto r = Train(det, opt, 0, 20, 20, o);
  const double first = (r[0] + r[1] + r[2] + r[3]) / 4;
  const double last = (r[16] + r[17] + r[18] + r[19]) / 4;
  EXPECT_GT(last, first) << "mean reward did not rise: " << first << " -> " << last;
}

TEST(Stage2, LeaveOneOutSetCreditDrawsSeveralSetsAndRaisesTheMeanReward) {
  torch::manual_seed(0);
  TinyDetector det;
  auto o = ToyOptions();
  o.schedule.warmup_fraction = 0;
  o.credit = "set-loo";
  o.set_samples = 1;
  EXPECT_THROW(o.Check(), std::exception);
  o.set_samples = 4;
  const auto batch = ToyBatch();
  auto fn = [&](const torch::Tensor& x) { return det->forward(x); };
  const auto one = Stage2Loss(fn, batch, 1, 20, o, StepGenerator(1, 1));
  EXPECT_TRUE(std::isfinite(one.rl_loss));
  one.loss.backward();
  EXPECT_GT(det->c1->weight.grad().abs().sum().item<double>(), 0.0);
  // Same generator state, different number of sets: the extra sets change the loss.
  auto two = o;
  two.set_samples = 2;
  const auto other = Stage2Loss(fn, batch, 1, 20, two, StepGenerator(1, 1));
  EXPECT_NE(other.rl_loss, one.rl_loss);
  torch::optim::AdamW opt(det->parameters(), torch::optim::AdamWOptions(1e-2).weight_decay(1e-4));
  const auto r = Train(det, opt, 0, 20, 20, o);
  const double first = (r[0] + r[1] + r[2] + r[3]) / 4;
  const double last = (r[16] + r[17] + r[18] + r[19]) / 4;
  EXPECT_GT(last, first) << "mean reward did not rise: " << first << " -> " << last;
}

TEST(Stage2, ResumeFromCheckpointReproducesTheUninterruptedRun) {
  const auto o = ToyOptions();
  const auto dir = std::filesystem::temp_directory_path() / "traqpoint_stage2_resume_test";
  std::filesystem::remove_all(dir);
  torch::manual_seed(0);
  TinyDetector a;
  torch::manual_seed(0);
  TinyDetector b;
  torch::optim::AdamW opt_a(a->parameters(), torch::optim::AdamWOptions(1e-2));
  Train(a, opt_a, 0, 6, 6, o);
  // Interrupted run: 3 steps, checkpoint, then a fresh process state continues.
  {
    torch::optim::AdamW opt_b(b->parameters(), torch::optim::AdamWOptions(1e-2));
    Train(b, opt_b, 0, 3, 6, o);
    SaveCheckpoint(dir, *b, opt_b, CheckpointState{3, 42, {}});
  }
  torch::manual_seed(123);
  TinyDetector c;  // different init, overwritten by the checkpoint
  torch::optim::AdamW opt_c(c->parameters(), torch::optim::AdamWOptions(1e-2));
  const auto state = LoadCheckpoint(dir, *c, opt_c);
  ASSERT_TRUE(state.has_value());
  EXPECT_EQ(state->step, 3);
  Train(c, opt_c, state->step, 6, 6, o);
  const auto pa = a->parameters(), pc = c->parameters();
  for (size_t i = 0; i < pa.size(); ++i) EXPECT_TRUE(torch::equal(pa[i], pc[i])) << "param " << i;
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace traqpoint
