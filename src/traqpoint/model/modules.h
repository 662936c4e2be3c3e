// Building blocks of the TraqPoint network (libtorch modules), named as in the reference
// checkpoints so that a state_dict loads by name. Included by traqpoint.h; other layers
// normally use only the TraqPoint module.
#pragma once

#include <algorithm>
#include <vector>

#include <torch/torch.h>

#include <vector>

#include "traqpoint/model/config.h"

namespace traqpoint {

// Exact GELU. libtorch 1.13's fused GELU backward is wrong for non-contiguous incoming
// gradients (DESIGN.md section 6), so this one hands it contiguous ones.
// A Linear over the last dimension of a contiguous N-d tensor as one addmm on its rows:
// libtorch 1.13 runs N-d inputs (N > 2) as matmul and then a separate pass adding the bias.
inline torch::Tensor LinearRows(torch::nn::Linear& l, const torch::Tensor& x) {
  if (x.dim() <= 2 || !x.is_contiguous() || !l->bias.defined()) return l(x);
  auto sizes = x.sizes().vec();
  const int64_t k = sizes.back();
  sizes.back() = l->weight.size(0);
  return torch::addmm(l->bias, x.view({-1, k}), l->weight.t()).view(sizes);
}

// torch::dropout(x, p, training), the same masks drawn from the same generator (CPU: one
// fused pass instead of bernoulli_, div_ and mul).
torch::Tensor Dropout(const torch::Tensor& x, double p, bool training);

torch::Tensor GeluErf(const torch::Tensor& x);

// torch::layer_norm(x, {C}, weight, bias, eps) over the last dimension C of x. Without
// autograd, for a CPU float x whose last dimension is dense, one pass per row in our own
// kernel: ATen's is slow for the backbone's 16 channels (1.2 ms of a 40 ms extraction for
// three of them at stride 4).
torch::Tensor LayerNormLast(const torch::Tensor& x, const torch::Tensor& weight,
                            const torch::Tensor& bias, double eps);

// LayerNorm over the channel dimension of an NCHW tensor (ConvNeXt "channels_first").
class LayerNorm2dImpl : public torch::nn::Module {
 public:
  LayerNorm2dImpl(int channels, double eps);
  torch::Tensor forward(const torch::Tensor& x);
  torch::Tensor weight, bias;

 private:
  double eps_;
};
TORCH_MODULE(LayerNorm2d);

// ConvNeXt block: dwconv 7x7 -> LayerNorm (channels last) -> Linear 4x -> GELU -> Linear ->
// layer scale `gamma` -> residual.
class ConvNeXtBlockImpl : public torch::nn::Module {
 public:
  ConvNeXtBlockImpl(int dim, float layer_scale_init);
  torch::Tensor forward(const torch::Tensor& x);
  torch::Tensor gamma;
  torch::nn::Conv2d dwconv{nullptr};
  torch::nn::LayerNorm norm{nullptr};
  torch::nn::Linear pwconv1{nullptr}, pwconv2{nullptr};
};
TORCH_MODULE(ConvNeXtBlock);

// DINOv3-style ConvNeXt. Keys: downsample_layers.*, stages.*, norms.<last>, norm (the same
// LayerNorm as norms.<last>, as in the DINOv3 checkpoint).
class ConvNeXtImpl : public torch::nn::Module {
 public:
  explicit ConvNeXtImpl(const BackboneConfig& cfg);
  // Per-stage outputs [B,dims[i],H/2^(i+2),W/2^(i+2)]; the last one has the final LayerNorm.
  std::vector<torch::Tensor> forward(const torch::Tensor& x);
  torch::nn::ModuleList downsample_layers, stages, norms;
  torch::nn::LayerNorm norm{nullptr};
};
TORCH_MODULE(ConvNeXt);

// BatchNorm with fixed statistics and affine (DETR's FrozenBatchNorm2d: four buffers).
class FrozenBatchNorm2dImpl : public torch::nn::Module {
 public:
  explicit FrozenBatchNorm2dImpl(int channels);
  torch::Tensor forward(const torch::Tensor& x);
  torch::Tensor weight, bias, running_mean, running_var;
};
TORCH_MODULE(FrozenBatchNorm2d);

class BottleneckImpl : public torch::nn::Module {
 public:
  BottleneckImpl(int in_ch, int width, int out_ch, int stride);
  torch::Tensor forward(const torch::Tensor& x);
  torch::nn::Conv2d conv1{nullptr}, conv2{nullptr}, conv3{nullptr};
  FrozenBatchNorm2d bn1{nullptr}, bn2{nullptr}, bn3{nullptr};
  torch::nn::Sequential downsample{nullptr};
};
TORCH_MODULE(Bottleneck);

// torchvision-style ResNet (bottleneck blocks, stride on the 3x3 conv); outputs layer1..4.
class ResNetImpl : public torch::nn::Module {
 public:
  explicit ResNetImpl(const BackboneConfig& cfg);
  std::vector<torch::Tensor> forward(const torch::Tensor& x);
  torch::nn::Conv2d conv1{nullptr};
  FrozenBatchNorm2d bn1{nullptr};
  std::vector<torch::nn::Sequential> layers;
};
TORCH_MODULE(ResNet);

// `descriptor.backbone.0`: holds the network under `dino` (ConvNeXt) or `body` (ResNet).
class BackboneImpl : public torch::nn::Module {
 public:
  explicit BackboneImpl(const BackboneConfig& cfg);
  std::vector<torch::Tensor> forward(const torch::Tensor& x);  // x: ImageNet-normalised
  std::vector<int> channels() const { return channels_; }

