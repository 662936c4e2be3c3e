// Multi-scale deformable transformer encoder (Deformable-DETR, grid_sample formulation),
// sine position encoding and reference points.
#include <cmath>

#include "traqpoint/model/modules.h"
#include "traqpoint/util/check.h"

namespace traqpoint {
namespace nn = torch::nn;
using Shapes = std::vector<std::pair<int64_t, int64_t>>;

torch::Tensor SinePositionEncoding(int64_t h, int64_t w, int d_model,
                                   const torch::TensorOptions& opts) {
  const int npf = d_model / 2;
  const double scale = 2.0 * M_PI, eps = 1e-6;
  auto f32 = opts.dtype(torch::kFloat32);
  // Cumulative sums of an all-valid mask are 1..H and 1..W; Deformable-DETR shifts by 0.5.
  auto y = (torch::arange(1, h + 1, f32) - 0.5) / (double(h) + eps) * scale;  // [H]
  auto x = (torch::arange(1, w + 1, f32) - 0.5) / (double(w) + eps) * scale;  // [W]
  auto i = torch::arange(npf, f32);
  auto dim_t = torch::pow(10000.0, 2.0 * torch::floor(i / 2.0) / double(npf));  // [npf]
  auto enc = [&](const torch::Tensor& v) {  // [N] -> [N,npf], sin on even, cos on odd
    auto p = v.unsqueeze(1) / dim_t;
    auto s = p.index({torch::indexing::Slice(), torch::indexing::Slice(0, npf, 2)}).sin();
    auto c = p.index({torch::indexing::Slice(), torch::indexing::Slice(1, npf, 2)}).cos();
    return torch::stack({s, c}, 2).flatten(1);
  };
  auto py = enc(y).view({h, 1, npf}).expand({h, w, npf});
  auto px = enc(x).view({1, w, npf}).expand({h, w, npf});
  return torch::cat({py, px}, 2).permute({2, 0, 1}).unsqueeze(0).contiguous().to(opts);
}

torch::Tensor EncoderReferencePoints(const Shapes& shapes, const torch::TensorOptions& opts) {
  std::vector<torch::Tensor> refs;
  auto f32 = opts.dtype(torch::kFloat32);
  for (const auto& [h, w] : shapes) {
    auto ry = (torch::arange(h, f32) + 0.5) / double(h);
    auto rx = (torch::arange(w, f32) + 0.5) / double(w);
    auto gy = ry.view({h, 1}).expand({h, w});
    auto gx = rx.view({1, w}).expand({h, w});
    refs.push_back(torch::stack({gx, gy}, -1).reshape({h * w, 2}));
  }
  // All images are unpadded (valid ratio 1), so each level's points are used for every level.
  auto ref = torch::cat(refs, 0).unsqueeze(0).unsqueeze(2);  // [1,Len,1,2]
  return ref.expand({1, ref.size(1), int64_t(shapes.size()), 2}).to(opts);
}

torch::Tensor MSDeformAttnCoreGridSample(const torch::Tensor& value, const Shapes& shapes,
                                         const torch::Tensor& loc, const torch::Tensor& weights) {
  using torch::indexing::Slice;
  const int64_t B = value.size(0), Lin = value.size(1), M = value.size(2), D = value.size(3);
  const int64_t Lq = loc.size(1), L = loc.size(3), P = loc.size(4);
  auto grids = 2.0 * loc - 1.0;  // [B,Lq,M,L,P,2]
  std::vector<torch::Tensor> sampled;
  int64_t start = 0;
  for (int64_t l = 0; l < L; ++l) {
    const auto [h, w] = shapes[l];
    auto v = value.index({Slice(), Slice(start, start + h * w)})  // [B,HW,M,D]
                 .permute({0, 2, 3, 1})
                 .reshape({B * M, D, h, w});
    auto g = grids.index({Slice(), Slice(), Slice(), l})  // [B,Lq,M,P,2]
                 .transpose(1, 2)
                 .reshape({B * M, Lq, P, 2});
    sampled.push_back(torch::grid_sampler(v, g, /*bilinear*/ 0, /*zeros*/ 0,
                                          /*align_corners=*/false));  // [B*M,D,Lq,P]
    start += h * w;
  }
  THROW_CHECK_EQ(start, Lin);
  auto w = weights.transpose(1, 2).reshape({B * M, 1, Lq, L * P});
  auto out = (torch::stack(sampled, -2).flatten(-2) * w).sum(-1).view({B, M * D, Lq});
  return out.transpose(1, 2);
}

torch::Tensor MSDeformAttnCore(const torch::Tensor& value, const Shapes& shapes,
                               const torch::Tensor& loc, const torch::Tensor& weights) {
  using torch::indexing::Slice;
  // The same bilinear sampling (align_corners=False, zero padding) as grid_sample, written
  // as weighted sums of value rows: one embedding_bag per level whose bags are the
  // (batch, query, head) triples and whose entries are the 4 corners of every point, weighted
  // by attention x bilinear weight. CPU grid_sample gathers one channel at a time and is ~10x
  // slower here; rows of D contiguous channels are read at once instead.
  const int64_t B = value.size(0), Lin = value.size(1), M = value.size(2), D = value.size(3);
  const int64_t Lq = loc.size(1), L = loc.size(3), P = loc.size(4);
  auto opts_i = loc.options().dtype(torch::kInt64);
  auto table = value.reshape({B * Lin * M, D});
  // Row of (b, position, m) in the table: (b*Lin + position)*M + m.
  auto base_b = (torch::arange(B, opts_i) * Lin).view({B, 1, 1, 1});
  auto head = torch::arange(M, opts_i).view({1, 1, M, 1});
  torch::Tensor out;
  int64_t start = 0;
  for (int64_t l = 0; l < L; ++l) {
    const auto [h, w] = shapes[l];
    auto lx = loc.index({Slice(), Slice(), Slice(), l, Slice(), 0});  // [B,Lq,M,P]
    auto ly = loc.index({Slice(), Slice(), Slice(), l, Slice(), 1});
    auto x = lx * double(w) - 0.5, y = ly * double(h) - 0.5;
    auto x0f = torch::floor(x).detach(), y0f = torch::floor(y).detach();
    auto fx = x - x0f, fy = y - y0f;  // gradients flow through these
    auto x0 = x0f.to(torch::kInt64), y0 = y0f.to(torch::kInt64);
    auto a = weights.select(3, l);  // [B,Lq,M,P]
    std::vector<torch::Tensor> idx, wts;
    for (int dy = 0; dy < 2; ++dy) {
      for (int dx = 0; dx < 2; ++dx) {
        auto xi = x0 + dx, yi = y0 + dy;
        auto valid = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h);
        auto pos = start + yi.clamp(0, h - 1) * w + xi.clamp(0, w - 1);
        idx.push_back((base_b + pos) * M + head);
        auto bw = (dx ? fx : 1.0 - fx) * (dy ? fy : 1.0 - fy);
        wts.push_back(a * bw * valid.to(a.scalar_type()));
      }
    }
    const int64_t K = P * 4;
    auto indices = torch::stack(idx, -1).reshape({-1});  // bag (b,q,m): P*4 entries
    auto psw = torch::stack(wts, -1).reshape({-1});
    auto offsets = torch::arange(0, B * Lq * M * K, K, opts_i);
    auto res = std::get<0>(torch::embedding_bag(table, indices, offsets, false, /*sum*/ 0,
                                                false, psw));  // [B*Lq*M, D]
    out = out.defined() ? out + res : res;
    start += h * w;
  }
  THROW_CHECK_EQ(start, Lin);
  return out.view({B, Lq, M * D});
}

