// Tests of the TraqPoint network: presets and config JSON, module output shapes, reference
// key names and shapes, GELU gradients, position encoding and deformable attention.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <map>

#include "traqpoint/model/config.h"
#include "traqpoint/model/traqpoint.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/json.h"

namespace traqpoint {
namespace {
namespace fs = std::filesystem;

TEST(ModelConfig, PresetsRoundTripThroughJson) {
  const auto names = ModelConfig::PresetNames();
  ASSERT_GE(names.size(), 4u);
  for (const auto& name : names) {
    const ModelConfig c = ModelConfig::Preset(name);
    EXPECT_EQ(c.name, name);
    EXPECT_NO_THROW(c.Check());
    const Json j = c.ToJson();
    const ModelConfig d = ModelConfig::FromJson(Json::parse(j.dump()));
    EXPECT_EQ(d.ToJson(), j) << name;
  }
}

TEST(ModelConfig, BasePresetIsTheReferenceArchitecture) {
  const ModelConfig c = ModelConfig::Preset("traqpoint-b");
  EXPECT_EQ(c.backbone.type, "convnext");
  EXPECT_EQ(c.backbone.depths, (std::vector<int>{3, 3, 27, 3}));
  EXPECT_EQ(c.backbone.dims, (std::vector<int>{128, 256, 512, 1024}));
  EXPECT_EQ(c.encoder.num_layers, 4);
  EXPECT_EQ(c.encoder.num_heads, 8);
  EXPECT_EQ(c.encoder.num_points, 8);
  EXPECT_EQ(c.encoder.num_levels, 4);
  EXPECT_EQ(c.encoder.d_model, 256);
  EXPECT_EQ(c.encoder.ffn_dim, 1024);
  EXPECT_EQ(c.descriptor_dim, 256);
}

TEST(ModelConfig, CheckRejectsBadValuesNamingTheField) {
  ModelConfig c = ModelConfig::Preset("traqpoint-s");
  c.descriptor_dim = 100;
  try {
    c.Check();
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("descriptor_dim"), std::string::npos) << e.what();
  }
  c = ModelConfig::Preset("traqpoint-s");
  c.encoder.num_heads = 3;
  EXPECT_THROW(c.Check(), Error);
  c = ModelConfig::Preset("traqpoint-s");
  c.backbone.type = "vit";
  EXPECT_THROW(c.Check(), Error);
  try {
    ModelConfig::Preset("traqpoint-xl");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("traqpoint-s"), std::string::npos) << e.what();
  }
}

TEST(ModelConfig, FromJsonStartsFromTheNamedPreset) {
  const ModelConfig c = ModelConfig::FromJson({{"name", "traqpoint-t"}});
  EXPECT_EQ(c.ToJson(), ModelConfig::Preset("traqpoint-t").ToJson());
  EXPECT_THROW(ModelConfig::FromJson({{"encoder", {{"d_model", "x"}}}}), Error);
}

// Gradient of GeluErf on a permuted (non-contiguous) tensor against central differences.
TEST(Gelu, GradientMatchesFiniteDifferencesOnNonContiguousInput) {
  torch::manual_seed(3);
  auto base = torch::randn({2, 5, 4, 3}, torch::kFloat64);
  auto x = base.permute({0, 2, 3, 1}).detach().requires_grad_(true);  // non-contiguous
  ASSERT_FALSE(x.is_contiguous());
  auto w = torch::randn({2, 4, 3, 5}, torch::kFloat64).permute({0, 1, 2, 3});
  auto y = (GeluErf(x) * w).sum();
  y.backward();
  const double eps = 1e-6;
  auto xp = x.detach() + eps, xm = x.detach() - eps;
  auto fd = (GeluErf(xp) - GeluErf(xm)) / (2 * eps) * w;
  EXPECT_LT((x.grad() - fd).abs().max().item<double>(), 1e-6);
  // And in float32 through a permuted grad, the case that breaks libtorch 1.13's GELU.
  auto xf = torch::randn({2, 6, 5, 4}).requires_grad_(true);
  auto yf = GeluErf(xf.permute({0, 2, 3, 1}));
  auto g = torch::randn({2, 4, 6, 5}).permute({0, 3, 1, 2});  // grad w.r.t. yf, non-contiguous
  yf.backward(g);
  auto xd = xf.detach().permute({0, 2, 3, 1});
  auto expect = (0.5 * (1 + torch::erf(xd / std::sqrt(2.0))) +
                 xd * torch::exp(-0.5 * xd * xd) / std::sqrt(2 * M_PI)) *
                g;
  EXPECT_LT((xf.grad().permute({0, 2, 3, 1}) - expect).abs().max().item<float>(), 1e-5);
  // The value equals the exact GELU.
  auto v = torch::linspace(-4, 4, 101);
  EXPECT_LT((GeluErf(v) - torch::gelu(v)).abs().max().item<float>(), 1e-6);
}

