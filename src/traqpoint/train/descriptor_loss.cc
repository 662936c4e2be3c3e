// Stage-1 losses and ground-truth coarse correspondences.
#include "traqpoint/train/descriptor_loss.h"

#include <cmath>
#include <limits>
#include <vector>

#include "traqpoint/util/check.h"

namespace traqpoint {

namespace F = torch::nn::functional;

bool CoarseCorrespondenceOptions::Check() const {
  THROW_CHECK_GT(stride, 0, "stride");
  THROW_CHECK_GT(max_error, 0.0, "max_error");
  THROW_CHECK_GT(max_matches, 0, "max_matches");
  return true;
}

bool DescriptorLossOptions::Check() const {
  THROW_CHECK_GT(temperature, 0.0, "temperature");
  THROW_CHECK(focal_alpha >= 0 && focal_alpha <= 1, "focal_alpha ", focal_alpha);
  THROW_CHECK_GE(focal_gamma, 0.0, "focal_gamma");
  THROW_CHECK_GE(focal_weight, 0.0, "focal_weight");
  THROW_CHECK_GE(matchability_weight, 0.0, "matchability_weight");
  if (local_negatives < 0)
    THROW_USER_ERROR("--local-negatives must be >= 0 (cells), got ", local_negatives);
  return true;
}

namespace {

// Projects every coarse cell of image a into image b; returns coarse coordinates [h,w,2] in b
// and a validity mask [h,w] (depth present, in front of the camera).
std::pair<torch::Tensor, torch::Tensor> ProjectCells(const torch::Tensor& depth_a,
                                                     const torch::Tensor& K_a,
                                                     const torch::Tensor& K_b,
                                                     const torch::Tensor& T_ba, int stride) {
  const int64_t H = depth_a.size(0), W = depth_a.size(1);
  const int64_t h = H / stride, w = W / stride;
  const double off = (stride - 1) / 2.0;
  const auto cy = torch::arange(h, torch::kFloat).view({h, 1}).expand({h, w});
  const auto cx = torch::arange(w, torch::kFloat).view({1, w}).expand({h, w});
  const auto px = cx * stride + off, py = cy * stride + off;
  const auto ix = px.round().clamp(0, W - 1).to(torch::kLong);
  const auto iy = py.round().clamp(0, H - 1).to(torch::kLong);
  const auto d = depth_a.to(torch::kFloat).reshape({-1}).index({iy * W + ix});  // [h,w]
  const auto Kinv = torch::inverse(K_a.to(torch::kFloat));
  const auto hom = torch::stack({px, py, torch::ones_like(px)}, 2);  // [h,w,3]
  const auto pts = torch::matmul(hom, Kinv.t()) * d.unsqueeze(2);
  const auto T = T_ba.to(torch::kFloat);
  const auto pb = torch::matmul(pts, T.slice(0, 0, 3).slice(1, 0, 3).t()) +
                  T.slice(0, 0, 3).select(1, 3);
  const auto z = pb.select(2, 2);
  const auto proj = torch::matmul(pb / z.clamp_min(1e-6).unsqueeze(2), K_b.to(torch::kFloat).t());
  const auto coarse = (proj.slice(2, 0, 2) - off) / stride;
  return {coarse, (d > 0) & (z > 1e-6)};
}

}  // namespace

Correspondences CoarseCorrespondences(const torch::Tensor& depth0, const torch::Tensor& depth1,
                                      const torch::Tensor& K0, const torch::Tensor& K1,
                                      const torch::Tensor& T_1from0,
                                      const CoarseCorrespondenceOptions& o,
                                      c10::optional<at::Generator> gen) {
  o.Check();
  torch::NoGradGuard no_grad;
  THROW_CHECK_EQ(depth0.dim(), 2, "depth must be [H,W]");
  const auto T10 = T_1from0.to(torch::kFloat);
  const auto T01 = torch::inverse(T10);
  auto [c01, v0] = ProjectCells(depth0, K0, K1, T10, o.stride);
  auto [c10, v1] = ProjectCells(depth1, K1, K0, T01, o.stride);
  const int64_t h0 = c01.size(0), w0 = c01.size(1), h1 = c10.size(0), w1 = c10.size(1);
  const auto j = c01.round().to(torch::kLong);  // nearest cell in image 1
  const auto jx = j.select(2, 0), jy = j.select(2, 1);
  const auto inb = (jx >= 0) & (jx < w1) & (jy >= 0) & (jy < h1);
  const auto jxc = jx.clamp(0, w1 - 1), jyc = jy.clamp(0, h1 - 1);
  const auto flat_j = jyc * w1 + jxc;
  const auto back = c10.reshape({-1, 2}).index({flat_j.reshape({-1})}).view({h0, w0, 2});
  const auto v1j = v1.reshape({-1}).index({flat_j.reshape({-1})}).view({h0, w0});
  const auto cy = torch::arange(h0, torch::kFloat).view({h0, 1}).expand({h0, w0});
  const auto cx = torch::arange(w0, torch::kFloat).view({1, w0}).expand({h0, w0});
  const auto start = torch::stack({cx, cy}, 2);
  const auto err_back = (back - start).norm(2, 2);
  const auto err_fwd = (c01 - torch::stack({jxc, jyc}, 2).to(torch::kFloat)).norm(2, 2);
  const auto ok = v0 & inb & v1j & (err_back < o.max_error) & (err_fwd < o.max_error);
  auto idx = torch::nonzero(ok.reshape({-1})).view({-1});
  if (idx.numel() > o.max_matches) {
    idx = idx.index({torch::randperm(idx.numel(), gen, torch::kLong).slice(0, 0, o.max_matches)});
    idx = std::get<0>(idx.sort());
  }
  Correspondences c;
  c.cells0 = torch::stack({torch::remainder(idx, w0), torch::div(idx, w0, "floor")}, 1);
  const auto fj = flat_j.reshape({-1}).index({idx});
  c.cells1 = torch::stack({torch::remainder(fj, w1), torch::div(fj, w1, "floor")}, 1);
  return c;
}

Correspondences HomographyCorrespondences(const std::array<double, 9>& H, int height, int width,
                                          const CoarseCorrespondenceOptions& o,
                                          c10::optional<at::Generator> gen) {
  o.Check();
  THROW_CHECK(height > 0 && width > 0, "image size ", width, "x", height);
  const double det = H[0] * (H[4] * H[8] - H[5] * H[7]) - H[1] * (H[3] * H[8] - H[5] * H[6]) +
                     H[2] * (H[3] * H[7] - H[4] * H[6]);
  THROW_CHECK(std::isfinite(det) && std::abs(det) > 1e-12, "singular homography");
  // Inverse by the adjugate (the scale of a homography does not matter).
  const std::array<double, 9> G = {H[4] * H[8] - H[5] * H[7], H[2] * H[7] - H[1] * H[8],
                                    H[1] * H[5] - H[2] * H[4], H[5] * H[6] - H[3] * H[8],
                                    H[0] * H[8] - H[2] * H[6], H[2] * H[3] - H[0] * H[5],
                                    H[3] * H[7] - H[4] * H[6], H[1] * H[6] - H[0] * H[7],
                                    H[0] * H[4] - H[1] * H[3]};
  // Maps a pixel by M; false when it goes to or behind infinity.
  const auto apply = [](const std::array<double, 9>& M, double x, double y, double* u,
                        double* v) {
    const double z = M[6] * x + M[7] * y + M[8];
    if (!(std::abs(z) > 1e-12)) return false;
    *u = (M[0] * x + M[1] * y + M[2]) / z;
    *v = (M[3] * x + M[4] * y + M[5]) / z;
    return std::isfinite(*u) && std::isfinite(*v);
  };
  // H and G may differ in sign: w of a visible point must be positive under H.
  const auto in_front = [](const std::array<double, 9>& M, double x, double y) {
    return M[6] * x + M[7] * y + M[8] > 0;
  };
  const double sign = in_front(H, 0.5 * width, 0.5 * height) ? 1.0 : -1.0;
  std::array<double, 9> Hs = H, Gs = G;
  for (double& v : Hs) v *= sign;
  const double gsign = in_front(G, 0.5 * width, 0.5 * height) ? 1.0 : -1.0;
  for (double& v : Gs) v *= gsign;

  const int s = o.stride;
  const int64_t h = height / s, w = width / s;
  const double off = (s - 1) / 2.0;
  std::vector<int64_t> idx, target;
  for (int64_t cy = 0; cy < h; ++cy) {
    for (int64_t cx = 0; cx < w; ++cx) {
      double u, v;
      if (!in_front(Hs, s * cx + off, s * cy + off) ||
          !apply(Hs, s * cx + off, s * cy + off, &u, &v))
        continue;
      const double fx = (u - off) / s, fy = (v - off) / s;  // coarse position in image 1
      const double jx = std::round(fx), jy = std::round(fy);
      if (jx < 0 || jy < 0 || jx >= w || jy >= h) continue;
      if (std::hypot(fx - jx, fy - jy) >= o.max_error) continue;
      double bx, by;
      if (!in_front(Gs, s * jx + off, s * jy + off) ||
          !apply(Gs, s * jx + off, s * jy + off, &bx, &by))
        continue;
      const double ex = (bx - off) / s, ey = (by - off) / s;  // back in image 0, coarse
      if (std::round(ex) != cx || std::round(ey) != cy) continue;
      if (std::hypot(ex - cx, ey - cy) >= o.max_error) continue;
      idx.push_back(cy * w + cx);
      target.push_back(int64_t(jy) * w + int64_t(jx));
    }
  }
  const auto opts = torch::TensorOptions().dtype(torch::kLong);
  torch::Tensor i0 = torch::tensor(idx, opts), i1 = torch::tensor(target, opts);
  if (i0.numel() > o.max_matches) {
    const auto keep =
        std::get<0>(torch::randperm(i0.numel(), gen, opts).slice(0, 0, o.max_matches).sort());
    i0 = i0.index({keep});
    i1 = i1.index({keep});
  }
  Correspondences c;
  c.cells0 = torch::stack({torch::remainder(i0, w), torch::div(i0, w, "floor")}, 1);
  c.cells1 = torch::stack({torch::remainder(i1, w), torch::div(i1, w, "floor")}, 1);
  return c;
}

torch::Tensor DualSoftmax(const torch::Tensor& d0, const torch::Tensor& d1, double temperature) {
  const auto s = temperature * torch::matmul(d0, d1.t());
  return torch::softmax(s, 0) * torch::softmax(s, 1);
}

namespace {

// log P_ii of the dual softmax, fused: S = T d0 d1^T is exponentiated once in place and both
// normalisers are plain sums of that one matrix E = exp(S), since |S| <= T for unit rows (no
// max subtraction needed below T = 40). Backward, from g = dL/dlog P_ii:
//   dS_ij = 2 g_i [i = j] - E_ij (g_i / rowsum_i + g_j / colsum_j),
// one pass over E and two matrix products. The generic autograd graph of two log-sum-exps
// makes about three times as many passes over M x M memory, which is what limits this loss.
class DualSoftmaxLogDiagonal : public torch::autograd::Function<DualSoftmaxLogDiagonal> {
 public:
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& d0,
                               const torch::Tensor& d1, double temperature) {
    torch::Tensor e = torch::mm(d0, d1.t()).mul_(temperature);
    const torch::Tensor diag = e.diagonal().clone();
    e.exp_();
    const torch::Tensor row = e.sum(1), col = e.sum(0);
    ctx->save_for_backward({d0, d1, e, row, col});
    ctx->saved_data["t"] = temperature;
    return 2.0 * diag - row.log() - col.log();
  }

  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grads) {
    const auto saved = ctx->get_saved_variables();
    const torch::Tensor &d0 = saved[0], &d1 = saved[1], &e = saved[2], &row = saved[3],
                        &col = saved[4];
    const double t = ctx->saved_data["t"].toDouble();
    const torch::Tensor g = grads[0];
    torch::Tensor ds = e * (g / row).unsqueeze(1);
    ds.addcmul_(e, (g / col).unsqueeze(0)).neg_();
    ds.diagonal().add_(2.0 * g);
    ds.mul_(t);
    return {torch::mm(ds, d1), torch::mm(ds.t(), d0), torch::Tensor()};
  }
};

}  // namespace

