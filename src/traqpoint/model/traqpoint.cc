// The TraqPoint network: descriptor branch assembly, detector, and the public entry points.
#include "traqpoint/model/traqpoint.h"

#include <ATen/Parallel.h>

#include <set>

#include "traqpoint/util/check.h"

namespace traqpoint {
namespace nn = torch::nn;
namespace F = torch::nn::functional;

namespace {

// XFeat-style BasicLayer under the reference key `layer`: 1x1 conv (no bias), BatchNorm
// without affine, ReLU.
class BasicLayerImpl : public nn::Module {
 public:
  BasicLayerImpl(int in, int out) {
    layer = register_module(
        "layer", nn::Sequential(nn::Conv2d(nn::Conv2dOptions(in, out, 1).bias(false)),
                                nn::BatchNorm2d(nn::BatchNorm2dOptions(out).affine(false)),
                                nn::ReLU()));
  }
  torch::Tensor forward(const torch::Tensor& x) { return layer->forward(x); }
  nn::Sequential layer{nullptr};
};
TORCH_MODULE(BasicLayer);

const float kMean[3] = {0.485f, 0.456f, 0.406f};
const float kStd[3] = {0.229f, 0.224f, 0.225f};

}  // namespace

torch::Tensor FuseLevelsCpu(const std::vector<torch::Tensor>& levels, int64_t H, int64_t W) {
  const int64_t B = levels[0].size(0), C = levels[0].size(3);
  std::vector<torch::Tensor> maps;
  std::vector<LinearTaps> rows, cols;
  for (const auto& l : levels) {
    THROW_CHECK(l.size(0) == B && l.size(3) == C, "FuseLevelsCpu: level shapes disagree");
    maps.push_back(l.contiguous());
    rows.emplace_back(l.size(1), H);
    cols.emplace_back(l.size(2), W);
  }
  auto out = torch::empty({B, C, H, W}, levels[0].options());
  float* o = out.data_ptr<float>();
  at::parallel_for(0, B * H, 4, [&](int64_t begin, int64_t end) {
    std::vector<float> row(W * C);  // one output row, pixel-major
    for (int64_t by = begin; by < end; ++by) {
      const int64_t b = by / H, y = by % H;
      for (size_t k = 0; k < maps.size(); ++k) {
        const int64_t h = maps[k].size(1), w = maps[k].size(2);
        const float* m = maps[k].data_ptr<float>() + b * h * w * C;
        if (h == H && w == W) {
          const float* src = m + y * W * C;
          if (k == 0) {
            std::copy(src, src + W * C, row.begin());
          } else {
            for (int64_t i = 0; i < W * C; ++i) row[i] += src[i];
          }
          continue;
        }
        const float wy1 = rows[k].w1[y], wy0 = 1.0f - wy1;
        const float* r0 = m + rows[k].i0[y] * w * C;
        const float* r1 = m + rows[k].i1[y] * w * C;
        const LinearTaps& t = cols[k];
        for (int64_t x = 0; x < W; ++x) {
          const float wx1 = t.w1[x], wx0 = 1.0f - wx1;
          const float *a = r0 + t.i0[x] * C, *bb = r0 + t.i1[x] * C;
          const float *c = r1 + t.i0[x] * C, *d = r1 + t.i1[x] * C;
          float* dst = row.data() + x * C;
          for (int64_t j = 0; j < C; ++j) {
            const float v = (a[j] * wx0 + bb[j] * wx1) * wy0 + (c[j] * wx0 + d[j] * wx1) * wy1;
            dst[j] = k == 0 ? v : dst[j] + v;
          }
        }
      }
      for (int64_t j = 0; j < C; ++j) {  // transpose the row into the NCHW output
        float* dst = o + ((b * C + j) * H + y) * W;
        for (int64_t x = 0; x < W; ++x) dst[x] = row[x * C + j];
      }
    }
  });
  return out;
}

torch::Tensor ShiftAveragedFuseCpu(const torch::Tensor& s1,
                                   const std::vector<std::vector<torch::Tensor>>& phases) {
  THROW_CHECK(s1.dim() == 4 && s1.size(1) == 1, "ShiftAveragedFuseCpu: s1 must be [B,1,H,W]");
  THROW_CHECK_EQ(phases.size(), size_t(4), "ShiftAveragedFuseCpu: four phases");
  const int64_t B = s1.size(0), H = s1.size(2), W = s1.size(3);
  const auto base = s1.contiguous();
  struct Level {
    torch::Tensor map;
    int64_t h, w;
    LinearTaps rows, cols;
  };
  std::vector<std::vector<Level>> lv(4);
  for (size_t p = 0; p < 4; ++p) {
    for (const auto& l : phases[p]) {
      THROW_CHECK(l.dim() == 4 && l.size(0) == B && l.size(1) == 1,
                  "ShiftAveragedFuseCpu: levels must be [B,1,h,w]");
      lv[p].push_back({l.contiguous(), l.size(2), l.size(3), LinearTaps(l.size(2), H),
                       LinearTaps(l.size(3), W)});
    }
  }
  for (size_t p = 1; p < 4; ++p) {
    THROW_CHECK_EQ(lv[p].size(), lv[0].size(), "ShiftAveragedFuseCpu: phases of unequal depth");
    for (size_t k = 0; k < lv[p].size(); ++k)
      THROW_CHECK(lv[p][k].h == lv[0][k].h && lv[p][k].w == lv[0][k].w,
                  "ShiftAveragedFuseCpu: level ", k, " differs in size between phases");
  }
  auto out = torch::empty({B, 1, H, W}, s1.options());
  float* o = out.data_ptr<float>();
  const float* s = base.data_ptr<float>();
  // Per output row y: for each dx and level, the rows y + dy of the two phases (dy, dx) are
  // interpolated vertically and added at the level's own width first, so that the
  // horizontal interpolation (the bulk of the work) runs once per dx and level, not once per
  // phase and level.
  size_t widest = 0;
  for (const auto& phase : lv)
    for (const Level& l : phase) widest = std::max(widest, size_t(l.w));
  at::parallel_for(0, B * H, 4, [&](int64_t begin, int64_t end) {
    std::vector<float> sum(W), comb(widest);
    for (int64_t by = begin; by < end; ++by) {
      const int64_t b = by / H, y = by % H;
      std::fill(sum.begin(), sum.end(), 0.0f);
      for (int64_t dx = 0; dx < 2; ++dx) {
        for (size_t k = 0; k < lv[dx].size(); ++k) {
          const int64_t w = lv[dx][k].w;
          std::fill(comb.begin(), comb.begin() + w, 0.0f);
          for (int64_t dy = 0; dy < 2; ++dy) {
            const int64_t yy = y + dy;
            if (yy >= H) continue;
            const Level& l = lv[2 * dy + dx][k];
            const float* m = l.map.data_ptr<float>() + b * l.h * l.w;
            const float wy1 = l.rows.w1[yy], wy0 = 1.0f - wy1;
            const float* r0 = m + l.rows.i0[yy] * l.w;
            const float* r1 = m + l.rows.i1[yy] * l.w;
            for (int64_t i = 0; i < w; ++i) comb[i] += r0[i] * wy0 + r1[i] * wy1;
          }
          const LinearTaps& cols = lv[dx][k].cols;
          for (int64_t x = 0; x + dx < W; ++x) {
            const int64_t xx = x + dx;
            const float wx1 = cols.w1[xx];
            sum[x] += comb[cols.i0[xx]] * (1.0f - wx1) + comb[cols.i1[xx]] * wx1;
          }
        }
      }
      const float rows_seen = y + 1 < H ? 2.0f : 1.0f;
      const float* srow = s + (b * H + y) * W;
      float* orow = o + (b * H + y) * W;
      for (int64_t x = 0; x < W; ++x)
        orow[x] = srow[x] + sum[x] / (rows_seen * (x + 1 < W ? 2.0f : 1.0f));
    }
  });
  return out;
}

void CheckModelInput(const torch::Tensor& rgb01) {
  THROW_CHECK(rgb01.defined(), "model input is undefined");
  THROW_CHECK(rgb01.dim() == 4 && rgb01.size(1) == 3, "model input must be [B,3,H,W], got ",
              rgb01.sizes());
  THROW_CHECK(rgb01.scalar_type() == torch::kFloat32, "model input must be float32");
  THROW_CHECK(rgb01.size(2) % 32 == 0 && rgb01.size(3) % 32 == 0,
              "model input H and W must be multiples of 32, got ", rgb01.size(2), "x",
              rgb01.size(3));
}

DescriptorImpl::DescriptorImpl(const ModelConfig& cfg) : cfg_(cfg) {
  const int d = cfg.encoder.d_model;
  backbone0_ = Backbone(cfg.backbone);
  backbone->push_back(backbone0_);
  const auto chans = backbone0_->channels();
  for (int l = 0; l < cfg.encoder.num_levels; ++l) {
    nn::Sequential proj;
    if (l < int(chans.size())) {
      proj->push_back(nn::Conv2d(nn::Conv2dOptions(chans[l], d, 1)));
    } else {
      // Extra coarser levels (RDD with ResNet): 3x3 stride-2 conv on the previous level.
      const int in = l == int(chans.size()) ? chans.back() : d;
      proj->push_back(nn::Conv2d(nn::Conv2dOptions(in, d, 3).stride(2).padding(1)));
    }
    proj->push_back(nn::GroupNorm(32, d));
    {
      torch::NoGradGuard no_grad;
      auto* conv = proj[0]->as<nn::Conv2d>();
      nn::init::xavier_uniform_(conv->weight);
      nn::init::zeros_(conv->bias);
    }
    input_proj->push_back(proj);
  }
  // Registration order = the reference state_dict order.
  EncoderConfig attended = cfg.encoder;
  attended.num_levels = cfg.encoder.num_levels - cfg.encoder.bypass_levels;
  transformer = register_module("transformer", DeformableTransformer(attended));
  matchibility_head = register_module(
      "matchibility_head", nn::Sequential(BasicLayer(d, d / 2), BasicLayer(d / 2, d / 4),
                                          nn::Conv2d(nn::Conv2dOptions(d / 4, 1, 1)),
                                          nn::Sigmoid()));
  register_module("input_proj", input_proj);
  register_module("backbone", backbone);
}

namespace {
// (x - mean) / std per channel, channels-last. Without autograd, for a CPU float image that
// is already channels-last (the extractor's), one pass over the interleaved pixels with the
// same two operations per value as the ATen ops, which took 1.2 ms of a 37 ms extraction
// broadcasting over a 3-wide inner dimension.
torch::Tensor NormaliseImageNet(const torch::Tensor& x) {
  const auto cl = torch::MemoryFormat::ChannelsLast;
  if (torch::GradMode::is_enabled() || !x.device().is_cpu() ||
      x.scalar_type() != torch::kFloat || !x.is_contiguous(cl)) {
    auto mean = torch::tensor({kMean[0], kMean[1], kMean[2]}, x.options()).view({1, 3, 1, 1});
    auto stdv = torch::tensor({kStd[0], kStd[1], kStd[2]}, x.options()).view({1, 3, 1, 1});
    return ((x - mean) / stdv).contiguous(cl);
  }
  auto out = torch::empty_like(x, x.options().memory_format(cl));
  const float* in = x.data_ptr<float>();
  float* o = out.data_ptr<float>();
  const int64_t pixels = x.numel() / 3;
  at::parallel_for(0, pixels, 16384, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i)
      for (int c = 0; c < 3; ++c) o[i * 3 + c] = (in[i * 3 + c] - kMean[c]) / kStd[c];
  });
  return out;
}
}  // namespace