// The fused dropout draws what torch::dropout draws: same outputs, same gradients and the
// same generator state afterwards, for contiguous and transposed inputs, float and double.
TEST(Dropout, EqualsTorchDropoutDrawForDraw) {
  for (const auto dtype : {torch::kFloat32, torch::kFloat64}) {
    for (const double p : {0.1, 0.5}) {
      for (const bool transposed : {false, true}) {
        torch::manual_seed(11);
        auto x = torch::randn({37, 129}, dtype);
        if (transposed) x = x.t();
        auto w = torch::randn(x.sizes(), dtype);
        auto xa = x.detach().requires_grad_(true), xb = x.detach().requires_grad_(true);
        torch::manual_seed(5);
        const auto ya = torch::dropout(xa, p, true);
        const auto after_a = torch::randint(1 << 30, {4}, torch::kInt64);
        torch::manual_seed(5);
        const auto yb = Dropout(xb, p, true);
        const auto after_b = torch::randint(1 << 30, {4}, torch::kInt64);
        EXPECT_TRUE(torch::equal(ya, yb)) << "p " << p << " transposed " << transposed;
        EXPECT_TRUE(torch::equal(after_a, after_b)) << "generator state differs afterwards";
        (ya * w).sum().backward();
        (yb * w).sum().backward();
        EXPECT_TRUE(torch::equal(xa.grad(), xb.grad()));
        const double kept = (yb != 0).to(torch::kFloat64).mean().item<double>();
        EXPECT_NEAR(kept, 1 - p, 0.05);
      }
    }
  }
  // Evaluation mode and p = 0 pass the input through; p = 1 is refused.
  auto x = torch::randn({8});
  EXPECT_TRUE(Dropout(x, 0.3, false).is_same(x));
  EXPECT_TRUE(Dropout(x, 0.0, true).is_same(x));
  EXPECT_THROW(Dropout(x, 1.0, true), Error);
}

// The detector's strided max pooling equals torch::max_pool2d on channels-last maps, NaN
// windows, ties and sizes that do not divide included.
TEST(MaxPoolStride, EqualsMaxPool2d) {
  torch::NoGradGuard no_grad;
  torch::manual_seed(8);
  for (const int64_t c : {1, 3, 4, 16}) {
    for (const int64_t k : {2, 4}) {
      auto x = (torch::randn({2, c, 19, 26}) * 4).round();  // ties
      x[0][0][3][5] = std::numeric_limits<float>::quiet_NaN();
      x[1][c - 1][18][25] = std::numeric_limits<float>::quiet_NaN();  // in the cut-off rim
      x = x.contiguous(torch::MemoryFormat::ChannelsLast);
      const auto fast = MaxPoolStride(x, k);
      const auto ref = torch::max_pool2d(x, k, k);
      ASSERT_EQ(fast.sizes(), ref.sizes());
      EXPECT_TRUE(fast.is_contiguous(torch::MemoryFormat::ChannelsLast));
      EXPECT_TRUE(torch::equal(fast.isnan(), ref.isnan())) << "c " << c << " k " << k;
      EXPECT_TRUE(torch::equal(fast.nan_to_num(-1e9), ref.nan_to_num(-1e9))) << "c " << c;
    }
  }
}

// LayerNormLast's CPU kernel equals torch::layer_norm: channel counts with and without the
// 8-lane sums, a permuted channels-last map (the backbone's case), and with autograd (ATen).
TEST(LayerNormLast, EqualsLayerNorm) {
  torch::manual_seed(4);
  for (const int64_t c : {16, 64, 12, 3}) {
    const auto w = torch::randn({c}), b = torch::randn({c});
    const auto map = (torch::randn({2, c, 7, 9}) * 3 + 1).contiguous(torch::MemoryFormat::ChannelsLast);
    const auto x = map.permute({0, 2, 3, 1});  // dense rows of c channels
    const auto ref = torch::layer_norm(x, {c}, w, b, 1e-6);
    torch::Tensor fast;
    {
      torch::NoGradGuard ng;
      fast = LayerNormLast(x, w, b, 1e-6);
    }
    ASSERT_EQ(fast.sizes(), ref.sizes());
    EXPECT_LT((fast - ref).abs().max().item<double>(), 1e-5) << "c " << c;
    const auto wg = w.clone().requires_grad_(true);
    const auto y = LayerNormLast(x, wg, b, 1e-6);
    ASSERT_TRUE(y.requires_grad());
    EXPECT_LT((y.detach() - ref).abs().max().item<double>(), 1e-5);
  }
}

TEST(PositionEncoding, MatchesDeformableDetrSine) {
  auto pos = SinePositionEncoding(5, 7, 256, torch::kFloat32);
  ASSERT_EQ(pos.sizes(), (std::vector<int64_t>{1, 256, 5, 7}));
  // y channel 0 at row 0: sin((1-0.5)/5 * 2pi); channel 1: cos of the same.
  EXPECT_NEAR(pos[0][0][0][0].item<float>(), std::sin(0.5 / 5 * 2 * M_PI), 1e-5);
  EXPECT_NEAR(pos[0][1][0][0].item<float>(), std::cos(0.5 / 5 * 2 * M_PI), 1e-5);
  // Channel 2: frequency 10000^(2/128).
  EXPECT_NEAR(pos[0][2][0][0].item<float>(),
              std::sin(0.5 / 5 * 2 * M_PI / std::pow(10000.0, 2.0 / 128)), 1e-5);
  // x half starts at channel 128: column 3 of 7 sits at the centre -> sin(pi) = 0.
  EXPECT_NEAR(pos[0][128][2][3].item<float>(), 0.0, 1e-5);
  EXPECT_NEAR(pos[0][129][2][3].item<float>(), -1.0, 1e-5);
}