 private:
  ConvNeXt dino_{nullptr};
  ResNet body_{nullptr};
  std::vector<int> channels_;
};
TORCH_MODULE(Backbone);

// Core of multi-scale deformable attention: value [B,Lin,M,D] (levels concatenated),
// sampling locations loc [B,Lq,M,L,P,2] in [0,1] (x,y), attention weights [B,Lq,M,L,P]
// -> [B,Lq,M*D]. Bilinear, zero padding, align_corners=False.
// The reference's grid_sample formulation (slow on CPU; kept as the test oracle):
torch::Tensor MSDeformAttnCoreGridSample(const torch::Tensor& value,
                                         const std::vector<std::pair<int64_t, int64_t>>& shapes,
                                         const torch::Tensor& loc, const torch::Tensor& weights);
// The same numbers through embedding_bag (any device):
torch::Tensor MSDeformAttnCoreEmbeddingBag(const torch::Tensor& value,
                                           const std::vector<std::pair<int64_t, int64_t>>& shapes,
                                           const torch::Tensor& loc, const torch::Tensor& weights);
// The same numbers from one fused CPU kernel per direction (float or double; forward over
// queries, backward over (batch, head) so that value gradients need no atomics):
torch::Tensor MSDeformAttnCoreFused(const torch::Tensor& value,
                                    const std::vector<std::pair<int64_t, int64_t>>& shapes,
                                    const torch::Tensor& loc, const torch::Tensor& weights);
// The default: the fused kernel on the CPU, embedding_bag elsewhere.
torch::Tensor MSDeformAttnCore(const torch::Tensor& value,
                               const std::vector<std::pair<int64_t, int64_t>>& shapes,
                               const torch::Tensor& loc, const torch::Tensor& weights);

// Multi-scale deformable attention (Deformable-DETR).
class MSDeformAttnImpl : public torch::nn::Module {
 public:
  MSDeformAttnImpl(int d_model, int n_levels, int n_heads, int n_points);
  // query [B,Lq,d]; reference_points [B,Lq,L,2] in [0,1] (x,y); value_in [B,Lin,d];
  // shapes: (H_l, W_l) per level.
  torch::Tensor forward(const torch::Tensor& query, const torch::Tensor& reference_points,
                        const torch::Tensor& value_in,
                        const std::vector<std::pair<int64_t, int64_t>>& shapes);
  torch::nn::Linear sampling_offsets{nullptr}, attention_weights{nullptr}, value_proj{nullptr},
      output_proj{nullptr};
  bool use_grid_sample_ = false;  // true: reference grid_sample path (tests)

