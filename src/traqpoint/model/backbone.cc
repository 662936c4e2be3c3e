// Backbones of the descriptor branch: DINOv3-style ConvNeXt and torchvision-style ResNet.
#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>

#include "traqpoint/model/modules.h"
#include "traqpoint/util/check.h"

namespace traqpoint {
namespace nn = torch::nn;

namespace {
// The fused exact GELU both ways (erf is scalar in this build, so the formula written out
// costs 3x more). Its backward kernel is given a contiguous gradient, the layout it handles.
struct GeluFunction : public torch::autograd::Function<GeluFunction> {
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& x) {
    ctx->save_for_backward({x});
    return torch::gelu(x);
  }
  static torch::autograd::tensor_list backward(torch::autograd::AutogradContext* ctx,
                                               torch::autograd::tensor_list grads) {
    const auto x = ctx->get_saved_variables()[0];
    return {torch::gelu_backward(grads[0].contiguous(), x.contiguous())};
  }
};

// Rows [begin, end) of a layer norm over C channels. Sums in 8 lanes when C is a multiple of
// 8, so that they vectorise.
__attribute__((target_clones("avx2", "default"))) void LayerNormRange(
    const float* x, const float* w, const float* b, float* y, int64_t begin, int64_t end,
    int64_t C, float eps) {
  constexpr int kLanes = 8;
  const bool lanes = C % kLanes == 0;
  for (int64_t r = begin; r < end; ++r) {
    const float* xr = x + r * C;
    float* yr = y + r * C;
    float acc[kLanes] = {0, 0, 0, 0, 0, 0, 0, 0};
    float sum = 0.0f;
    if (lanes) {
      for (int64_t c = 0; c < C; c += kLanes)
        for (int j = 0; j < kLanes; ++j) acc[j] += xr[c + j];
      for (int j = 0; j < kLanes; ++j) sum += acc[j];
    } else {
      for (int64_t c = 0; c < C; ++c) sum += xr[c];
    }
    const float mean = sum / float(C);
    float var = 0.0f;
    if (lanes) {
      for (int j = 0; j < kLanes; ++j) acc[j] = 0.0f;
      for (int64_t c = 0; c < C; c += kLanes)
        for (int j = 0; j < kLanes; ++j) {
          const float d = xr[c + j] - mean;
          acc[j] += d * d;
        }
      for (int j = 0; j < kLanes; ++j) var += acc[j];
    } else {
      for (int64_t c = 0; c < C; ++c) var += (xr[c] - mean) * (xr[c] - mean);
    }
    const float rstd = 1.0f / std::sqrt(var / float(C) + eps);
    for (int64_t c = 0; c < C; ++c) yr[c] = (xr[c] - mean) * rstd * w[c] + b[c];
  }
}
}  // namespace

torch::Tensor LayerNormLast(const torch::Tensor& x, const torch::Tensor& weight,
                            const torch::Tensor& bias, double eps) {
  const int64_t C = x.size(-1);
  const bool grad = torch::GradMode::is_enabled() &&
                    (x.requires_grad() || weight.requires_grad() || bias.requires_grad());
  if (grad || !x.device().is_cpu() || x.scalar_type() != torch::kFloat || !weight.defined() ||
      !bias.defined() || x.stride(-1) != 1 || x.numel() == 0)
    return torch::layer_norm(x, {C}, weight, bias, eps);
  // Rows are dense C-vectors; a permuted channels-last map is contiguous in this view.
  const auto in = x.contiguous();
  const auto w = weight.contiguous(), b = bias.contiguous();
  auto out = torch::empty_like(in);
  const int64_t rows = in.numel() / C;
  const float *xp = in.data_ptr<float>(), *wp = w.data_ptr<float>(), *bp = b.data_ptr<float>();
  float* yp = out.data_ptr<float>();
  at::parallel_for(0, rows, std::max<int64_t>(1, 16384 / C), [&](int64_t begin, int64_t end) {
    LayerNormRange(xp, wp, bp, yp, begin, end, C, float(eps));
  });
  return out;
}

torch::Tensor GeluErf(const torch::Tensor& x) {
  if (!torch::GradMode::is_enabled() || !x.requires_grad()) return torch::gelu(x);
  return GeluFunction::apply(x);
}

