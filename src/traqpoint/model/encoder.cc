// Multi-scale deformable transformer encoder (Deformable-DETR, grid_sample formulation),
// sine position encoding and reference points.
#include <ATen/CPUGeneratorImpl.h>
#include <ATen/Parallel.h>
#include <ATen/record_function.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <mutex>
#include <string>
#include <tuple>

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

torch::Tensor CachedSinePositionEncoding(int64_t h, int64_t w, int d_model,
                                         const torch::TensorOptions& opts) {
  // A few dozen small ops per level and forward (about 2 ms of an extraction) for a constant
  // of (h, w, d_model, dtype, device): computed once. Bounded: cleared past 64 entries.
  static std::mutex mutex;
  static std::map<std::tuple<int64_t, int64_t, int, int, std::string>, torch::Tensor> cache;
  const auto key = std::make_tuple(h, w, d_model, int(c10::typeMetaToScalarType(opts.dtype())),
                                   opts.device().str());
  {
    std::lock_guard<std::mutex> lock(mutex);
    const auto it = cache.find(key);
    if (it != cache.end()) return it->second;
  }
  torch::Tensor pos;
  {
    c10::InferenceMode off(false);  // a normal tensor, usable in training as well
    torch::NoGradGuard no_grad;
    pos = SinePositionEncoding(h, w, d_model, opts);
  }
  std::lock_guard<std::mutex> lock(mutex);
  if (cache.size() >= 64) cache.clear();
  cache.emplace(key, pos);
  return pos;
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

torch::Tensor MSDeformAttnCoreEmbeddingBag(const torch::Tensor& value, const Shapes& shapes,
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

namespace {

// Sizes of one MSDeformAttnCore call.
struct DeformDims {
  int64_t B, Lin, M, D, Lq, L, P;
  std::vector<int64_t> h, w, start;  // per level
};

// One sampling point of one (batch, query, head): the bilinear corners, as the embedding_bag
// and grid_sample formulations define them (align_corners=False, zero padding).
template <typename T>
struct Corners {
  bool finite;
  int64_t x0, y0;
  T fx, fy;
  Corners(T lx, T ly, int64_t w, int64_t h) {
    const T x = lx * T(w) - T(0.5), y = ly * T(h) - T(0.5);
    finite = std::isfinite(x) && std::isfinite(y) && std::abs(x) < T(1e9) && std::abs(y) < T(1e9);
    const T xf = finite ? std::floor(x) : T(0), yf = finite ? std::floor(y) : T(0);
    x0 = static_cast<int64_t>(xf);
    y0 = static_cast<int64_t>(yf);
    fx = x - xf;
    fy = y - yf;
  }
  static bool Inside(int64_t xi, int64_t yi, int64_t w, int64_t h) {
    return xi >= 0 && xi < w && yi >= 0 && yi < h;
  }
};

// One (batch*query, head) row of the forward: the weighted bilinear samples of every level
// and point, summed over the head's kD channels (kD = 0: d.D, known only at run time). The
// sum is kept in a local array (registers for a compile-time kD) and stored once; corners add
// in the same order as before (dy, dx), so the result does not depend on kD.
// `plane` is the (batch, head) plane of the head-major value copy [B,M,Lin,D], so the
// neighbouring pixels of a corner are D values apart.
template <typename T, int kD>
inline void DeformForwardRow(const DeformDims& d, const T* plane, const T* lp, const T* ap,
                             T* o) {
  constexpr int kMax = kD > 0 ? kD : 1;
  const int64_t D = kD > 0 ? kD : d.D;
  T acc_fixed[kMax];
  std::vector<T> acc_dynamic(kD > 0 ? 0 : D);
  T* acc = kD > 0 ? acc_fixed : acc_dynamic.data();
  for (int64_t j = 0; j < D; ++j) acc[j] = T(0);
  bool nan = false;
  const int64_t row_stride = D;  // between neighbouring pixels of one head
  for (int64_t l = 0; l < d.L; ++l) {
    const int64_t h = d.h[l], w = d.w[l];
    const T* level = plane + d.start[l] * D;
    for (int64_t p = 0; p < d.P; ++p) {
      const int64_t k = l * d.P + p;
      const Corners<T> c(lp[2 * k], lp[2 * k + 1], w, h);
      if (!c.finite) {  // NaN in, NaN out (the NaN-step check must see it)
        nan = true;
        continue;
      }
      for (int dy = 0; dy < 2; ++dy) {
        const int64_t yi = c.y0 + dy;
        if (yi < 0 || yi >= h) continue;
        const T wy = dy ? c.fy : T(1) - c.fy;
        for (int dx = 0; dx < 2; ++dx) {
          const int64_t xi = c.x0 + dx;
          if (xi < 0 || xi >= w) continue;
          const T wgt = ap[k] * (dx ? c.fx : T(1) - c.fx) * wy;
          const T* __restrict v = level + (yi * w + xi) * row_stride;
          for (int64_t j = 0; j < D; ++j) acc[j] += wgt * v[j];
        }
      }
    }
  }
  if (nan) {
    std::fill(o, o + D, std::numeric_limits<T>::quiet_NaN());
  } else {
    std::copy(acc, acc + D, o);
  }
}

// Rows [begin, end) of batch*query. Compiled for AVX2 and for baseline x86-64, the version
// chosen at load time (GCC function multi-versioning): 2.2x faster on our machines. AVX2 has
// no fused multiply-add (FMA and AVX-512 would contract a * b + c and round differently), so
// both versions give the same bits and results do not depend on the machine.
template <typename T, int kD>
__attribute__((target_clones("avx2", "default"))) void DeformForwardRange(
    const DeformDims& d, const T* value, const T* loc, const T* wts, T* out, int64_t begin,
    int64_t end) {
  for (int64_t i = begin; i < end; ++i) {  // i = (b * M + m) * Lq + q
    const int64_t bm = i / d.Lq, q = i % d.Lq, b = bm / d.M, m = bm % d.M;
    const int64_t bqm = (b * d.Lq + q) * d.M + m;
    DeformForwardRow<T, kD>(d, value + bm * d.Lin * d.D, loc + bqm * d.L * d.P * 2,
                            wts + bqm * d.L * d.P, out + bqm * d.D);
  }
}

template <typename T, int kD>
void DeformForwardRows(const DeformDims& d, const T* value, const T* loc, const T* wts, T* out) {
  // Head by head: a thread's queries read one head's value plane (Lin x D), which stays in
  // cache, instead of every head's channels of each pixel.
  at::parallel_for(0, d.B * d.M * d.Lq, 1, [&](int64_t begin, int64_t end) {
    DeformForwardRange<T, kD>(d, value, loc, wts, out, begin, end);
  });
}

// The head sizes of our presets and the reference get a compile-time channel count. value:
// the head-major copy [B,M,Lin,D] of the value tensor.
template <typename T>
void DeformForward(const DeformDims& d, const T* value, const T* loc, const T* wts, T* out) {
  switch (d.D) {
    case 8: return DeformForwardRows<T, 8>(d, value, loc, wts, out);
    case 16: return DeformForwardRows<T, 16>(d, value, loc, wts, out);
    case 32: return DeformForwardRows<T, 32>(d, value, loc, wts, out);
    case 64: return DeformForwardRows<T, 64>(d, value, loc, wts, out);
    default: return DeformForwardRows<T, 0>(d, value, loc, wts, out);
  }
}

// Gradients of DeformForward. Each (batch, head) owns its value rows, so the value gradient
// is accumulated without races when the work is split over (batch, head).
template <typename T>
__attribute__((target_clones("avx2", "default"))) void DeformBackwardRange(
    const DeformDims& d, const T* value, const T* loc, const T* wts, const T* gout, T* gvalue,
    T* gloc, T* gwts, int64_t begin, int64_t end) {
  for (int64_t bm = begin; bm < end; ++bm) {
    const int64_t b = bm / d.M, m = bm % d.M;
    for (int64_t q = 0; q < d.Lq; ++q) {
      const int64_t bqm = (b * d.Lq + q) * d.M + m;
      const T* g = gout + bqm * d.D;
      const T* lp = loc + bqm * d.L * d.P * 2;
      const T* ap = wts + bqm * d.L * d.P;
      T* glp = gloc + bqm * d.L * d.P * 2;
      T* gap = gwts + bqm * d.L * d.P;
      for (int64_t l = 0; l < d.L; ++l) {
        const int64_t h = d.h[l], w = d.w[l];
        for (int64_t p = 0; p < d.P; ++p) {
          const int64_t k = l * d.P + p;
          const Corners<T> c(lp[2 * k], lp[2 * k + 1], w, h);
          if (!c.finite) {
            gap[k] = glp[2 * k] = glp[2 * k + 1] = std::numeric_limits<T>::quiet_NaN();
            continue;
          }
          T dot[2][2] = {{0, 0}, {0, 0}};  // g . v at each inside corner [dy][dx]
          for (int dy = 0; dy < 2; ++dy) {
            for (int dx = 0; dx < 2; ++dx) {
              const int64_t xi = c.x0 + dx, yi = c.y0 + dy;
              if (!Corners<T>::Inside(xi, yi, w, h)) continue;
              const int64_t row = ((b * d.Lin + d.start[l] + yi * w + xi) * d.M + m) * d.D;
              const T* v = value + row;
              T* gv = gvalue + row;
              const T wgt = ap[k] * (dx ? c.fx : T(1) - c.fx) * (dy ? c.fy : T(1) - c.fy);
              T acc = 0;
              for (int64_t j = 0; j < d.D; ++j) {
                acc += g[j] * v[j];
                gv[j] += wgt * g[j];
              }
              dot[dy][dx] = acc;
            }
          }
          const T fx = c.fx, fy = c.fy, a = ap[k];
          gap[k] = (1 - fx) * (1 - fy) * dot[0][0] + fx * (1 - fy) * dot[0][1] +
                   (1 - fx) * fy * dot[1][0] + fx * fy * dot[1][1];
          const T dfx = (1 - fy) * (dot[0][1] - dot[0][0]) + fy * (dot[1][1] - dot[1][0]);
          const T dfy = (1 - fx) * (dot[1][0] - dot[0][0]) + fx * (dot[1][1] - dot[0][1]);
          glp[2 * k] = a * dfx * T(w);
          glp[2 * k + 1] = a * dfy * T(h);
        }
      }
    }
  }
}

// Over (batch, head), as versioned and as exact as the forward (DeformForwardRange).
template <typename T>
void DeformBackward(const DeformDims& d, const T* value, const T* loc, const T* wts,
                    const T* gout, T* gvalue, T* gloc, T* gwts) {
  at::parallel_for(0, d.B * d.M, 1, [&](int64_t begin, int64_t end) {
    DeformBackwardRange<T>(d, value, loc, wts, gout, gvalue, gloc, gwts, begin, end);
  });
}

DeformDims MakeDeformDims(const torch::Tensor& value, const std::vector<int64_t>& hw,
                          const torch::Tensor& loc) {
  DeformDims d{value.size(0), value.size(1), value.size(2), value.size(3),
               loc.size(1),   loc.size(3),   loc.size(4),   {}, {}, {}};
  int64_t start = 0;
  for (int64_t l = 0; l < d.L; ++l) {
    d.h.push_back(hw[2 * l]);
    d.w.push_back(hw[2 * l + 1]);
    d.start.push_back(start);
    start += hw[2 * l] * hw[2 * l + 1];
  }
  THROW_CHECK_EQ(start, d.Lin, "deformable attention: level sizes do not add up to the value");
  return d;
}

class DeformAttnFunction : public torch::autograd::Function<DeformAttnFunction> {
 public:
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& value,
                               const torch::Tensor& loc, const torch::Tensor& weights,
                               std::vector<int64_t> hw) {
    const DeformDims d = MakeDeformDims(value, hw, loc);
    auto out = torch::empty({d.B, d.Lq, d.M * d.D}, value.options());
    const auto head_major = value.permute({0, 2, 1, 3}).contiguous();  // [B,M,Lin,D]
    AT_DISPATCH_FLOATING_TYPES(value.scalar_type(), "DeformForward", [&] {
      DeformForward<scalar_t>(d, head_major.data_ptr<scalar_t>(), loc.data_ptr<scalar_t>(),
                              weights.data_ptr<scalar_t>(), out.data_ptr<scalar_t>());
    });
    ctx->save_for_backward({value, loc, weights});
    ctx->saved_data["hw"] = hw;
    return out;
  }

  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grads) {
    const auto saved = ctx->get_saved_variables();
    const torch::Tensor &value = saved[0], &loc = saved[1], &weights = saved[2];
    const std::vector<int64_t> hw = ctx->saved_data["hw"].toIntVector();
    const DeformDims d = MakeDeformDims(value, hw, loc);
    const torch::Tensor gout = grads[0].contiguous();
    auto gvalue = torch::zeros_like(value);
    auto gloc = torch::empty_like(loc);
    auto gwts = torch::empty_like(weights);
    AT_DISPATCH_FLOATING_TYPES(value.scalar_type(), "DeformBackward", [&] {
      DeformBackward<scalar_t>(d, value.data_ptr<scalar_t>(), loc.data_ptr<scalar_t>(),
                               weights.data_ptr<scalar_t>(), gout.data_ptr<scalar_t>(),
                               gvalue.data_ptr<scalar_t>(), gloc.data_ptr<scalar_t>(),
                               gwts.data_ptr<scalar_t>());
    });
    return {gvalue, gloc, gwts, torch::Tensor()};
  }
};

// torch::dropout on CPU draws its mask with bernoulli_ (one 64-bit draw per element, in
// element order, from the default generator), divides it by 1 - p and multiplies: three
// passes, and bernoulli_'s serial loop alone costs about 15 ns per element. This draws the
// same numbers from the same generator state in one pass, so the masks, the outputs and the
// generator state afterwards are the ones torch::dropout gives (test: Dropout.*).
struct DropoutFunction : public torch::autograd::Function<DropoutFunction> {
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& x,
                               double p) {
    const auto xc = x.contiguous();
    auto noise = torch::empty_like(xc);
    auto out = torch::empty_like(xc);
    // The kept value as dropout computes it: a mask of ones divided by 1 - p.
    const double keep = 1.0 - p;
    AT_DISPATCH_FLOATING_TYPES(xc.scalar_type(), "traqpoint_dropout", [&] {
      const scalar_t scale = torch::ones({1}, xc.options()).div_(keep).item<scalar_t>();
      const scalar_t* in = xc.data_ptr<scalar_t>();
      scalar_t* nz = noise.data_ptr<scalar_t>();
      scalar_t* o = out.data_ptr<scalar_t>();
      const int64_t n = xc.numel();
      auto* gen = at::check_generator<at::CPUGeneratorImpl>(at::detail::getDefaultCPUGenerator());
      std::lock_guard<std::mutex> lock(gen->mutex_);
      at::mt19937 engine = gen->engine();  // a local copy: its draws inline
      constexpr uint64_t kMask = (uint64_t(1) << 53) - 1;
      constexpr double kUnit = 1.0 / double(uint64_t(1) << 53);
      for (int64_t i = 0; i < n; ++i) {
        const uint64_t hi = engine(), lo = engine();
        const double u = double(((hi << 32) | lo) & kMask) * kUnit;
        nz[i] = u < keep ? scale : scalar_t(0);
        o[i] = in[i] * nz[i];
      }
      gen->set_engine(engine);
    });
    ctx->save_for_backward({noise});
    return out;
  }
  static torch::autograd::tensor_list backward(torch::autograd::AutogradContext* ctx,
                                               torch::autograd::tensor_list grads) {
    const auto noise = ctx->get_saved_variables()[0];
    return {grads[0] * noise, torch::Tensor()};
  }
};

}  // namespace