DescribeIntermediates DescriptorImpl::forward_debug(const torch::Tensor& rgb01,
                                                    bool with_matchability) {
  CheckModelInput(rgb01);
  DescribeIntermediates out;
  torch::Tensor x = rgb01;
  const int64_t h16 = (x.size(2) + 15) / 16 * 16, w16 = (x.size(3) + 15) / 16 * 16;
  if (h16 != x.size(2) || w16 != x.size(3)) {
    x = F::interpolate(x, F::InterpolateFuncOptions()
                              .size(std::vector<int64_t>{h16, w16})
                              .mode(torch::kBicubic)
                              .align_corners(false));
  }
  // Channels-last makes the ConvNeXt permutes free and speeds up CPU convolutions.
  x = NormaliseImageNet(x);
  out.backbone_levels = backbone0_->forward(x);
  const int n_bb = int(out.backbone_levels.size());
  for (int l = 0; l < int(input_proj->size()); ++l) {
    auto& proj = *input_proj[l]->as<nn::Sequential>();
    torch::Tensor in = l < n_bb ? out.backbone_levels[l]
                                : (l == n_bb ? out.backbone_levels.back() : out.srcs.back());
    out.srcs.push_back(proj.forward(in));
  }
  // Levels below `bypass` go straight to the fusion; the rest are attended.
  const int bypass = cfg_.encoder.bypass_levels;
  std::vector<torch::Tensor> attended(out.srcs.begin() + bypass, out.srcs.end());
  for (const auto& s : attended) {
    out.spatial_shapes.emplace_back(s.size(2), s.size(3));
    out.pos.push_back(CachedSinePositionEncoding(s.size(2), s.size(3), cfg_.encoder.d_model,
                                           s.options()));
  }
  out.encoder_out = transformer(attended, out.pos);
  // Split the encoder output back into maps and fuse at stride 4 (the finest level's size).
  const int64_t B = rgb01.size(0), d = cfg_.encoder.d_model;
  const std::vector<int64_t> fine{out.srcs[0].size(2), out.srcs[0].size(3)};
  auto upsample = [&](const torch::Tensor& m) {
    if (m.size(2) == fine[0] && m.size(3) == fine[1]) return m;
    return F::interpolate(
        m, F::InterpolateFuncOptions().size(fine).mode(torch::kBilinear).align_corners(true));
  };
  // The whole fusion runs in channels-last layout: the encoder output already is
  // token-major, and mixing layouts made bilinear upsampling and the sums copy (3x slower).
  const auto cl = torch::MemoryFormat::ChannelsLast;
  std::vector<torch::Tensor> levels;  // pixel-major [B,h,w,d], bypassed levels first
  for (int l = 0; l < bypass; ++l) levels.push_back(out.srcs[l].permute({0, 2, 3, 1}));
  int64_t start = 0;
  for (size_t l = 0; l < out.spatial_shapes.size(); ++l) {
    const auto [h, w] = out.spatial_shapes[l];
    out.level_start_index.push_back(start);
    levels.push_back(out.encoder_out.narrow(1, start, h * w).reshape({B, h, w, d}));
    start += h * w;
  }
  if (!torch::GradMode::is_enabled() && rgb01.device().is_cpu() &&
      rgb01.scalar_type() == torch::kFloat) {
    out.dense.descriptors = FuseLevelsCpu(levels, fine[0], fine[1]);
    if (with_matchability)
      out.dense.matchability = matchibility_head->forward(out.dense.descriptors);
    return out;
  }
  torch::Tensor fused;
  for (const auto& level : levels) {
    const torch::Tensor m = level.permute({0, 3, 1, 2}).contiguous(cl);
    fused = fused.defined() ? fused + upsample(m) : m;
  }
  out.dense.descriptors = fused.contiguous();
  if (with_matchability)
    out.dense.matchability = matchibility_head->forward(out.dense.descriptors);
  return out;
}