TEST(PositionEncoding, CachedIsComputedOnceAndUsableOutsideInferenceMode) {
  torch::Tensor first;
  {
    c10::InferenceMode inference;  // as extraction creates it
    first = CachedSinePositionEncoding(6, 9, 32, torch::kFloat32);
  }
  EXPECT_FALSE(first.is_inference());
  EXPECT_TRUE(torch::equal(first, SinePositionEncoding(6, 9, 32, torch::kFloat32)));
  const auto again = CachedSinePositionEncoding(6, 9, 32, torch::kFloat32);
  EXPECT_EQ(again.data_ptr(), first.data_ptr());  // the same tensor, not recomputed
  EXPECT_NE(CachedSinePositionEncoding(6, 9, 64, torch::kFloat32).size(1), first.size(1));
  // A training forward may add it to a tensor that requires grad.
  auto x = torch::rand({1, 32, 6, 9}, torch::requires_grad());
  (x + again).sum().backward();
  EXPECT_TRUE(x.grad().defined());
}

TEST(DeformableAttention, SamplesAtPixelCentresAndOffsets) {
  torch::NoGradGuard no_grad;
  // One level, one head, one point: with zero offsets each query samples its own pixel.
  const int d = 8, h = 3, w = 4;
  MSDeformAttn attn(d, 1, 1, 1);
  attn->sampling_offsets->weight.zero_();
  attn->sampling_offsets->bias.zero_();
  auto value = torch::randn({1, h * w, d});
  std::vector<std::pair<int64_t, int64_t>> shapes{{h, w}};
  auto ref = EncoderReferencePoints(shapes, torch::kFloat32);
  auto out = attn(torch::randn({1, h * w, d}), ref, value, shapes);
  auto expect = attn->output_proj(attn->value_proj(value));
  EXPECT_LT((out - expect).abs().max().item<float>(), 1e-5);
  // An offset of +1 (in pixels) in x samples the right neighbour, zeros past the border.
  attn->sampling_offsets->bias.copy_(torch::tensor({1.f, 0.f}));
  out = attn(torch::randn({1, h * w, d}), ref, value, shapes);
  auto v = attn->value_proj(value).view({h, w, d});
  auto shifted = torch::zeros_like(v);
  shifted.narrow(1, 0, w - 1).copy_(v.narrow(1, 1, w - 1));
  expect = attn->output_proj(shifted.view({1, h * w, d}));
  EXPECT_LT((out - expect).abs().max().item<float>(), 1e-5);
}

// The embedding_bag formulation equals grid_sample (values and gradients), including
// samples that fall outside the map (zero padding).
TEST(DeformableAttention, FastCoreEqualsGridSampleCore) {
  torch::manual_seed(4);
  const std::vector<std::pair<int64_t, int64_t>> shapes{{6, 8}, {3, 4}, {2, 2}};
  const int64_t B = 2, M = 2, D = 3, L = 3, P = 3, Lq = 10, Lin = 48 + 12 + 4;
  auto value = torch::randn({B, Lin, M, D}, torch::kFloat64).requires_grad_(true);
  auto loc = (torch::rand({B, Lq, M, L, P, 2}, torch::kFloat64) * 1.4 - 0.2).requires_grad_(true);
  auto w = torch::rand({B, Lq, M, L, P}, torch::kFloat64).requires_grad_(true);
  auto gout = torch::randn({B, Lq, M * D}, torch::kFloat64);
  auto b = MSDeformAttnCoreGridSample(value, shapes, loc, w);
  auto gb = torch::autograd::grad({b}, {value, loc, w}, {gout});
  // Both fast formulations (the default on the CPU is the fused kernel).
  for (auto core : {MSDeformAttnCoreEmbeddingBag, MSDeformAttnCoreFused, MSDeformAttnCore}) {
    auto a = core(value, shapes, loc, w);
    auto ga = torch::autograd::grad({a}, {value, loc, w}, {gout});
    EXPECT_LT((a - b).abs().max().item<double>(), 1e-12);
    for (int i = 0; i < 3; ++i) EXPECT_LT((ga[i] - gb[i]).abs().max().item<double>(), 1e-10) << i;
  }
}

// The fused kernel in float, at a training-like size, against embedding_bag; a NaN location
// gives a NaN output (the NaN-step check must see it).
TEST(DeformableAttention, FusedCoreInFloatMatchesAndPropagatesNaN) {
  torch::manual_seed(6);
  const std::vector<std::pair<int64_t, int64_t>> shapes{{30, 40}, {15, 20}, {8, 10}};
  const int64_t B = 2, M = 8, D = 8, L = 3, P = 4, Lq = 300, Lin = 1200 + 300 + 80;
  auto value = torch::randn({B, Lin, M, D}).requires_grad_(true);
  auto loc = (torch::rand({B, Lq, M, L, P, 2}) * 1.2 - 0.1).requires_grad_(true);
  auto w = torch::rand({B, Lq, M, L, P}).requires_grad_(true);
  auto gout = torch::randn({B, Lq, M * D});
  auto a = MSDeformAttnCoreFused(value, shapes, loc, w);
  auto ga = torch::autograd::grad({a}, {value, loc, w}, {gout});
  auto b = MSDeformAttnCoreEmbeddingBag(value, shapes, loc, w);
  auto gb = torch::autograd::grad({b}, {value, loc, w}, {gout});
  EXPECT_LT((a - b).abs().max().item<float>(), 1e-5);
  for (int i = 0; i < 3; ++i) {
    const float scale = gb[i].abs().max().item<float>();
    EXPECT_LT((ga[i] - gb[i]).abs().max().item<float>(), 1e-4 * scale) << i;
  }
  torch::NoGradGuard ng;
  auto bad = loc.detach().clone();
  bad[0][5][2][1][0][0] = std::numeric_limits<float>::quiet_NaN();
  auto out = MSDeformAttnCoreFused(value.detach(), shapes, bad, w.detach());
  EXPECT_TRUE(std::isnan(out[0][5][2 * D].item<float>()));
  EXPECT_FALSE(std::isnan(out[0][4][2 * D].item<float>()));
}