torch::Tensor DualSoftmaxDiagonal(const torch::Tensor& d0, const torch::Tensor& d1,
                                  double temperature) {
  THROW_CHECK_EQ(d0.size(0), d1.size(0), "DualSoftmaxDiagonal: row i of d0 pairs with row i of d1");
  // The fused path needs |S| <= 40 so that exp(S) and its sums stay finite in float: unit rows
  // and a temperature up to 40. Anything else takes the generic log-sum-exp graph.
  const auto unit = [](const torch::Tensor& d) {
    return d.numel() == 0 ||
           (d.detach().norm(2, 1) - 1.0).abs().max().item<double>() < 1e-3;
  };
  if (d0.dim() == 2 && d1.dim() == 2 && temperature > 0 && temperature <= 40.0 && unit(d0) &&
      unit(d1)) {
    return DualSoftmaxLogDiagonal::apply(d0.contiguous(), d1.contiguous(), temperature).exp();
  }
  // P_ii = exp(S_ii - lse_k S_ik) * exp(S_ii - lse_k S_ki).
  const auto s = temperature * torch::matmul(d0, d1.t());
  const auto log_p = 2.0 * s.diagonal() - torch::logsumexp(s, 1) - torch::logsumexp(s, 0);
  return log_p.exp();
}

torch::Tensor DualSoftmaxDiagonalWithNegatives(const torch::Tensor& d0, const torch::Tensor& d1,
                                               const torch::Tensor& neg0,
                                               const torch::Tensor& neg1,
                                               const torch::Tensor& valid0,
                                               const torch::Tensor& valid1, double temperature) {
  THROW_CHECK_EQ(d0.size(0), d1.size(0), "row i of d0 pairs with row i of d1");
  THROW_CHECK(neg0.dim() == 3 && neg1.dim() == 3 && neg0.size(0) == d0.size(0) &&
                  neg1.size(0) == d0.size(0),
              "negatives must be [M,K,D]");
  const auto s = temperature * torch::matmul(d0, d1.t());
  // Logits of each pair's own negatives; left-out ones get -inf (exp = 0).
  const auto own = [&](const torch::Tensor& anchor, const torch::Tensor& neg,
                       const torch::Tensor& valid) {
    const auto l = temperature * (neg * anchor.unsqueeze(1)).sum(2);
    return l.masked_fill(valid.logical_not(), -std::numeric_limits<float>::infinity());
  };
  const auto row = torch::logsumexp(torch::cat({s, own(d0, neg1, valid1)}, 1), 1);
  const auto col = torch::logsumexp(torch::cat({s.t(), own(d1, neg0, valid0)}, 1), 1);
  return (2.0 * s.diagonal() - row - col).exp();
}