DenseOutput DescriptorImpl::forward(const torch::Tensor& rgb01, bool with_matchability) {
  return forward_debug(rgb01, with_matchability).dense;
}

TraqPointImpl::TraqPointImpl(const ModelConfig& cfg) : cfg_(cfg) {
  cfg_.Check();
  // Registration order = the reference state_dict order (detector first).
  detector_ = register_module("detector", Detector(cfg_.detector));
  descriptor_ = register_module("descriptor", Descriptor(cfg_));
}

DenseOutput TraqPointImpl::Describe(const torch::Tensor& rgb01, bool with_matchability) {
  return descriptor_->forward(rgb01, with_matchability);
}

DescribeIntermediates TraqPointImpl::DescribeDebug(const torch::Tensor& rgb01) {
  return descriptor_->forward_debug(rgb01);
}

torch::Tensor TraqPointImpl::DetectorLogits(const torch::Tensor& rgb01) {
  CheckModelInput(rgb01);
  return detector_->forward(rgb01);
}

void TraqPointImpl::FreezeDescriptor(bool frozen) {
  for (auto& p : descriptor_->parameters()) p.set_requires_grad(!frozen);
}

torch::Tensor GlobalLogSoftmax(const torch::Tensor& logits) {
  THROW_CHECK(logits.dim() == 4 && logits.size(1) == 1, "logits must be [B,1,H,W], got ",
              logits.sizes());
  return torch::log_softmax(logits.flatten(1), 1).view_as(logits);
}

int64_t CountParameters(const torch::nn::Module& module) {
  std::set<const void*> seen;
  int64_t n = 0;
  for (const auto& p : module.parameters())
    if (seen.insert(p.data_ptr()).second) n += p.numel();
  return n;
}

std::vector<std::pair<std::string, torch::Tensor>> NamedStateTensors(
    const torch::nn::Module& module) {
  std::vector<std::pair<std::string, torch::Tensor>> out;
  // Same order as a PyTorch state_dict: a module's own parameters, then its buffers, then
  // its children recursively.
  std::function<void(const nn::Module&, const std::string&)> visit =
      [&](const nn::Module& m, const std::string& prefix) {
        // Undefined tensors (BatchNorm without affine registers empty weight/bias) are not
        // part of a state_dict.
        for (const auto& kv : m.named_parameters(/*recurse=*/false))
          if (kv.value().defined()) out.emplace_back(prefix + kv.key(), kv.value());
        for (const auto& kv : m.named_buffers(/*recurse=*/false))
          if (kv.value().defined()) out.emplace_back(prefix + kv.key(), kv.value());
        for (const auto& kv : m.named_children()) visit(*kv.value(), prefix + kv.key() + ".");
      };
  visit(module, "");
  return out;
}

}  // namespace traqpoint
