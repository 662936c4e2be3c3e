// OpCounter's FLOP counts against counts worked out by hand, and its nesting rule.
#include "traqpoint/model/op_count.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "traqpoint/model/config.h"
#include "traqpoint/model/modules.h"
#include "traqpoint/model/traqpoint.h"

namespace traqpoint {
namespace {

const OpStat* Find(const std::vector<OpStat>& rows, const std::string& name) {
  for (const auto& r : rows)
    if (r.name == name) return &r;
  return nullptr;
}

TEST(OpCounter, ConvolutionFlopsByHand) {
  // 17x20 input, 3x3 kernel, stride 2, padding 1: 9x10 outputs, 3*3*3 multiply-adds each.
  EXPECT_DOUBLE_EQ(ConvolutionFlops({2, 3, 17, 20}, {8, 3, 3, 3}, {2, 2}, {1, 1}, {1, 1}),
                   2.0 * 2 * 8 * 9 * 10 * 27);
  // Dilation 2 makes a 3x3 kernel span 5 pixels: (12 - 5) + 1 = 8 outputs per side.
  EXPECT_DOUBLE_EQ(ConvolutionFlops({1, 4, 12, 12}, {2, 4, 3, 3}, {1}, {0}, {2}),
                   2.0 * 2 * 8 * 8 * 36);
  // A kernel larger than the padded input has no output.
  EXPECT_DOUBLE_EQ(ConvolutionFlops({1, 1, 2, 2}, {1, 1, 5, 5}, {1}, {0}, {1}), 0.0);
}

TEST(OpCounter, CountsOutermostOpsFromTheirShapes) {
  torch::NoGradGuard no_grad;
  torch::nn::Conv2d conv(torch::nn::Conv2dOptions(3, 8, 3).stride(2).padding(1));
  torch::nn::Conv2d depthwise(torch::nn::Conv2dOptions(4, 4, 7).padding(3).groups(4));
  torch::nn::Linear linear(16, 32);
  const auto x = torch::rand({2, 3, 17, 20}), y = torch::rand({1, 4, 10, 10});
  const auto t = torch::rand({5, 7, 16});
  const auto a = torch::rand({3, 4, 5}), b = torch::rand({3, 5, 6});
  const auto p = torch::rand({2, 1, 4, 5}), q = torch::rand({3, 5, 6});
  std::vector<OpStat> rows;
  double total = 0;
  {
    OpCounter counter;
    conv(x);
    depthwise(y);
    torch::linear(t, linear->weight, linear->bias);
    torch::bmm(a, b);
    torch::matmul(p, q);  // batch dims broadcast to 2 x 3
    rows = counter.Stats();
    total = counter.TotalFlops();
  }
  const OpStat* c = Find(rows, "aten::conv2d");
  ASSERT_NE(c, nullptr);
  EXPECT_EQ(c->calls, 1);
  EXPECT_DOUBLE_EQ(c->flops, 2.0 * 2 * 8 * 9 * 10 * 27);
  const OpStat* d = Find(rows, "aten::conv2d (depthwise)");
  ASSERT_NE(d, nullptr);
  EXPECT_DOUBLE_EQ(d->flops, 2.0 * 4 * 100 * 49);
  const OpStat* l = Find(rows, "aten::linear");
  ASSERT_NE(l, nullptr);
  EXPECT_DOUBLE_EQ(l->flops, 2.0 * 5 * 7 * 16 * 32);
  ASSERT_NE(Find(rows, "aten::bmm"), nullptr);
  EXPECT_DOUBLE_EQ(Find(rows, "aten::bmm")->flops, 2.0 * 3 * 4 * 5 * 6);
  ASSERT_NE(Find(rows, "aten::matmul"), nullptr);
  EXPECT_DOUBLE_EQ(Find(rows, "aten::matmul")->flops, 2.0 * 6 * 4 * 5 * 6);
  // The ops these call (convolution, addmm, mm, ...) are inside them, not counted again.
  EXPECT_EQ(Find(rows, "aten::convolution"), nullptr);
  EXPECT_EQ(Find(rows, "aten::addmm"), nullptr);
  EXPECT_DOUBLE_EQ(total, 2.0 * 2 * 8 * 9 * 10 * 27 + 2.0 * 4 * 100 * 49 +
                              2.0 * 5 * 7 * 16 * 32 + 2.0 * 3 * 4 * 5 * 6 + 2.0 * 6 * 4 * 5 * 6);
  for (const auto& r : rows) EXPECT_GE(r.ms, 0.0);
  // Counting stops with the counter.
  const auto a0 = a[0], b0 = b[0];
  OpCounter later;
  conv(x);
  torch::mm(a0, b0);
  ASSERT_EQ(later.Stats().size(), 2u);
  EXPECT_DOUBLE_EQ(later.TotalFlops(), 2.0 * 2 * 8 * 9 * 10 * 27 + 2.0 * 4 * 5 * 6);
}

TEST(OpCounter, CountsTheFusedDeformableAttention) {
  torch::NoGradGuard no_grad;
  const std::vector<std::pair<int64_t, int64_t>> shapes{{4, 5}, {2, 3}};
  const int64_t b = 2, lin = 4 * 5 + 2 * 3, m = 2, d = 8, lq = 7, l = 2, pts = 3;
  const auto value = torch::rand({b, lin, m, d});
  const auto loc = torch::rand({b, lq, m, l, pts, 2});
  const auto wts = torch::rand({b, lq, m, l, pts});
  OpCounter counter;
  MSDeformAttnCoreFused(value, shapes, loc, wts);
  const auto rows = counter.Stats();
  const OpStat* r = Find(rows, "traqpoint::ms_deform_attn");
  ASSERT_NE(r, nullptr);
  EXPECT_DOUBLE_EQ(r->flops, 8.0 * d * b * lq * m * l * pts);
}

TEST(OpCounter, AModelForwardIsMostlyCounted) {
  torch::manual_seed(1);
  TraqPoint model(ModelConfig::Preset("traqpoint-t"));
  model->eval();
  torch::NoGradGuard no_grad;
  const auto img = torch::rand({1, 3, 64, 96});
  OpCounter counter;
  model->Describe(img);
  model->DetectorLogits(img);
  const auto rows = counter.Stats();
  ASSERT_FALSE(rows.empty());
  EXPECT_NE(Find(rows, "traqpoint::ms_deform_attn"), nullptr);
  // The backbone and heads are convolutions and linear layers: a real model has at least as
  // many FLOPs as its parameters (each weight is used once per output position).
  int64_t params = 0;
  for (const auto& p : model->parameters()) params += p.numel();
  EXPECT_GT(counter.TotalFlops(), 2.0 * double(params));
  EXPECT_THROW(OpCounter nested, std::exception);
}

TEST(OpCounter, MatmulRateIsPositive) { EXPECT_GT(MatmulGflops(64, 2), 0.0); }

}  // namespace
}  // namespace traqpoint