LayerNorm2dImpl::LayerNorm2dImpl(int channels, double eps) : eps_(eps) {
  weight = register_parameter("weight", torch::ones({channels}));
  bias = register_parameter("bias", torch::zeros({channels}));
}

torch::Tensor LayerNorm2dImpl::forward(const torch::Tensor& x) {
  // Normalising the channels of NHWC data is a plain layer_norm on the permuted view; with
  // channels-last input that view is contiguous.
  auto y = LayerNormLast(x.permute({0, 2, 3, 1}), weight, bias, eps_);
  return y.permute({0, 3, 1, 2});
}

ConvNeXtBlockImpl::ConvNeXtBlockImpl(int dim, float layer_scale_init) {
  gamma = register_parameter("gamma", torch::full({dim}, double(layer_scale_init)));
  dwconv = register_module(
      "dwconv", nn::Conv2d(nn::Conv2dOptions(dim, dim, 7).padding(3).groups(dim)));
  norm = register_module("norm", nn::LayerNorm(nn::LayerNormOptions({dim}).eps(1e-6)));
  pwconv1 = register_module("pwconv1", nn::Linear(dim, 4 * dim));
  pwconv2 = register_module("pwconv2", nn::Linear(4 * dim, dim));
}

torch::Tensor ConvNeXtBlockImpl::forward(const torch::Tensor& x) {
  auto y = dwconv(x).permute({0, 2, 3, 1});  // NHWC
  y = LinearRows(pwconv2, GeluErf(LinearRows(pwconv1, LayerNormLast(y, norm->weight, norm->bias,
                                                                     norm->options.eps()))));
  y = y * gamma;
  return x + y.permute({0, 3, 1, 2});
}

ConvNeXtImpl::ConvNeXtImpl(const BackboneConfig& cfg) {
  const auto& dims = cfg.dims;
  const int n = int(dims.size());
  for (int i = 0; i < n; ++i) {
    nn::Sequential down;
    if (i == 0) {
      down->push_back(nn::Conv2d(nn::Conv2dOptions(3, dims[0], 4).stride(4)));
      down->push_back(LayerNorm2d(dims[0], 1e-6));
    } else {
      down->push_back(LayerNorm2d(dims[i - 1], 1e-6));
      down->push_back(nn::Conv2d(nn::Conv2dOptions(dims[i - 1], dims[i], 2).stride(2)));
    }
    downsample_layers->push_back(down);
    nn::Sequential stage;
    for (int k = 0; k < cfg.depths[i]; ++k)
      stage->push_back(ConvNeXtBlock(dims[i], cfg.layer_scale_init));
    stages->push_back(stage);
  }
  norm = nn::LayerNorm(nn::LayerNormOptions({dims[n - 1]}).eps(1e-6));
  // DINOv3 keeps identity norms for the inner stages and registers the final LayerNorm
  // twice (norms.<last> and norm): both keys exist in its checkpoints.
  for (int i = 0; i < n - 1; ++i) norms->push_back(nn::Identity());
  norms->push_back(norm);
  register_module("downsample_layers", downsample_layers);
  register_module("stages", stages);
  register_module("norm", norm);  // state_dict order of the reference: norm before norms
  register_module("norms", norms);
  // DINOv3 init: truncated normal (std 0.02, cut at +-2) weights, zero biases, for convs and
  // linears. The cut lies 100 std out, so a normal draw clamped there is the same law.
  torch::NoGradGuard no_grad;
  for (auto& m : modules(/*include_self=*/false)) {
    if (auto* c = m->as<nn::Conv2d>()) {
      nn::init::normal_(c->weight, 0.0, 0.02).clamp_(-2.0, 2.0);
      if (c->bias.defined()) nn::init::zeros_(c->bias);
    } else if (auto* l = m->as<nn::Linear>()) {
      nn::init::normal_(l->weight, 0.0, 0.02).clamp_(-2.0, 2.0);
      nn::init::zeros_(l->bias);
    }
  }
}

std::vector<torch::Tensor> ConvNeXtImpl::forward(const torch::Tensor& input) {
  std::vector<torch::Tensor> out;
  torch::Tensor x = input;
  const size_t n = stages->size();
  for (size_t i = 0; i < n; ++i) {
    x = downsample_layers[i]->as<nn::Sequential>()->forward(x);
    x = stages[i]->as<nn::Sequential>()->forward(x);
    if (i + 1 == n) {
      out.push_back(LayerNormLast(x.permute({0, 2, 3, 1}), norm->weight, norm->bias,
                                  norm->options.eps())
                        .permute({0, 3, 1, 2}));
    } else {
      out.push_back(x);
    }
  }
  return out;
}