// The fused forward rounds exactly as a plain float loop that adds the weighted corners one
// after another: its AVX2 version (no FMA) must not change a bit. Head sizes 16 and 32 take
// the compile-time paths, 12 the run-time one.
TEST(DeformableAttention, FusedForwardIsBitExactForEveryHeadSize) {
  torch::NoGradGuard ng;
  const std::vector<std::pair<int64_t, int64_t>> shapes{{9, 11}, {5, 6}};
  for (const int64_t D : {12, 16, 32}) {
    torch::manual_seed(D);
    const int64_t B = 1, M = 2, L = 2, P = 3, Lq = 40, Lin = 99 + 30;
    const auto value = torch::randn({B, Lin, M, D});
    const auto loc = torch::rand({B, Lq, M, L, P, 2}) * 1.2 - 0.1;  // some corners outside
    const auto w = torch::rand({B, Lq, M, L, P});
    const auto out = MSDeformAttnCoreFused(value, shapes, loc, w);
    auto expected = torch::zeros({B, Lq, M * D});
    const auto v = value.accessor<float, 4>();
    const auto lc = loc.accessor<float, 6>();
    const auto wa = w.accessor<float, 5>();
    auto e = expected.accessor<float, 3>();
    for (int64_t q = 0; q < Lq; ++q) {
      for (int64_t m = 0; m < M; ++m) {
        std::vector<float> acc(D, 0.0f);
        int64_t start = 0;
        for (int64_t l = 0; l < L; ++l) {
          const int64_t h = shapes[l].first, wd = shapes[l].second;
          for (int64_t p = 0; p < P; ++p) {
            const float x = lc[0][q][m][l][p][0] * float(wd) - 0.5f;
            const float y = lc[0][q][m][l][p][1] * float(h) - 0.5f;
            const float x0 = std::floor(x), y0 = std::floor(y);
            for (int dy = 0; dy < 2; ++dy) {
              for (int dx = 0; dx < 2; ++dx) {
                const int64_t xi = int64_t(x0) + dx, yi = int64_t(y0) + dy;
                if (xi < 0 || xi >= wd || yi < 0 || yi >= h) continue;
                const float fx = x - x0, fy = y - y0;
                const float wgt = wa[0][q][m][l][p] * (dx ? fx : 1.0f - fx) * (dy ? fy : 1.0f - fy);
                for (int64_t j = 0; j < D; ++j) acc[j] += wgt * v[0][start + yi * wd + xi][m][j];
              }
            }
          }
          start += h * wd;
        }
        for (int64_t j = 0; j < D; ++j) e[0][q][m * D + j] = acc[j];
      }
    }
    EXPECT_TRUE(torch::equal(out, expected))
        << "D " << D << ": max difference " << (out - expected).abs().max().item<float>();
  }
}

// Without autograd on the CPU, the descriptor fusion (FuseLevelsCpu) and the detector's
// upsample-and-sum (FuseLevelsCpu with 1 channel) run in one pass each; with autograd the ATen ops do.
// Both paths give the same maps, for a preset with a bypassed level (traqpoint-s) and one
// without (traqpoint-t).
// A channels-last image (what the extractor passes on the CPU) is normalised in one pass of
// our own; an NCHW one by the ATen ops. Both give the same dense output, bit for bit.
TEST(TraqPoint, ChannelsLastInputGivesTheSameDescriptors) {
  torch::manual_seed(5);
  TraqPoint model(ModelConfig::Preset("traqpoint-s"));
  model->eval();
  torch::NoGradGuard ng;
  const auto img = torch::rand({1, 3, 64, 96});
  const auto planar = model->Describe(img, true);
  const auto cl = model->Describe(img.contiguous(torch::MemoryFormat::ChannelsLast), true);
  EXPECT_TRUE(torch::equal(planar.descriptors, cl.descriptors));
  EXPECT_TRUE(torch::equal(model->DetectorLogits(img),
                           model->DetectorLogits(img.contiguous(torch::MemoryFormat::ChannelsLast))));
}