torch::Tensor MSDeformAttnCoreFused(const torch::Tensor& value, const Shapes& shapes,
                                    const torch::Tensor& loc, const torch::Tensor& weights) {
  THROW_CHECK(value.device().is_cpu(), "the fused deformable attention runs on the CPU");
  THROW_CHECK(loc.scalar_type() == value.scalar_type() && weights.scalar_type() == value.scalar_type(),
              "deformable attention: value, locations and weights must share a dtype");
  std::vector<int64_t> hw;
  for (const auto& [h, w] : shapes) {
    hw.push_back(h);
    hw.push_back(w);
  }
  THROW_CHECK_EQ(int64_t(shapes.size()), loc.size(3));
  // Visible to profilers and OpCounter (model/op_count.h) like an aten op.
  RECORD_FUNCTION("traqpoint::ms_deform_attn", std::vector<c10::IValue>({value, loc, weights}));
  return DeformAttnFunction::apply(value.contiguous(), loc.contiguous(), weights.contiguous(), hw);
}

torch::Tensor MSDeformAttnCore(const torch::Tensor& value, const Shapes& shapes,
                               const torch::Tensor& loc, const torch::Tensor& weights) {
  const bool fused = value.device().is_cpu() &&
                     (value.scalar_type() == torch::kFloat || value.scalar_type() == torch::kDouble) &&
                     loc.scalar_type() == value.scalar_type() &&
                     weights.scalar_type() == value.scalar_type();
  return fused ? MSDeformAttnCoreFused(value, shapes, loc, weights)
               : MSDeformAttnCoreEmbeddingBag(value, shapes, loc, weights);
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

namespace {
// MSDeformAttn's sampling locations and attention weights without autograd on the CPU, in
// one pass over the queries: loc[b,q,m,l,p] = ref[b,q,l] + offset[b,q,m,l,p] / (w_l, h_l),
// and the softmax of the weight logits over each head's L x P samples. The ATen ops took
// three passes and 2.3 ms of a 37 ms extraction (a 12-wide softmax, a division and a 6-d
// broadcast add). offsets [B,Lq,M*L*P*2], logits [B,Lq,M*L*P], ref [1 or B,Lq,L,2].
void SamplingLocationsCpu(const torch::Tensor& offsets, const torch::Tensor& logits,
                          const torch::Tensor& reference_points, const Shapes& shapes, int64_t M,
                          int64_t P, torch::Tensor* loc, torch::Tensor* weights) {
  const int64_t B = offsets.size(0), Lq = offsets.size(1), L = int64_t(shapes.size());
  const auto off = offsets.contiguous(), lg = logits.contiguous();
  const auto ref = reference_points.contiguous().view({-1, Lq, L, 2});
  THROW_CHECK(ref.size(0) == 1 || ref.size(0) == B, "MSDeformAttn: reference points for ",
              ref.size(0), " images, queries for ", B);
  THROW_CHECK(ref.scalar_type() == torch::kFloat, "MSDeformAttn: float reference points");
  *loc = torch::empty({B, Lq, M, L, P, 2}, off.options());
  *weights = torch::empty({B, Lq, M, L, P}, off.options());
  std::vector<float> level_w(static_cast<size_t>(L)), level_h(static_cast<size_t>(L));
  for (int64_t l = 0; l < L; ++l) {
    level_w[size_t(l)] = float(shapes[size_t(l)].second);
    level_h[size_t(l)] = float(shapes[size_t(l)].first);
  }
  const float *op = off.data_ptr<float>(), *gp = lg.data_ptr<float>(), *rp = ref.data_ptr<float>();
  float *lp = loc->data_ptr<float>(), *wp = weights->data_ptr<float>();
  const bool shared_ref = ref.size(0) == 1;
  const int64_t S = L * P;
  at::parallel_for(0, B * Lq, 256, [&](int64_t begin, int64_t end) {
    for (int64_t bq = begin; bq < end; ++bq) {
      const float* r = rp + (shared_ref ? bq % Lq : bq) * L * 2;
      for (int64_t m = 0; m < M; ++m) {
        const float* g = gp + (bq * M + m) * S;
        float* w = wp + (bq * M + m) * S;
        float mx = g[0];
        for (int64_t k = 1; k < S; ++k) mx = std::max(mx, g[k]);
        float sum = 0.0f;
        for (int64_t k = 0; k < S; ++k) sum += (w[k] = std::exp(g[k] - mx));
        for (int64_t k = 0; k < S; ++k) w[k] /= sum;
        const float* o = op + (bq * M + m) * S * 2;
        float* dst = lp + (bq * M + m) * S * 2;
        for (int64_t l = 0; l < L; ++l)
          for (int64_t p = 0; p < P; ++p) {
            const int64_t k = (l * P + p) * 2;
            dst[k] = r[l * 2] + o[k] / level_w[size_t(l)];
            dst[k + 1] = r[l * 2 + 1] + o[k + 1] / level_h[size_t(l)];
          }
      }
    }
  });
}
}  // namespace

torch::Tensor MSDeformAttnImpl::forward(const torch::Tensor& query,
                                        const torch::Tensor& reference_points,
                                        const torch::Tensor& value_in, const Shapes& shapes) {
  using torch::indexing::Slice;
  const int64_t B = query.size(0), Lq = query.size(1), Lin = value_in.size(1);
  const int64_t M = n_heads_, L = n_levels_, P = n_points_, D = d_model_ / n_heads_;
  THROW_CHECK_EQ(int64_t(shapes.size()), L);
  auto value = LinearRows(value_proj, value_in).view({B, Lin, M, D});
  const auto offsets = LinearRows(sampling_offsets, query);
  const auto logits = LinearRows(attention_weights, query);
  torch::Tensor loc, weights;
  if (!torch::GradMode::is_enabled() && query.device().is_cpu() &&
      query.scalar_type() == torch::kFloat) {
    SamplingLocationsCpu(offsets, logits, reference_points, shapes, M, P, &loc, &weights);
  } else {
    weights = torch::softmax(logits.view({B, Lq, M, L * P}), -1).view({B, Lq, M, L, P});
    std::vector<float> norm_v;
    for (const auto& [h, w] : shapes) {
      norm_v.push_back(float(w));
      norm_v.push_back(float(h));
    }
    // offsets / (w_l, h_l) with the divisor laid out over the whole contiguous (level, point,
    // xy) row: the same divisions as broadcasting a [1,1,1,L,1,2] divisor, but a 2-d
    // broadcast that TensorIterator vectorises (the 6-d one took 2 ms per extraction).
    auto normalizer = torch::tensor(norm_v, query.options())
                          .view({L, 1, 2})
                          .expand({L, P, 2})
                          .reshape({1, L * P * 2});
    auto scaled = (offsets.reshape({B * Lq * M, L * P * 2}) / normalizer).view({B, Lq, M, L, P, 2});
    loc = reference_points.view({reference_points.size(0), Lq, 1, L, 1, 2}) + scaled;
  }
  const auto out = use_grid_sample_ ? MSDeformAttnCoreGridSample(value, shapes, loc, weights)
                                    : MSDeformAttnCore(value, shapes, loc, weights);
  return LinearRows(output_proj, out);
}

torch::Tensor Dropout(const torch::Tensor& x, double p, bool training) {
  if (!training || p == 0) return x;
  THROW_CHECK(p > 0 && p < 1, "dropout probability ", p, " is not in [0, 1)");
  if (x.device().is_cpu() && x.is_floating_point() && x.numel() > 0)
    return DropoutFunction::apply(x, p);
  return torch::dropout(x, p, true);
}

EncoderLayerImpl::EncoderLayerImpl(const EncoderConfig& cfg) {
  self_attn = register_module(
      "self_attn", MSDeformAttn(cfg.d_model, cfg.num_levels, cfg.num_heads, cfg.num_points));
  dropout = cfg.dropout;
  norm1 = register_module("norm1", nn::LayerNorm(nn::LayerNormOptions({cfg.d_model})));
  linear1 = register_module("linear1", nn::Linear(cfg.d_model, cfg.ffn_dim));
  linear2 = register_module("linear2", nn::Linear(cfg.ffn_dim, cfg.d_model));
  norm2 = register_module("norm2", nn::LayerNorm(nn::LayerNormOptions({cfg.d_model})));
}

torch::Tensor EncoderLayerImpl::forward(const torch::Tensor& src, const torch::Tensor& pos,
                                        const torch::Tensor& reference_points,
                                        const Shapes& shapes) {
  // Post-norm: attention on (src + pos) queries over src values, then a ReLU FFN.
  const bool tr = is_training();
  auto x = LayerNormLast(
      src + Dropout(self_attn(src + pos, reference_points, src, shapes), dropout, tr),
      norm1->weight, norm1->bias, norm1->options.eps());
  // In place: the FFN activation is the largest tensor of the encoder (tokens x ffn_dim).
  auto y = LinearRows(linear2, Dropout(LinearRows(linear1, x).relu_(), dropout, tr));
  return LayerNormLast(x + Dropout(y, dropout, tr), norm2->weight, norm2->bias,
                       norm2->options.eps());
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