namespace {

// The L2-normalised descriptors [M,D] of the cells at flat indices y*w+x [M] of desc [D,h,w].
torch::Tensor CellDescriptors(const torch::Tensor& desc, const torch::Tensor& flat) {
  const auto d = desc.reshape({desc.size(0), -1}).index_select(1, flat).t();
  return F::normalize(d, F::NormalizeFuncOptions().dim(1));
}

}  // namespace

std::pair<torch::Tensor, torch::Tensor> NeighbourDescriptors(const torch::Tensor& desc,
                                                             const torch::Tensor& cells,
                                                             int radius) {
  THROW_CHECK_EQ(desc.dim(), 3, "descriptor map must be [D,h,w]");
  THROW_CHECK_GT(radius, 0, "neighbour radius");
  const int64_t h = desc.size(1), w = desc.size(2), r = radius, o = 0;
  // (x, y): -x, +x, -y, +y, then the diagonals (-,-), (+,-), (-,+), (+,+).
  const auto offsets = torch::tensor({-r, o, r, o, o, -r, o, r, -r, -r, r, -r, -r, r, r, r},
                                     cells.options()).view({1, 8, 2});
  const auto n = cells.unsqueeze(1) + offsets;  // [M,8,2]
  const auto x = n.select(2, 0), y = n.select(2, 1);
  const auto inside = (x >= 0) & (x < w) & (y >= 0) & (y < h);
  const auto flat = (y.clamp(0, h - 1) * w + x.clamp(0, w - 1)).reshape({-1});
  return {CellDescriptors(desc, flat).view({cells.size(0), 8, -1}), inside};
}