TEST(TraqPoint, InferenceKernelsEqualTheAutogradPath) {
  for (const char* preset : {"traqpoint-s", "traqpoint-t"}) {
    torch::manual_seed(11);
    TraqPoint model(ModelConfig::Preset(preset));
    model->eval();
    const auto img = torch::rand({2, 3, 64, 96});
    torch::Tensor desc_grad, logits_grad;
    {
      torch::AutoGradMode grad(true);
      desc_grad = model->Describe(img).descriptors.detach();
      logits_grad = model->DetectorLogits(img).detach();
    }
    torch::NoGradGuard no_grad;
    const auto desc = model->Describe(img).descriptors;
    const auto logits = model->DetectorLogits(img);
    ASSERT_EQ(desc.sizes(), desc_grad.sizes()) << preset;
    EXPECT_TRUE(desc.is_contiguous()) << preset;
    EXPECT_LT((desc - desc_grad).abs().max().item<float>(), 1e-5) << preset;
    ASSERT_EQ(logits.sizes(), logits_grad.sizes()) << preset;
    EXPECT_LT((logits - logits_grad).abs().max().item<float>(), 1e-5) << preset;
  }
}

TEST(Detector, GlobalLogSoftmaxNormalisesOverAllPixels) {
  auto logits = torch::randn({2, 1, 8, 6});
  auto lp = GlobalLogSoftmax(logits);
  auto sums = lp.exp().flatten(1).sum(1);
  EXPECT_LT((sums - 1).abs().max().item<float>(), 1e-5);
}

// The detector folds BatchNorm in eval mode and applies the policy head before upsampling;
// both are exact rewrites of the reference formulation computed here step by step.
// A detector with seeded random BatchNorm statistics (so that folding them matters) and,
// when `weight_std` > 0, random weights of that spread.
Detector RandomDetector(uint64_t seed, double weight_std) {
  torch::manual_seed(seed);
  Detector det(DetectorConfig{});
  torch::NoGradGuard ng;
  for (auto& b : det->buffers())
    if (b.scalar_type() == torch::kFloat32) b.uniform_(0.5, 1.5);
  if (weight_std > 0)
    for (auto& p : det->parameters()) p.normal_(0.0, weight_std);
  return det;
}

TEST(Detector, FastPathEqualsReferenceFormulation) {
  Detector det = RandomDetector(11, 0.3);
  auto naive = [&](const torch::Tensor& x) {
    namespace F = torch::nn::functional;
    auto b1 = det->block1;
    auto x1 = torch::relu(b1->bn2(b1->conv2(torch::relu(b1->bn1(b1->conv1(x))))));
    auto res = [](ResBlock& b, const torch::Tensor& in) {
      auto y = torch::relu(b->bn1(b->conv1(in)));
      return torch::relu(b->bn2(b->conv2(y)) + b->downsample(in));
    };
    auto x2 = res(det->block2, torch::max_pool2d(x1, 2, 2));
    auto x3 = res(det->block3, torch::max_pool2d(x2, 4, 4));
    auto x4 = res(det->block4, torch::max_pool2d(x3, 4, 4));
    auto up = [&](const torch::Tensor& t) {
      return F::interpolate(t, F::InterpolateFuncOptions()
                                   .size(std::vector<int64_t>{x.size(2), x.size(3)})
                                   .mode(torch::kBilinear)
                                   .align_corners(true));
    };
    return det->policy_head(torch::cat({torch::relu(det->conv1(x1)), up(torch::relu(det->conv2(x2))),
                                        up(torch::relu(det->conv3(x3))),
                                        up(torch::relu(det->conv4(x4)))},
                                       1));
  };
  auto img = torch::rand({2, 3, 64, 96});
  for (bool train : {false, true}) {
    det->train(train);
    torch::NoGradGuard ng;
    auto a = det->forward(img), b = naive(img);
    EXPECT_LT((a - b).abs().max().item<float>(), 1e-4 * (1 + b.abs().max().item<float>()))
        << "train=" << train;
  }
}