 private:
  int d_model_, n_levels_, n_heads_, n_points_;
};
TORCH_MODULE(MSDeformAttn);

class EncoderLayerImpl : public torch::nn::Module {
 public:
  explicit EncoderLayerImpl(const EncoderConfig& cfg);
  torch::Tensor forward(const torch::Tensor& src, const torch::Tensor& pos,
                        const torch::Tensor& reference_points,
                        const std::vector<std::pair<int64_t, int64_t>>& shapes);
  MSDeformAttn self_attn{nullptr};
  torch::nn::LayerNorm norm1{nullptr}, norm2{nullptr};
  torch::nn::Linear linear1{nullptr}, linear2{nullptr};
  double dropout = 0;  // after the attention, inside the FFN and after it (no parameters)
};
TORCH_MODULE(EncoderLayer);

class EncoderImpl : public torch::nn::Module {
 public:
  explicit EncoderImpl(const EncoderConfig& cfg);
  torch::Tensor forward(torch::Tensor src, const torch::Tensor& pos,
                        const std::vector<std::pair<int64_t, int64_t>>& shapes);
  torch::nn::ModuleList layers;
};
TORCH_MODULE(Encoder);

// `descriptor.transformer`: learned level embedding + encoder.
class DeformableTransformerImpl : public torch::nn::Module {
 public:
  explicit DeformableTransformerImpl(const EncoderConfig& cfg);
  // srcs/pos: per level [B,d,H_l,W_l] / [1,d,H_l,W_l]. Returns [B,sum H_l W_l,d].
  torch::Tensor forward(const std::vector<torch::Tensor>& srcs,
                        const std::vector<torch::Tensor>& pos);
  torch::Tensor level_embed;  // [L,d]
  Encoder encoder{nullptr};
};
TORCH_MODULE(DeformableTransformer);

// Sine position encoding (normalised, Deformable-DETR style) for a [H,W] map: [1,d,H,W].
torch::Tensor SinePositionEncoding(int64_t h, int64_t w, int d_model,
                                   const torch::TensorOptions& opts);
// The same, computed once per (h, w, d_model, dtype, device) and shared (never modify it).
torch::Tensor CachedSinePositionEncoding(int64_t h, int64_t w, int d_model,
                                         const torch::TensorOptions& opts);

// Reference points ((i+0.5)/W_l, (j+0.5)/H_l) of every level, repeated per level: [1,Len,L,2].
torch::Tensor EncoderReferencePoints(const std::vector<std::pair<int64_t, int64_t>>& shapes,
                                     const torch::TensorOptions& opts);

// Detector pieces (ALIKE/RDD style).
class ConvBlockImpl : public torch::nn::Module {
 public:
  ConvBlockImpl(int in_ch, int out_ch);
  torch::Tensor forward(const torch::Tensor& x);
  torch::nn::Conv2d conv1{nullptr}, conv2{nullptr};
  torch::nn::BatchNorm2d bn1{nullptr}, bn2{nullptr};
};
TORCH_MODULE(ConvBlock);

class ResBlockImpl : public torch::nn::Module {
 public:
  ResBlockImpl(int in_ch, int out_ch);
  torch::Tensor forward(const torch::Tensor& x);
  torch::nn::Conv2d conv1{nullptr}, conv2{nullptr}, downsample{nullptr};
  torch::nn::BatchNorm2d bn1{nullptr}, bn2{nullptr};
};
TORCH_MODULE(ResBlock);

// Policy network: logits [B,1,H,W] at full resolution (H, W multiples of 32).
class DetectorImpl : public torch::nn::Module {
 public:
  explicit DetectorImpl(const DetectorConfig& cfg);
  // Logits [B,1,H,W] of RGB [0,1] images [B,3,H,W] (H, W multiples of 32); the mean over the
  // four 1-px shifts when shift_average is on (DetectorConfig).
  torch::Tensor forward(const torch::Tensor& rgb01);
  // One pass of the network, whatever shift_average says.
  torch::Tensor forward_once(const torch::Tensor& rgb01);
  // Its stages: the full-resolution block's features x1, their logits s1, and s1 plus the
  // upsampled logits of the pooled levels computed from x1 (forward_once = CoarseLogits(x1,
  // FullResolutionLogits(x1))).
  torch::Tensor FullResolution(const torch::Tensor& rgb01);
  torch::Tensor FullResolutionLogits(const torch::Tensor& x1);
  torch::Tensor CoarseLogits(const torch::Tensor& x1, const torch::Tensor& s1);
  // The same from the 2x2-pooled x1 [B,C,h/2,w/2], for an h x w output.
  torch::Tensor PooledLogits(const torch::Tensor& pooled, const torch::Tensor& s1, int64_t h,
                             int64_t w);
  // The pooled levels' logits alone, {s2, s3, s4} at strides 2, 8 and 32.
  std::vector<torch::Tensor> PooledLevels(const torch::Tensor& pooled);
  bool shift_average = false;
  ConvBlock block1{nullptr};
  ResBlock block2{nullptr}, block3{nullptr}, block4{nullptr};
  torch::nn::Conv2d conv1{nullptr}, conv2{nullptr}, conv3{nullptr}, conv4{nullptr},
      policy_head{nullptr};
  // Channels-last whenever the BatchNorm uses running statistics (see forward). false: NCHW
  // in training whatever the BatchNorm does, as before session 9 (bench train's baseline).
  bool channels_last_with_running_stats = true;
};
TORCH_MODULE(Detector);

// Source pixels and weights of bilinear upsampling with align_corners=True along one axis,
// as upsample_bilinear2d computes them: src = (in - 1) / (out - 1) * dst.
struct LinearTaps {  // used by the CPU inference kernels of the detector and the fusion
  std::vector<int64_t> i0, i1;
  std::vector<float> w1;
  LinearTaps(int64_t in, int64_t out) : i0(out), i1(out), w1(out) {
    const float scale = out > 1 ? float(in - 1) / float(out - 1) : 0.0f;
    for (int64_t d = 0; d < out; ++d) {
      const float src = scale * float(d);
      i0[d] = std::min<int64_t>(int64_t(src), in - 1);
      i1[d] = i0[d] + (i0[d] < in - 1 ? 1 : 0);
      w1[d] = std::min(std::max(src - float(i0[d]), 0.0f), 1.0f);
    }
  }
};


// Inference on the CPU (float, no autograd): sum_l up(levels[l]) at H x W, each up()
// bilinear with align_corners=True (the identity for a level already H x W), added in level
// order as the ATen path (upsample, then +) does. Levels are pixel-major [B,h,w,C]; the
// result is NCHW [B,C,H,W]. One pass instead of an upsampled map and a sum per level: the
// descriptor fusion (C = d_model, 4-6 ms of a 60 ms extraction at 640x480) and the
// detector's per-scale score maps (C = 1, 6-7 ms).
torch::Tensor FuseLevelsCpu(const std::vector<torch::Tensor>& levels, int64_t H, int64_t W);

// The shift-averaged detector's fusion in one pass (DetectorConfig::shift_average): s1
// [B,1,H,W] plus, at each pixel (y, x), the mean over the phases (dy, dx) in {0,1}^2 with
// y + dy < H and x + dx < W of the sum of phase p's levels upsampled (align_corners=True) to
// H x W and read at (y + dy, x + dx). phases[p] = that phase's coarse levels, [B,1,h_k,w_k]
// each, p = 2 dy + dx. CPU float, no autograd.
torch::Tensor ShiftAveragedFuseCpu(const torch::Tensor& s1,
                                   const std::vector<std::vector<torch::Tensor>>& phases);

// torch::max_pool2d(x, k, k); for a channels-last CPU float map without autograd, a direct
// loop with the same values (NaN wins a window, as in ATen).
torch::Tensor MaxPoolStride(const torch::Tensor& x, int64_t k);

}  // namespace traqpoint