torch::Tensor FocalPositiveLoss(const torch::Tensor& p, double alpha, double gamma) {
  const auto pc = p.clamp(1e-6, 1.0);
  return (-alpha * torch::pow(1 - pc, gamma) * torch::log(pc)).mean();
}

torch::Tensor FocalBce(const torch::Tensor& prob, const torch::Tensor& target, double alpha,
                       double gamma) {
  const auto p = prob.clamp(1e-6, 1 - 1e-6);
  const auto pos = -alpha * target * torch::pow(1 - p, gamma) * torch::log(p);
  const auto neg = -(1 - alpha) * (1 - target) * torch::pow(p, gamma) * torch::log(1 - p);
  return (pos + neg).mean();
}

DescriptorLossParts DescriptorPairLoss(const torch::Tensor& desc0, const torch::Tensor& desc1,
                                       const torch::Tensor& match0, const torch::Tensor& match1,
                                       const Correspondences& corr,
                                       const DescriptorLossOptions& o) {
  o.Check();
  THROW_CHECK_EQ(desc0.dim(), 3, "descriptor maps must be [D,h,w]");
  THROW_CHECK_GT(corr.cells0.size(0), 0, "a pair without correspondences");
  auto gather = [](const torch::Tensor& desc, const torch::Tensor& cells) {
    return CellDescriptors(desc, cells.select(1, 1) * desc.size(2) + cells.select(1, 0));
  };
  const auto d0 = gather(desc0, corr.cells0), d1 = gather(desc1, corr.cells1);
  torch::Tensor pos;
  if (o.local_negatives > 0) {
    const auto [n0, v0] = NeighbourDescriptors(desc0, corr.cells0, o.local_negatives);
    const auto [n1, v1] = NeighbourDescriptors(desc1, corr.cells1, o.local_negatives);
    pos = DualSoftmaxDiagonalWithNegatives(d0, d1, n0, n1, v0, v1, o.temperature);
  } else {
    pos = o.fused_diagonal ? DualSoftmaxDiagonal(d0, d1, o.temperature)
                           : DualSoftmax(d0, d1, o.temperature).diagonal();
  }
  DescriptorLossParts parts;
  parts.dual_softmax = FocalPositiveLoss(pos, o.focal_alpha, o.focal_gamma);
  auto target = [](const torch::Tensor& match, const torch::Tensor& cells) {
    auto t = torch::zeros({match.size(-2) * match.size(-1)}, match.options());
    t.index_fill_(0, cells.select(1, 1) * match.size(-1) + cells.select(1, 0), 1.0);
    return t.view({match.size(-2), match.size(-1)});
  };
  const auto m0 = match0.reshape({match0.size(-2), match0.size(-1)});
  const auto m1 = match1.reshape({match1.size(-2), match1.size(-1)});
  parts.matchability = 0.5 * (FocalBce(m0, target(m0, corr.cells0), o.focal_alpha, o.focal_gamma) +
                              FocalBce(m1, target(m1, corr.cells1), o.focal_alpha, o.focal_gamma));
  parts.total = o.focal_weight * parts.dual_softmax + o.matchability_weight * parts.matchability;
  parts.mean_positive_prob = pos.detach().mean().item<double>();
  return parts;
}

}  // namespace traqpoint