// shift_average (ours): the full-resolution block and its logits once, plus the mean of the
// pooled levels' logits computed from that block's output and from its copies moved 1 px
// right, down and both (each shifted back); the last row and column average the phases that
// saw them.
TEST(Detector, ShiftAverageIsTheMeanOfTheFourOnePixelPhasesByHand) {
  Detector det = RandomDetector(13, 0.3);
  det->eval();
  const int64_t h = 64, w = 96;
  const auto img = torch::rand({1, 3, h, w});
  torch::NoGradGuard ng;
  const auto plain = det->forward(img);
  const auto x1 = det->FullResolution(img);
  const auto s1 = det->FullResolutionLogits(x1);
  EXPECT_TRUE(torch::allclose(det->CoarseLogits(x1, s1), plain));  // forward_once's stages
  det->shift_average = true;
  const auto avg = det->forward(img);
  ASSERT_EQ(avg.sizes(), plain.sizes());
  // Phase (dy, dx) by hand: row / column 0 repeated, the last dropped.
  const auto zero = torch::zeros_like(s1);
  auto phase = [&](int dy, int dx) {
    auto m = x1.contiguous().clone();
    if (dx) m.slice(3, 1, w).copy_(m.clone().slice(3, 0, w - 1));
    if (dy) m.slice(2, 1, h).copy_(m.clone().slice(2, 0, h - 1));
    return det->CoarseLogits(m.contiguous(torch::MemoryFormat::ChannelsLast), zero);
  };
  const auto c00 = phase(0, 0), c01 = phase(0, 1), c10 = phase(1, 0), c11 = phase(1, 1);
  for (const auto& [y, x] : std::vector<std::pair<int, int>>{{0, 0}, {5, 7}, {31, 50}, {62, 94}}) {
    const double by_hand = (s1[0][0][y][x] + (c00[0][0][y][x] + c01[0][0][y][x + 1] +
                                              c10[0][0][y + 1][x] + c11[0][0][y + 1][x + 1]) /
                                                 4)
                               .item<double>();
    EXPECT_NEAR(avg[0][0][y][x].item<double>(), by_hand, 1e-5 * (1 + std::abs(by_hand)));
  }
  // The last column: the phases moved right do not see it; the last pixel only phase (0, 0).
  const double last_col =
      (s1[0][0][10][w - 1] + (c00[0][0][10][w - 1] + c10[0][0][11][w - 1]) / 2).item<double>();
  EXPECT_NEAR(avg[0][0][10][w - 1].item<double>(), last_col, 1e-5 * (1 + std::abs(last_col)));
  const double corner = plain[0][0][h - 1][w - 1].item<double>();
  EXPECT_NEAR(avg[0][0][h - 1][w - 1].item<double>(), corner, 1e-5 * (1 + std::abs(corner)));
  EXPECT_GT((avg - plain).abs().max().item<double>(), 1e-3);  // it is not the plain pass
  // Without autograd the phases are fused in one CPU pass (ShiftAveragedFuseCpu); with it the
  // ATen ops compute the same map.
  {
    torch::GradMode::set_enabled(true);
    const auto aten = det->forward(img).detach();
    torch::GradMode::set_enabled(false);
    EXPECT_LT((aten - avg).abs().max().item<double>(), 1e-5 * (1 + avg.abs().max().item<double>()));
  }
  // Gradients reach the weights through all four phases (training with the averaged map).
  torch::GradMode::set_enabled(true);
  det->train();
  det->zero_grad();
  const auto batch = torch::rand({2, 3, 64, 64});
  det->forward(batch).sum().backward();
  EXPECT_GT(det->block1->conv1->weight.grad().abs().sum().item<double>(), 0.0);
  EXPECT_GT(det->block2->conv1->weight.grad().abs().sum().item<double>(), 0.0);
  torch::GradMode::set_enabled(false);
}

// The CPU inference kernels (the per-level heads, the four shifted poolings in one pass, the
// fusions) compute what the ATen ops compute, at the channel counts of the traqpoint-s preset
// (also -t's), where every kernel applies, and at the default ones, where some do not.
TEST(Detector, InferenceKernelsEqualAtenAtPresetSizes) {
  for (const auto& preset : {"traqpoint-s", ""}) {
    torch::manual_seed(21);
    const DetectorConfig cfg =
        *preset ? ModelConfig::Preset(preset).detector : DetectorConfig{};
    Detector det(cfg);
    {
      torch::NoGradGuard ng;
      for (auto& b : det->buffers())
        if (b.scalar_type() == torch::kFloat32) b.uniform_(0.5, 1.5);
      for (auto& p : det->parameters()) p.normal_(0.0, 0.3);
    }
    det->eval();
    const auto img = torch::rand({2, 3, 64, 96});
    for (const bool average : {false, true}) {
      det->shift_average = average;
      torch::Tensor fast;
      {
        torch::NoGradGuard ng;
        fast = det->forward(img);
      }
      const auto aten = det->forward(img).detach();  // autograd on: the ATen ops throughout
      ASSERT_EQ(fast.sizes(), aten.sizes());
      EXPECT_LT((fast - aten).abs().max().item<double>(),
                1e-5 * (1 + aten.abs().max().item<double>()))
          << (*preset ? preset : "default") << " shift_average " << average;
    }
  }
}

TEST(ModelConfig, ShiftAverageIsWrittenOnlyWhenOn) {
  ModelConfig c = ModelConfig::Preset("traqpoint-s");
  EXPECT_FALSE(c.ToJson()["detector"].contains("shift_average"));
  c.detector.shift_average = true;
  const Json j = c.ToJson();
  EXPECT_TRUE(j["detector"]["shift_average"].get<bool>());
  EXPECT_TRUE(ModelConfig::FromJson(Json::parse(j.dump())).detector.shift_average);
  Json bad = j;
  bad["detector"]["shift_average"] = "yes";
  EXPECT_THROW(ModelConfig::FromJson(bad), Error);
  // The model built from it averages.
  EXPECT_TRUE(TraqPoint(c)->detector()->shift_average);
}

// The edge test of extraction (DetectorConfig::edge_ratio / edge_step) travels in the file's
// config only when on, and a bad value names the field.
TEST(ModelConfig, EdgeRatioIsWrittenOnlyWhenOnAndChecked) {
  ModelConfig c = ModelConfig::Preset("traqpoint-s");
  EXPECT_FALSE(c.ToJson()["detector"].contains("edge_ratio"));
  EXPECT_FALSE(c.ToJson()["detector"].contains("edge_step"));
  c.detector.edge_ratio = 10;
  c.detector.edge_step = 3;
  const Json j = c.ToJson();
  const ModelConfig back = ModelConfig::FromJson(Json::parse(j.dump()));
  EXPECT_EQ(back.detector.edge_ratio, 10.0f);
  EXPECT_EQ(back.detector.edge_step, 3);
  for (const Json& v : {Json(0.5), Json(-2), Json("x")}) {
    Json bad = j;
    bad["detector"]["edge_ratio"] = v;
    try {
      ModelConfig::FromJson(bad);
      ADD_FAILURE() << v.dump();
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("edge_ratio"), std::string::npos) << e.what();
    }
  }
  Json bad = j;
  bad["detector"]["edge_step"] = 0;
  EXPECT_THROW(ModelConfig::FromJson(bad), Error);
}

