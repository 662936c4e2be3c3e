// Keypoint branch: the policy network (RDD/ALIKE-style multi-scale conv net, logits at full
// resolution).
#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "traqpoint/model/modules.h"
#include "traqpoint/util/check.h"

namespace traqpoint {
namespace nn = torch::nn;
namespace F = torch::nn::functional;

namespace {
nn::Conv2d Conv3x3(int in, int out) {
  return nn::Conv2d(nn::Conv2dOptions(in, out, 3).padding(1).bias(false));
}
nn::Conv2d Conv1x1(int in, int out, bool bias = false) {
  return nn::Conv2d(nn::Conv2dOptions(in, out, 1).bias(bias));
}
torch::Tensor Upsample(const torch::Tensor& x, int64_t h, int64_t w) {
  return F::interpolate(x, F::InterpolateFuncOptions()
                               .size(std::vector<int64_t>{h, w})
                               .mode(torch::kBilinear)
                               .align_corners(true));
}
// conv -> BatchNorm. In eval mode the BatchNorm is folded into the conv (one pass over the
// full-resolution maps instead of two); in training mode it uses batch statistics.
torch::Tensor ConvBn(const torch::Tensor& x, nn::Conv2d& conv, nn::BatchNorm2d& bn) {
  if (bn->is_training()) return bn(conv(x));
  const double eps = bn->options.eps();
  auto scale = bn->weight * (bn->running_var + eps).rsqrt();
  auto w = conv->weight * scale.view({-1, 1, 1, 1});
  auto b = bn->bias - bn->running_mean * scale;
  return torch::conv2d(x, w, b, conv->options.stride(), 1);
}
// head . relu(W . x) for every pixel of a channels-last map, C -> K -> 1 channels, compile-time
// sizes. 16 pixels at a time are transposed to planes, so the products vectorise over pixels.
template <int C, int K>
__attribute__((target_clones("avx2", "default"))) void PointwiseHeadRange(
    const float* in, const float* weight, const float* head, float* out, int64_t begin,
    int64_t end) {
  constexpr int kBlock = 16;
  float plane[C][kBlock];
  float sum[kBlock];
  for (int64_t p0 = begin; p0 < end; p0 += kBlock) {
    const int n = int(std::min<int64_t>(kBlock, end - p0));
    for (int j = 0; j < kBlock; ++j)
      for (int c = 0; c < C; ++c) plane[c][j] = j < n ? in[(p0 + j) * C + c] : 0.0f;
    for (int j = 0; j < kBlock; ++j) sum[j] = 0.0f;
    for (int k = 0; k < K; ++k) {
      for (int j = 0; j < kBlock; ++j) {
        float z = 0.0f;
        for (int c = 0; c < C; ++c) z += weight[k * C + c] * plane[c][j];
        sum[j] += head[k] * std::max(z, 0.0f);
      }
    }
    std::copy(sum, sum + n, out + p0);
  }
}

// conv2d(relu(conv1x1(x, weight)), head) without autograd for the channel counts of our
// presets (false otherwise: the caller uses the ATen ops). oneDNN runs traqpoint-s's
// full-resolution 4 -> 8 channel 1x1 conv at about 3 GFLOP/s (6 ms of a 55 ms extraction at
// 640x480), a matrix product at 4 GFLOP/s.
bool PointwiseHeadCpu(const torch::Tensor& x, const torch::Tensor& weight,
                      const torch::Tensor& head, torch::Tensor* out) {
  const int64_t B = x.size(0), C = x.size(1), H = x.size(2), W = x.size(3);
  const int64_t K = weight.size(0);
  using Range = void (*)(const float*, const float*, const float*, float*, int64_t, int64_t);
  Range range = nullptr;
  if (C == 4 && K == 8) range = &PointwiseHeadRange<4, 8>;
  if (C == 8 && K == 8) range = &PointwiseHeadRange<8, 8>;
  if (C == 8 && K == 16) range = &PointwiseHeadRange<8, 16>;
  if (C == 16 && K == 8) range = &PointwiseHeadRange<16, 8>;
  if (C == 32 && K == 8) range = &PointwiseHeadRange<32, 8>;
  if (range == nullptr) return false;
  const torch::Tensor px = x.permute({0, 2, 3, 1}).contiguous();  // free: x is channels-last
  const torch::Tensor wc = weight.reshape({K, C}).contiguous();
  const torch::Tensor wh = head.reshape({K}).contiguous();
  *out = torch::empty({B, 1, H, W}, x.options().memory_format(torch::MemoryFormat::Contiguous));
  const float *in = px.data_ptr<float>(), *a = wc.data_ptr<float>(), *hp = wh.data_ptr<float>();
  float* o = out->data_ptr<float>();
  at::parallel_for(0, B * H * W, 8192,
                   [&](int64_t begin, int64_t end) { range(in, a, hp, o, begin, end); });
  return true;
}

// out[i] = max(a[i], b[i]) for n floats, a NaN in either winning (as in ATen's max pooling).
// Written without a branch so that it vectorises; out may be a.
__attribute__((target_clones("avx2", "default"))) void MaxOf(float* out, const float* a,
                                                            const float* b, int64_t n) {
  for (int64_t i = 0; i < n; ++i) {
    const float x = a[i], y = b[i];
    out[i] = ((y > x) | (y != y)) ? y : x;
  }
}

// One level's logits conv2d(relu(conv(x)), head), the full-resolution level included: the
// CPU kernel where it applies (no autograd, channels-last float, a preset's channel counts),
// the ATen ops otherwise.
torch::Tensor LevelLogits(const torch::Tensor& x, nn::Conv2d& conv, const torch::Tensor& head) {
  torch::Tensor out;
  if (!torch::GradMode::is_enabled() && x.device().is_cpu() && x.scalar_type() == torch::kFloat &&
      !conv->bias.defined() && x.is_contiguous(torch::MemoryFormat::ChannelsLast) &&
      PointwiseHeadCpu(x, conv->weight, head, &out))
    return out;
  return torch::conv2d(conv(x).relu_(), head);
}

// The shift-averaged detector's four 2x2 poolings of a channels-last CPU float map x
// [B,C,H,W] (H, W even) without autograd, in one pass: phase p = 2 dy + dx is the pooling of
// x moved dy px down and dx px right, i.e. out_p[i][j] = the max of x over rows 2i - dy,
// 2i - dy + 1 and columns 2j - dx, 2j - dx + 1 that lie in the map (NaN wins, as in ATen).
// The same values as the padded-buffer path of DetectorImpl::forward, without the buffer,
// its -inf fill (a strided column) and three max ops per phase.
std::vector<torch::Tensor> ShiftedPoolsCpu(const torch::Tensor& x) {
  const int64_t B = x.size(0), C = x.size(1), H = x.size(2), W = x.size(3);
  const int64_t Ho = H / 2, Wo = W / 2;
  const auto opts = x.options().memory_format(torch::MemoryFormat::ChannelsLast);
  std::vector<torch::Tensor> out;
  for (int p = 0; p < 4; ++p) out.push_back(torch::empty({B, C, Ho, Wo}, opts));
  const float* in = x.data_ptr<float>();
  float* o[4];
  for (int p = 0; p < 4; ++p) o[p] = out[p].data_ptr<float>();
  at::parallel_for(0, B * Ho, 1, [&](int64_t begin, int64_t end) {
    // Per output row and dy: vmax = the max of the phase's two input rows (one row for the
    // first output row moved down), then hmax[k] = the max of vmax's columns k and k + 1.
    std::vector<float> vbuf(size_t(W * C)), hmax(size_t((W - 1) * C));
    for (int64_t row = begin; row < end; ++row) {
      const int64_t b = row / Ho, i = row % Ho;
      for (int64_t dy = 0; dy < 2; ++dy) {
        const int64_t r0 = 2 * i - dy;
        const float* vmax = in + b * H * W * C;  // row 0 alone when r0 = -1
        if (r0 >= 0) {
          const float* lo = in + (b * H + r0) * W * C;
          MaxOf(vbuf.data(), lo, lo + W * C, W * C);
          vmax = vbuf.data();
        }
        MaxOf(hmax.data(), vmax, vmax + C, (W - 1) * C);
        for (int64_t dx = 0; dx < 2; ++dx) {
          float* dst = o[2 * dy + dx] + (b * Ho + i) * Wo * C;
          for (int64_t j = 0; j < Wo; ++j) {  // columns 2j - dx and 2j - dx + 1
            const int64_t c0 = 2 * j - dx;
            const float* src = c0 >= 0 ? hmax.data() + c0 * C : vmax;  // column 0 alone
            std::memcpy(dst + j * C, src, sizeof(float) * size_t(C));
          }
        }
      }
    }
  });
  return out;
}

}  // namespace

// k x k max pooling with stride k (no padding, floor) of a channels-last CPU float map
// without autograd: ATen's channels-last kernel vectorises over channels, and the detector
// has 4-16 of them, so its full-resolution pool cost 2.4 ms of an extraction. Same values as
// torch::max_pool2d, NaN included (a NaN in the window wins, as in ATen).
torch::Tensor MaxPoolStride(const torch::Tensor& x, int64_t k) {
  if (torch::GradMode::is_enabled() || !x.device().is_cpu() ||
      x.scalar_type() != torch::kFloat || !x.is_contiguous(torch::MemoryFormat::ChannelsLast))
    return torch::max_pool2d(x, k, k);
  const int64_t B = x.size(0), C = x.size(1), H = x.size(2), W = x.size(3);
  const int64_t Ho = H / k, Wo = W / k;
  auto out = torch::empty({B, C, Ho, Wo}, x.options().memory_format(torch::MemoryFormat::ChannelsLast));
  const float* in = x.data_ptr<float>();
  float* o = out.data_ptr<float>();
  at::parallel_for(0, B * Ho, 1, [&](int64_t begin, int64_t end) {
    // Per output row: the max over its k input rows, then over each k columns (a running max
    // over columns c .. c + d, d = 1 .. k - 1, read at c = k xo).
    std::vector<float> vmax(size_t(W * C)), hmax(size_t(W * C));
    for (int64_t row = begin; row < end; ++row) {
      const int64_t b = row / Ho, yo = row % Ho;
      const float* first = in + (b * H + yo * k) * W * C;
      std::copy(first, first + W * C, vmax.data());
      for (int64_t dy = 1; dy < k; ++dy)
        MaxOf(vmax.data(), vmax.data(), first + dy * W * C, W * C);
      std::copy(vmax.begin(), vmax.end(), hmax.begin());
      for (int64_t dx = 1; dx < k; ++dx)
        MaxOf(hmax.data(), hmax.data(), vmax.data() + dx * C, (W - dx) * C);
      float* dst = o + (b * Ho + yo) * Wo * C;
      for (int64_t xo = 0; xo < Wo; ++xo)
        std::memcpy(dst + xo * C, hmax.data() + xo * k * C, sizeof(float) * size_t(C));
    }
  });
  return out;
}

ConvBlockImpl::ConvBlockImpl(int in_ch, int out_ch) {
  conv1 = register_module("conv1", Conv3x3(in_ch, out_ch));
  bn1 = register_module("bn1", nn::BatchNorm2d(out_ch));
  conv2 = register_module("conv2", Conv3x3(out_ch, out_ch));
  bn2 = register_module("bn2", nn::BatchNorm2d(out_ch));
}

torch::Tensor ConvBlockImpl::forward(const torch::Tensor& x) {
  // ReLUs in place: conv and BatchNorm backward do not need their outputs.
  auto y = ConvBn(x, conv1, bn1).relu_();
  return ConvBn(y, conv2, bn2).relu_();
}

ResBlockImpl::ResBlockImpl(int in_ch, int out_ch) {
  conv1 = register_module("conv1", Conv3x3(in_ch, out_ch));
  bn1 = register_module("bn1", nn::BatchNorm2d(out_ch));
  conv2 = register_module("conv2", Conv3x3(out_ch, out_ch));
  bn2 = register_module("bn2", nn::BatchNorm2d(out_ch));
  downsample = register_module("downsample", Conv1x1(in_ch, out_ch, /*bias=*/true));
}

torch::Tensor ResBlockImpl::forward(const torch::Tensor& x) {
  auto y = ConvBn(x, conv1, bn1).relu_();
  y = ConvBn(y, conv2, bn2);
  return (y + downsample(x)).relu_();
}

DetectorImpl::DetectorImpl(const DetectorConfig& cfg) {
  const auto& c = cfg.block_dims;
  THROW_CHECK_EQ(c.size(), size_t(4));
  block1 = register_module("block1", ConvBlock(3, c[0]));
  block2 = register_module("block2", ResBlock(c[0], c[1]));
  block3 = register_module("block3", ResBlock(c[1], c[2]));
  block4 = register_module("block4", ResBlock(c[2], c[3]));
  conv1 = register_module("conv1", Conv1x1(c[0], cfg.head_dim));
  conv2 = register_module("conv2", Conv1x1(c[1], cfg.head_dim));
  conv3 = register_module("conv3", Conv1x1(c[2], cfg.head_dim));
  conv4 = register_module("conv4", Conv1x1(c[3], cfg.head_dim));
  policy_head = register_module("policy_head", Conv1x1(4 * cfg.head_dim, 1));
  shift_average = cfg.shift_average;
}

torch::Tensor DetectorImpl::forward(const torch::Tensor& rgb01) {
  if (!shift_average) return forward_once(rgb01);
  const int64_t h = rgb01.size(2), w = rgb01.size(3);
  // The full-resolution block and its head are shift-equivariant (stride-1 convolutions), so
  // they run once; only the pooled levels see the four phases. Phase (dy, dx) is the block's
  // output moved dy px down and dx px right (its first row / column repeated, the last
  // dropped): its coarse logit at (y + dy, x + dx) belongs to pixel (y, x). Its 2x2 pooling
  // reads every other row and column of the output padded by one row and column in front,
  // starting at row 1 - dy and column 1 - dx. Each pixel averages the phases that saw
  // it: all four but in the last row and column.
  const auto x1 = FullResolution(rgb01);
  const auto s1 = FullResolutionLogits(x1);
  const bool fused = !torch::GradMode::is_enabled() && s1.device().is_cpu() &&
                     s1.scalar_type() == torch::kFloat;
  const bool channels_last = x1.is_contiguous(torch::MemoryFormat::ChannelsLast);
  std::vector<std::vector<torch::Tensor>> levels;  // phase p = 2 dy + dx: {s2, s3, s4}
  if (fused && channels_last) {
    // Without autograd on the CPU: the four poolings in one pass.
    for (const auto& pooled : ShiftedPoolsCpu(x1)) levels.push_back(PooledLevels(pooled));
  } else {
    // A repeated row or column changes no 2x2 max, so -inf pads as well as repetition does
    // (and filling a buffer is cheaper than torch's padding of a channels-last map).
    auto padded = torch::empty({x1.size(0), x1.size(1), h + 1, w + 1},
                               x1.options().memory_format(x1.suggest_memory_format()));
    padded.slice(2, 0, 1).fill_(-std::numeric_limits<float>::infinity());
    padded.slice(3, 0, 1).fill_(-std::numeric_limits<float>::infinity());
    padded.slice(2, 1).slice(3, 1).copy_(x1);
    for (int64_t dy = 0; dy < 2; ++dy) {
      for (int64_t dx = 0; dx < 2; ++dx) {
        auto at = [&](int64_t r, int64_t c) {  // rows r, r+2, ... and columns c, c+2, ...
          return padded.slice(2, r, r + h - 1, 2).slice(3, c, c + w - 1, 2);
        };
        const int64_t r = 1 - dy, c = 1 - dx;
        auto pooled = torch::max(torch::max(at(r, c), at(r, c + 1)),
                                 torch::max(at(r + 1, c), at(r + 1, c + 1)));
        levels.push_back(PooledLevels(pooled.contiguous(
            channels_last ? torch::MemoryFormat::ChannelsLast : torch::MemoryFormat::Contiguous)));
      }
    }
  }
  // Without autograd on the CPU, the shift-back, the upsampling and the mean are one pass.
  if (fused) return ShiftAveragedFuseCpu(s1, levels);  // it makes every map contiguous
  torch::Tensor sum, count;
  for (int64_t p = 0; p < 4; ++p) {
    const int64_t dy = p / 2, dx = p % 2;
    const auto& l = levels[p];
    const auto up = Upsample(l[0], h, w) + Upsample(l[1], h, w) + Upsample(l[2], h, w);
    // Shifted back, zeros where the phase did not see the pixel.
    const auto back = F::pad(up.slice(2, dy, h).slice(3, dx, w), F::PadFuncOptions({0, dx, 0, dy}));
    const auto seen = F::pad(torch::ones({1, 1, h - dy, w - dx}, s1.options().requires_grad(false)),
                             F::PadFuncOptions({0, dx, 0, dy}));
    sum = p == 0 ? back : sum + back;
    count = p == 0 ? seen : count + seen;
  }
  return (s1 + sum / count).contiguous();
}

torch::Tensor DetectorImpl::forward_once(const torch::Tensor& rgb01) {
  const auto x1 = FullResolution(rgb01);
  return CoarseLogits(x1, FullResolutionLogits(x1));
}

torch::Tensor DetectorImpl::FullResolution(const torch::Tensor& rgb01) {
  const int64_t h = rgb01.size(2), w = rgb01.size(3);
  THROW_CHECK(h % 32 == 0 && w % 32 == 0, "detector input must be a multiple of 32, got ", h,
              "x", w);
  // Channels-last whenever BatchNorm uses its running statistics (inference, and stage 2
  // with frozen BatchNorm: the same numerics as extraction): oneDNN's convolutions with few
  // channels are 2-2.5x faster in it. With batch statistics (train-mode BatchNorm) it stays
  // NCHW, whose statistics match the reference to 3e-6 (channels-last reduces in another
  // order: 8e-5).
  const bool batch_statistics =
      is_training() && (block1->bn1->is_training() || !channels_last_with_running_stats);
  return block1(batch_statistics ? rgb01 : rgb01.contiguous(torch::MemoryFormat::ChannelsLast));
}

// policy_head(cat(f1, up(f2), up(f3), up(f4))) with a bias-free 1x1 head equals
// sum_k up(W_k * f_k), because bilinear upsampling is linear: applying each slice of the
// head before upsampling moves 1 instead of head_dim channels at full resolution.
torch::Tensor DetectorImpl::FullResolutionLogits(const torch::Tensor& x1) {
  return LevelLogits(x1, conv1, policy_head->weight.chunk(4, 1)[0]);
}

torch::Tensor DetectorImpl::CoarseLogits(const torch::Tensor& x1, const torch::Tensor& s1) {
  return PooledLogits(MaxPoolStride(x1, 2), s1, x1.size(2), x1.size(3));
}

std::vector<torch::Tensor> DetectorImpl::PooledLevels(const torch::Tensor& pooled) {
  auto x2 = block2(pooled);  // stride 2
  auto x3 = block3(MaxPoolStride(x2, 4));  // stride 8
  auto x4 = block4(MaxPoolStride(x3, 4));  // stride 32
  auto wk = policy_head->weight.chunk(4, 1);
  return {LevelLogits(x2, conv2, wk[1]), LevelLogits(x3, conv3, wk[2]),
          LevelLogits(x4, conv4, wk[3])};
}

torch::Tensor DetectorImpl::PooledLogits(const torch::Tensor& pooled, const torch::Tensor& s1,
                                         int64_t h, int64_t w) {
  const auto l = PooledLevels(pooled);
  if (!torch::GradMode::is_enabled() && s1.device().is_cpu() && s1.scalar_type() == torch::kFloat)
    return FuseLevelsCpu({s1.permute({0, 2, 3, 1}), l[0].permute({0, 2, 3, 1}),
                          l[1].permute({0, 2, 3, 1}), l[2].permute({0, 2, 3, 1})},
                         h, w);  // 1 channel: pixel-major is the NCHW layout
  return (s1 + Upsample(l[0], h, w) + Upsample(l[1], h, w) + Upsample(l[2], h, w)).contiguous();
}

}  // namespace traqpoint