MSDeformAttnImpl::MSDeformAttnImpl(int d_model, int n_levels, int n_heads, int n_points)
    : d_model_(d_model), n_levels_(n_levels), n_heads_(n_heads), n_points_(n_points) {
  sampling_offsets = register_module(
      "sampling_offsets", nn::Linear(d_model, n_heads * n_levels * n_points * 2));
  attention_weights =
      register_module("attention_weights", nn::Linear(d_model, n_heads * n_levels * n_points));
  value_proj = register_module("value_proj", nn::Linear(d_model, d_model));
  output_proj = register_module("output_proj", nn::Linear(d_model, d_model));
  torch::NoGradGuard no_grad;
  // Deformable-DETR init: offsets start on a ring of directions, one per head, at distances
  // 1..P; attention uniform.
  nn::init::zeros_(sampling_offsets->weight);
  auto thetas = torch::arange(n_heads, torch::kFloat32) * (2.0 * M_PI / n_heads);
  auto grid = torch::stack({thetas.cos(), thetas.sin()}, -1);
  grid = grid / std::get<0>(grid.abs().max(-1, true));
  grid = grid.view({n_heads, 1, 1, 2}).repeat({1, n_levels, n_points, 1});
  for (int p = 0; p < n_points; ++p)
    grid.index({torch::indexing::Slice(), torch::indexing::Slice(), p}) *= double(p + 1);
  sampling_offsets->bias.copy_(grid.view({-1}));
  nn::init::zeros_(attention_weights->weight);
  nn::init::zeros_(attention_weights->bias);
  nn::init::xavier_uniform_(value_proj->weight);
  nn::init::zeros_(value_proj->bias);
  nn::init::xavier_uniform_(output_proj->weight);
  nn::init::zeros_(output_proj->bias);
}