TEST(ModelConfig, CornerWindowIsWrittenOnlyWhenOnAndChecked) {
  ModelConfig c = ModelConfig::Preset("traqpoint-s");
  EXPECT_FALSE(c.ToJson()["detector"].contains("corner_window"));
  c.detector.corner_window = 3;
  const Json j = c.ToJson();
  EXPECT_EQ(ModelConfig::FromJson(Json::parse(j.dump())).detector.corner_window, 3);
  for (const Json& v : {Json(-1), Json(9), Json("x")}) {
    Json bad = j;
    bad["detector"]["corner_window"] = v;
    try {
      ModelConfig::FromJson(bad);
      ADD_FAILURE() << v.dump();
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("corner_window"), std::string::npos) << e.what();
    }
  }
}

// Stage 2 with frozen BatchNorm trains the detector in train mode with its BatchNorm layers
// in eval mode: that path must compute the map extraction computes, to the bit, and its
// gradients must match the NCHW path's.
TEST(Detector, FrozenBatchNormTrainingComputesTheExtractionMapExactly) {
  Detector det = RandomDetector(12, 0.0);
  const auto img = torch::rand({2, 3, 64, 96});
  det->eval();
  torch::Tensor extraction;
  {
    torch::NoGradGuard ng;
    extraction = det->forward(img);
  }
  det->train();
  for (auto& m : det->modules())
    if (auto* bn = m->as<torch::nn::BatchNorm2dImpl>()) bn->eval();
  auto grads = [&](bool channels_last) {
    det->channels_last_with_running_stats = channels_last;
    det->zero_grad();
    const auto y = det->forward(img);
    (y * y).mean().backward();
    std::vector<torch::Tensor> g;
    for (const auto& p : det->parameters()) g.push_back(p.grad().clone());
    return std::make_pair(y.detach(), g);
  };
  const auto [fast, g_fast] = grads(true);
  const auto [nchw, g_nchw] = grads(false);
  EXPECT_TRUE(torch::equal(fast, extraction));
  EXPECT_TRUE(torch::allclose(nchw, extraction, 1e-4, 1e-5));
  ASSERT_EQ(g_fast.size(), g_nchw.size());
  for (size_t i = 0; i < g_fast.size(); ++i)
    EXPECT_TRUE(torch::allclose(g_fast[i], g_nchw[i], 1e-3, 1e-6)) << "parameter " << i;
  det->channels_last_with_running_stats = true;
}

void ExpectShapes(const std::string& preset, int64_t h, int64_t w) {
  torch::NoGradGuard no_grad;
  const ModelConfig cfg = ModelConfig::Preset(preset);
  TraqPoint model(cfg);
  model->eval();
  auto img = torch::rand({2, 3, h, w});
  auto dbg = model->DescribeDebug(img);
  const auto& dims = cfg.backbone.dims;
  ASSERT_EQ(dbg.backbone_levels.size(), dims.size());
  for (size_t l = 0; l < dims.size(); ++l) {
    const int64_t s = int64_t(4) << l;
    EXPECT_EQ(dbg.backbone_levels[l].sizes(), (std::vector<int64_t>{2, dims[l], h / s, w / s}))
        << preset << " level " << l;
  }
  const int d = cfg.encoder.d_model;
  ASSERT_EQ(int(dbg.srcs.size()), cfg.encoder.num_levels);
  int64_t total = 0;
  const int bypass = cfg.encoder.bypass_levels;
  ASSERT_EQ(int(dbg.pos.size()), cfg.encoder.num_levels - bypass);
  for (int l = 0; l < cfg.encoder.num_levels; ++l) {
    const int64_t s = int64_t(4) << l;
    const int64_t hl = (h + s - 1) / s, wl = (w + s - 1) / s;
    EXPECT_EQ(dbg.srcs[l].sizes(), (std::vector<int64_t>{2, d, hl, wl})) << preset << " " << l;
    if (l < bypass) continue;  // projected only, not attended
    EXPECT_EQ(dbg.pos[l - bypass].sizes(), (std::vector<int64_t>{1, d, hl, wl}));
    EXPECT_EQ(dbg.level_start_index[l - bypass], total);
    total += hl * wl;
  }
  EXPECT_EQ(dbg.encoder_out.sizes(), (std::vector<int64_t>{2, total, d}));
  EXPECT_EQ(dbg.dense.descriptors.sizes(),
            (std::vector<int64_t>{2, cfg.descriptor_dim, h / 4, w / 4}));
  EXPECT_EQ(dbg.dense.matchability.sizes(), (std::vector<int64_t>{2, 1, h / 4, w / 4}));
  EXPECT_GE(dbg.dense.matchability.min().item<float>(), 0.f);
  EXPECT_LE(dbg.dense.matchability.max().item<float>(), 1.f);
  EXPECT_TRUE(torch::isfinite(dbg.dense.descriptors).all().item<bool>());
  // Eval mode: dropout is off, so the output is deterministic.
  auto again = model->Describe(img);
  EXPECT_TRUE(torch::equal(again.descriptors, dbg.dense.descriptors));
  auto logits = model->DetectorLogits(img);
  EXPECT_EQ(logits.sizes(), (std::vector<int64_t>{2, 1, h, w}));
  EXPECT_THROW(model->DetectorLogits(torch::rand({1, 3, h + 8, w})), Error);
}

