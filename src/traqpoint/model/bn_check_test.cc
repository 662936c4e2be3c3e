// Train- vs eval-mode detector logits leave the model as they found it.
#include "traqpoint/model/bn_check.h"

#include <gtest/gtest.h>

#include "traqpoint/model/config.h"

namespace traqpoint {
namespace {

TEST(BnCheck, TrainAndEvalLogitsRestoreStatisticsAndModes) {
  torch::manual_seed(3);
  TraqPoint model(ModelConfig::Preset("traqpoint-t"));
  model->train();
  // Stage 2 with --bn frozen: the detector in train mode, its BatchNorm layers in eval mode.
  for (auto& m : model->detector()->modules(false))
    if (auto* bn = m->as<torch::nn::BatchNorm2dImpl>()) bn->eval();
  std::vector<torch::Tensor> before;
  for (auto& b : model->detector()->buffers()) before.push_back(b.clone());
  const auto frames = torch::rand({3, 3, 64, 64});
  const auto l = DetectorLogitsTrainAndEval(model, frames);
  EXPECT_EQ(l.train.sizes(), torch::IntArrayRef({1, 64, 64}));
  EXPECT_EQ(l.eval.sizes(), torch::IntArrayRef({1, 1, 64, 64}));
  size_t j = 0;
  for (auto& b : model->detector()->buffers()) EXPECT_TRUE(torch::equal(b, before[j++]));
  EXPECT_TRUE(model->detector()->is_training());
  for (auto& m : model->detector()->modules(false))
    if (auto* bn = m->as<torch::nn::BatchNorm2dImpl>()) EXPECT_FALSE(bn->is_training());
  // Batch statistics of random frames are not the initial running ones (mean 0, var 1).
  EXPECT_GT((l.train - l.eval.squeeze(0)).abs().max().item<double>(), 1e-4);
  // The eval-mode map is the one a plain eval forward gives.
  model->eval();
  torch::NoGradGuard no_grad;
  EXPECT_TRUE(torch::allclose(l.eval, model->DetectorLogits(frames.slice(0, 0, 1)), 1e-5, 1e-6));
}

}  // namespace
}  // namespace traqpoint