FrozenBatchNorm2dImpl::FrozenBatchNorm2dImpl(int channels) {
  weight = register_buffer("weight", torch::ones({channels}));
  bias = register_buffer("bias", torch::zeros({channels}));
  running_mean = register_buffer("running_mean", torch::zeros({channels}));
  running_var = register_buffer("running_var", torch::ones({channels}));
}

torch::Tensor FrozenBatchNorm2dImpl::forward(const torch::Tensor& x) {
  // DETR's formulation (eps 1e-5), always with the stored statistics.
  auto scale = weight * (running_var + 1e-5).rsqrt();
  auto shift = bias - running_mean * scale;
  return x * scale.view({1, -1, 1, 1}) + shift.view({1, -1, 1, 1});
}

BottleneckImpl::BottleneckImpl(int in_ch, int width, int out_ch, int stride) {
  conv1 = register_module("conv1", nn::Conv2d(nn::Conv2dOptions(in_ch, width, 1).bias(false)));
  bn1 = register_module("bn1", FrozenBatchNorm2d(width));
  conv2 = register_module(
      "conv2",
      nn::Conv2d(nn::Conv2dOptions(width, width, 3).stride(stride).padding(1).bias(false)));
  bn2 = register_module("bn2", FrozenBatchNorm2d(width));
  conv3 = register_module("conv3", nn::Conv2d(nn::Conv2dOptions(width, out_ch, 1).bias(false)));
  bn3 = register_module("bn3", FrozenBatchNorm2d(out_ch));
  if (stride != 1 || in_ch != out_ch) {
    downsample = register_module(
        "downsample",
        nn::Sequential(nn::Conv2d(nn::Conv2dOptions(in_ch, out_ch, 1).stride(stride).bias(false)),
                       FrozenBatchNorm2d(out_ch)));
  }
}

torch::Tensor BottleneckImpl::forward(const torch::Tensor& x) {
  auto y = torch::relu(bn1(conv1(x)));
  y = torch::relu(bn2(conv2(y)));
  y = bn3(conv3(y));
  return torch::relu(y + (downsample ? downsample->forward(x) : x));
}

ResNetImpl::ResNetImpl(const BackboneConfig& cfg) {
  conv1 = register_module(
      "conv1", nn::Conv2d(nn::Conv2dOptions(3, 64, 7).stride(2).padding(3).bias(false)));
  bn1 = register_module("bn1", FrozenBatchNorm2d(64));
  int in_ch = 64;
  for (size_t i = 0; i < cfg.dims.size(); ++i) {
    nn::Sequential layer;
    const int out_ch = cfg.dims[i];
    for (int k = 0; k < cfg.depths[i]; ++k) {
      const int stride = (k == 0 && i > 0) ? 2 : 1;
      layer->push_back(Bottleneck(in_ch, out_ch / 4, out_ch, stride));
      in_ch = out_ch;
    }
    layers.push_back(register_module("layer" + std::to_string(i + 1), layer));
  }
  for (auto& m : modules(false))
    if (auto* c = m->as<nn::Conv2d>())
      nn::init::kaiming_normal_(c->weight, 0.0, torch::kFanOut, torch::kReLU);
}

std::vector<torch::Tensor> ResNetImpl::forward(const torch::Tensor& input) {
  auto x = torch::relu(bn1(conv1(input)));
  x = torch::max_pool2d(x, 3, 2, 1);
  std::vector<torch::Tensor> out;
  for (auto& layer : layers) {
    x = layer->forward(x);
    out.push_back(x);
  }
  return out;
}

BackboneImpl::BackboneImpl(const BackboneConfig& cfg) : channels_(cfg.dims) {
  if (cfg.type == "convnext") {
    dino_ = register_module("dino", ConvNeXt(cfg));
  } else {
    body_ = register_module("body", ResNet(cfg));
  }
}

std::vector<torch::Tensor> BackboneImpl::forward(const torch::Tensor& x) {
  return dino_ ? dino_->forward(x) : body_->forward(x);
}

}  // namespace traqpoint