// With bypass levels the stride-4 map is the finest projection plus the upsampled encoder
// levels; rebuilt here from the intermediates, in NCHW, independently of the fast path.
TEST(TraqPoint, BypassedLevelIsSummedIntoTheFusion) {
  torch::manual_seed(0);
  const auto cfg = ModelConfig::Preset("traqpoint-s");
  ASSERT_EQ(cfg.encoder.bypass_levels, 1);
  TraqPoint model(cfg);
  model->eval();
  torch::NoGradGuard no_grad;
  const auto dbg = model->DescribeDebug(torch::rand({1, 3, 64, 96}));
  const int64_t d = cfg.encoder.d_model, h4 = 16, w4 = 24;
  torch::Tensor expected = dbg.srcs[0].contiguous();
  for (size_t l = 0; l < dbg.spatial_shapes.size(); ++l) {
    const auto [h, w] = dbg.spatial_shapes[l];
    const auto m = dbg.encoder_out.narrow(1, dbg.level_start_index[l], h * w)
                       .transpose(1, 2)
                       .reshape({1, d, h, w})
                       .contiguous();
    expected = expected + torch::nn::functional::interpolate(
                              m, torch::nn::functional::InterpolateFuncOptions()
                                     .size(std::vector<int64_t>{h4, w4})
                                     .mode(torch::kBilinear)
                                     .align_corners(true));
  }
  EXPECT_TRUE(torch::allclose(dbg.dense.descriptors, expected, 1e-5, 1e-5));
  // The encoder attends over strides 8, 16, 32 only.
  ASSERT_EQ(dbg.spatial_shapes.size(), 3u);
  EXPECT_EQ(dbg.spatial_shapes[0], (std::pair<int64_t, int64_t>{8, 12}));
}

TEST(TraqPoint, ShapesSmallPresets) {
  ExpectShapes("traqpoint-s", 64, 96);
  ExpectShapes("traqpoint-t", 64, 96);
}

TEST(TraqPoint, ShapesResNet50Preset) { ExpectShapes("traqpoint-b-resnet50", 64, 64); }

TEST(TraqPoint, ShapesBasePresetTinyInput) { ExpectShapes("traqpoint-b", 32, 64); }

TEST(TraqPoint, DetectorTrainsWithFrozenDescriptor) {
  TraqPoint model(ModelConfig::Preset("traqpoint-t"));
  model->train();
  model->FreezeDescriptor();
  auto img = torch::rand({2, 3, 64, 64});
  auto lp = GlobalLogSoftmax(model->DetectorLogits(img));
  lp.index({torch::indexing::Slice(), 0, 10, 10}).sum().backward();
  for (const auto& p : model->detector()->parameters()) {
    ASSERT_TRUE(p.grad().defined());
  }
  for (const auto& p : model->descriptor()->parameters()) EXPECT_FALSE(p.requires_grad());
}

fs::path SharedParityDir() {
  if (const char* env = std::getenv("TRAQPOINT_SHARED")) return fs::path(env) / "parity";
  return fs::path(TRAQPOINT_SOURCE_DIR) / ".." / "shared" / "parity";
}

TEST(TraqPoint, BaseKeysAndShapesEqualTheReferenceStateDict) {
  const fs::path keys = SharedParityDir() / "official_base_keys.json";
  if (!fs::exists(keys)) GTEST_SKIP() << "no " << keys;
  const Json ref = ReadJsonFile(keys);
  TraqPoint model(ModelConfig::Preset("traqpoint-b"));
  const auto named = NamedStateTensors(*model);
  std::map<std::string, std::vector<int64_t>> ours;
  for (const auto& [k, t] : named) ours[k] = t.sizes().vec();
  const auto& entries = ref.at("entries");
  ASSERT_EQ(named.size(), entries.size());
  size_t i = 0;
  for (const auto& e : entries) {
    const std::string key = e.at("key");
    ASSERT_TRUE(ours.count(key)) << "missing " << key;
    EXPECT_EQ(ours[key], e.at("shape").get<std::vector<int64_t>>()) << key;
    EXPECT_EQ(named[i].first, key) << "order differs at " << i;
    ++i;
  }
  EXPECT_EQ(CountParameters(*model), ref.at("counts").at("parameters_unique_numel").get<int64_t>());
  // dino.norm and dino.norms.3 are one tensor under two keys.
  std::map<std::string, torch::Tensor> by_name(named.begin(), named.end());
  EXPECT_EQ(by_name["descriptor.backbone.0.dino.norm.weight"].data_ptr(),
            by_name["descriptor.backbone.0.dino.norms.3.weight"].data_ptr());
}

}  // namespace
}  // namespace traqpoint