torch::Tensor MSDeformAttnImpl::forward(const torch::Tensor& query,
                                        const torch::Tensor& reference_points,
                                        const torch::Tensor& value_in, const Shapes& shapes) {
  using torch::indexing::Slice;
  const int64_t B = query.size(0), Lq = query.size(1), Lin = value_in.size(1);
  const int64_t M = n_heads_, L = n_levels_, P = n_points_, D = d_model_ / n_heads_;
  THROW_CHECK_EQ(int64_t(shapes.size()), L);
  auto value = value_proj(value_in).view({B, Lin, M, D});
  auto offsets = sampling_offsets(query).view({B, Lq, M, L, P, 2});
  auto weights =
      torch::softmax(attention_weights(query).view({B, Lq, M, L * P}), -1).view({B, Lq, M, L, P});
  std::vector<float> norm_v;
  for (const auto& [h, w] : shapes) {
    norm_v.push_back(float(w));
    norm_v.push_back(float(h));
  }
  auto normalizer = torch::tensor(norm_v, query.options()).view({1, 1, 1, L, 1, 2});
  auto loc = reference_points.view({reference_points.size(0), Lq, 1, L, 1, 2}) +
             offsets / normalizer;
  const auto out = use_grid_sample_ ? MSDeformAttnCoreGridSample(value, shapes, loc, weights)
                                    : MSDeformAttnCore(value, shapes, loc, weights);
  return output_proj(out);
}

EncoderLayerImpl::EncoderLayerImpl(const EncoderConfig& cfg) {
  self_attn = register_module(
      "self_attn", MSDeformAttn(cfg.d_model, cfg.num_levels, cfg.num_heads, cfg.num_points));
  dropout1 = register_module("dropout1", nn::Dropout(cfg.dropout));
  norm1 = register_module("norm1", nn::LayerNorm(nn::LayerNormOptions({cfg.d_model})));
  linear1 = register_module("linear1", nn::Linear(cfg.d_model, cfg.ffn_dim));
  dropout2 = register_module("dropout2", nn::Dropout(cfg.dropout));
  linear2 = register_module("linear2", nn::Linear(cfg.ffn_dim, cfg.d_model));
  dropout3 = register_module("dropout3", nn::Dropout(cfg.dropout));
  norm2 = register_module("norm2", nn::LayerNorm(nn::LayerNormOptions({cfg.d_model})));
}

torch::Tensor EncoderLayerImpl::forward(const torch::Tensor& src, const torch::Tensor& pos,
                                        const torch::Tensor& reference_points,
                                        const Shapes& shapes) {
  // Post-norm: attention on (src + pos) queries over src values, then a ReLU FFN.
  auto x = norm1(src + dropout1(self_attn(src + pos, reference_points, src, shapes)));
  auto y = linear2(dropout2(torch::relu(linear1(x))));
  return norm2(x + dropout3(y));
}

EncoderImpl::EncoderImpl(const EncoderConfig& cfg) {
  for (int i = 0; i < cfg.num_layers; ++i) layers->push_back(EncoderLayer(cfg));
  register_module("layers", layers);
}

torch::Tensor EncoderImpl::forward(torch::Tensor src, const torch::Tensor& pos,
                                   const Shapes& shapes) {
  auto ref = EncoderReferencePoints(shapes, src.options());
  for (size_t i = 0; i < layers->size(); ++i)
    src = layers[i]->as<EncoderLayer>()->forward(src, pos, ref, shapes);
  return src;
}

DeformableTransformerImpl::DeformableTransformerImpl(const EncoderConfig& cfg) {
  level_embed = register_parameter("level_embed", torch::empty({cfg.num_levels, cfg.d_model}));
  encoder = register_module("encoder", Encoder(cfg));
  torch::NoGradGuard no_grad;
  // As the reference: xavier on every matrix (this also overwrites the zero init of the
  // offset/attention weights, unlike Deformable-DETR), normal level embedding.
  for (auto& p : encoder->parameters())
    if (p.dim() > 1) nn::init::xavier_uniform_(p);
  nn::init::normal_(level_embed);
}

torch::Tensor DeformableTransformerImpl::forward(const std::vector<torch::Tensor>& srcs,
                                                 const std::vector<torch::Tensor>& pos) {
  THROW_CHECK_EQ(srcs.size(), pos.size());
  THROW_CHECK_EQ(int64_t(srcs.size()), level_embed.size(0));
  Shapes shapes;
  std::vector<torch::Tensor> flat, flat_pos;
  for (size_t l = 0; l < srcs.size(); ++l) {
    shapes.emplace_back(srcs[l].size(2), srcs[l].size(3));
    flat.push_back(srcs[l].flatten(2).transpose(1, 2));  // [B,HW,d]
    flat_pos.push_back(pos[l].flatten(2).transpose(1, 2) + level_embed[l].view({1, 1, -1}));
  }
  return encoder(torch::cat(flat, 1), torch::cat(flat_pos, 1), shapes);
}

}  // namespace traqpoint
