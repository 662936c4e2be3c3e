// Stage-2 rewards: visibility, rank, distinctiveness, per-track aggregation.
#include "traqpoint/train/rewards.h"

#include <cmath>
#include <limits>

#include "traqpoint/features/detect.h"
#include "traqpoint/util/check.h"

namespace traqpoint {

namespace F = torch::nn::functional;

bool RewardOptions::Check() const {
  THROW_CHECK_GT(depth_rel_thresh, 0.0, "depth_rel_thresh");
  THROW_CHECK(desc_cos_thresh > -1 && desc_cos_thresh < 1, "desc_cos_thresh ", desc_cos_thresh);
  THROW_CHECK_GE(rank_patch, 0, "rank_patch");
  THROW_CHECK(redetect_radius >= 0 && std::isfinite(redetect_radius),
              "--redetect-radius must be >= 0, got ", redetect_radius);
  THROW_CHECK_GE(redetect_topk, 0, "--redetect-topk");
  THROW_CHECK(!(parity && redetect_radius > 0), "the re-detection term has no parity mode");
  THROW_CHECK(rank_floor >= 0 && rank_floor < 1, "rank_floor ", rank_floor);
  THROW_CHECK_GT(ratio_max, 0.0, "ratio_max");
  THROW_CHECK(use_rank || use_dist, "at least one of the rank and distinctiveness rewards");
  THROW_CHECK(aggregation == "reference" || aggregation == "paper",
              "--reward-aggregation must be reference or paper, not ", aggregation);
  THROW_CHECK(rank_gate == "visible" || rank_gate == "in-view",
              "--rank-gate must be visible or in-view, not ", rank_gate);
  THROW_CHECK(!(parity && rank_gate != "visible"), "--rank-gate in-view has no parity mode");
  return true;
}

int RewardOptions::RankPatch(int64_t image_height) const {
  if (rank_patch > 0) return rank_patch;
  return std::max(1, static_cast<int>(std::lround(60.0 * image_height / 480.0)));
}

torch::Tensor SampleBilinear(const torch::Tensor& map, const torch::Tensor& uv, int64_t image_h,
                             int64_t image_w) {
  THROW_CHECK_EQ(map.dim(), 4, "map must be [B,C,h,w]");
  THROW_CHECK_EQ(uv.dim(), 3, "uv must be [B,N,2]");
  const auto gx = uv.select(2, 0) * (2.0 / (image_w - 1)) - 1.0;
  const auto gy = uv.select(2, 1) * (2.0 / (image_h - 1)) - 1.0;
  const auto grid = torch::stack({gx, gy}, 2).unsqueeze(1).to(map.dtype());  // [B,1,N,2]
  const auto s = F::grid_sample(map, grid,
                                F::GridSampleFuncOptions()
                                    .mode(torch::kBilinear)
                                    .padding_mode(torch::kZeros)
                                    .align_corners(true));  // [B,C,1,N]
  return s.squeeze(2).permute({0, 2, 1}).contiguous();
}

torch::Tensor SamplePixel(const torch::Tensor& map, const torch::Tensor& uv, bool truncate) {
  THROW_CHECK_EQ(map.dim(), 3, "map must be [B,H,W]");
  const int64_t b = map.size(0), h = map.size(1), w = map.size(2);
  auto px = truncate ? uv.trunc() : uv.round();
  const auto x = px.select(2, 0).clamp(0, w - 1).to(torch::kLong);
  const auto y = px.select(2, 1).clamp(0, h - 1).to(torch::kLong);
  return map.reshape({b, -1}).gather(1, y * w + x);
}

torch::Tensor Unproject(const torch::Tensor& uv, const torch::Tensor& depth,
                        const torch::Tensor& K) {
  const auto ones = torch::ones_like(uv.select(2, 0)).unsqueeze(2);
  const auto h = torch::cat({uv, ones}, 2);                       // [B,N,3]
  const auto rays = torch::matmul(h, torch::inverse(K).transpose(1, 2));  // [B,N,3]
  return rays * depth.unsqueeze(2);
}

Projection ProjectPoints(const torch::Tensor& points, const torch::Tensor& T,
                         const torch::Tensor& K) {
  const auto R = T.slice(1, 0, 3).slice(2, 0, 3);
  const auto t = T.slice(1, 0, 3).select(2, 3);  // [B,3]
  const auto pc = torch::matmul(points, R.transpose(1, 2)) + t.unsqueeze(1);
  Projection out;
  out.z = pc.select(2, 2);
  // K first, then the division by the clamped depth (as the reference): for points behind or
  // at the camera the principal-point term is scaled too.
  const auto zc = out.z.clamp_min(1e-6).unsqueeze(2);
  const auto p = torch::matmul(pc, K.transpose(1, 2));
  out.uv = (p.slice(2, 0, 2) / zc).contiguous();
  return out;
}

torch::Tensor RankScore(const torch::Tensor& rank, double rank_floor) {
  return ((rank - rank_floor) / (1.0 - rank_floor)).clamp(0, 1);
}

torch::Tensor DistinctivenessScore(const torch::Tensor& ratio, double ratio_max) {
  return ((ratio_max - ratio) / ratio_max).clamp(0, 1);
}

RankResult RankReward(const torch::Tensor& logits, const torch::Tensor& uv, int patch,
                      double rank_floor, bool parity) {
  THROW_CHECK_EQ(logits.dim(), 4, "logits must be [B,1,H,W]");
  const int64_t b = logits.size(0), h = logits.size(2), w = logits.size(3);
  const int64_t n = uv.size(1), g = patch;
  THROW_CHECK(g > 0 && g <= h && g <= w, "rank patch ", g, " does not fit a ", h, "x", w,
              " image");
  RankResult r;
  r.proj_logit = SampleBilinear(logits, uv, h, w).select(2, 0);  // [B,N]
  const auto u = uv.select(2, 0).clamp(0, w - 1);
  const auto v = uv.select(2, 1).clamp(0, h - 1);
  auto cx = torch::floor(u / g).to(torch::kLong);
  auto cy = torch::floor(v / g).to(torch::kLong);
  torch::Tensor x0, y0;
  if (parity) {
    // Reference: cells of the floor(H/G) x floor(W/G) grid, row-major index not clamped.
    const int64_t ncols = w / g, nrows = h / g;
    r.cell = cy * ncols + cx;
    THROW_CHECK(r.cell.max().item<int64_t>() < nrows * ncols,
                "parity rank cell index out of range (image not a multiple of the patch)");
    x0 = torch::remainder(r.cell, ncols) * g;
    y0 = torch::div(r.cell, ncols, "floor") * g;
  } else {
    const int64_t ncols = (w + g - 1) / g;
    r.cell = cy * ncols + cx;
    x0 = (cx * g).clamp(0, w - g);
    y0 = (cy * g).clamp(0, h - g);
  }
  const auto off = torch::arange(g, torch::kLong);
  const auto dy = off.view({g, 1}).expand({g, g}).reshape({1, 1, g * g});
  const auto dx = off.view({1, g}).expand({g, g}).reshape({1, 1, g * g});
  const auto idx = (y0.unsqueeze(2) + dy) * w + (x0.unsqueeze(2) + dx);  // [B,N,G*G]
  const auto vals =
      logits.reshape({b, h * w}).gather(1, idx.reshape({b, n * g * g})).view({b, n, g * g});
  r.count = (vals < r.proj_logit.unsqueeze(2)).sum(2);
  r.rank = r.count.to(torch::kFloat) / static_cast<float>(g * g);
  r.score = RankScore(r.rank, rank_floor);
  return r;
}

torch::Tensor RedetectScore(const torch::Tensor& logits, const torch::Tensor& uv, double radius,
                            int64_t topk, torch::Tensor* distance) {
  THROW_CHECK_EQ(logits.dim(), 4, "logits must be [B,1,H,W]");
  THROW_CHECK(radius > 0, "re-detection radius must be > 0");
  const int64_t b = logits.size(0), h = logits.size(2), w = logits.size(3);
  // The maxima of the scores' 5x5 windows, found by extraction's NMS (without its
  // re-admission rounds); the logits rank them.
  const auto is_max = SimpleNms(torch::sigmoid(logits), 2, 0) > 0;
  const float ninf = -std::numeric_limits<float>::infinity();
  const auto peaks = logits.masked_fill(~is_max, ninf).reshape({b, h * w});
  const int64_t k = std::min<int64_t>(std::max<int64_t>(topk, 1), h * w);
  const auto top = peaks.topk(k, 1);
  const auto idx = std::get<1>(top);
  const auto valid = std::get<0>(top) > ninf;  // fewer maxima than k: the rest are not points
  const auto kp = torch::stack({torch::remainder(idx, w), torch::div(idx, w, "floor")}, 2)
                      .to(torch::kFloat);  // [B,K,2] (x,y)
  auto d = torch::cdist(uv.to(torch::kFloat), kp, 2.0, /*compute_mode=*/2);  // [B,N,K]
  d = d.masked_fill(~valid.unsqueeze(1), std::numeric_limits<float>::infinity());
  const auto nearest = std::get<0>(d.min(2));
  if (distance) *distance = nearest;
  return (1.0 - nearest / radius).clamp(0, 1);
}

torch::Tensor DistinctivenessRatio(const torch::Tensor& ref_desc, const torch::Tensor& tgt_desc,
                                   const torch::Tensor& distractor, bool exact) {
  THROW_CHECK_EQ(ref_desc.dim(), 3, "ref_desc must be [B,N,D]");
  THROW_CHECK(ref_desc.sizes() == tgt_desc.sizes(), "descriptor shapes differ");
  const int64_t n = ref_desc.size(1);
  // Exact Euclidean distances by default (the ratio is thresholded); torch's default
  // matmul shortcut for large N in parity mode, as the reference gets it.
  auto d = exact ? torch::cdist(ref_desc, tgt_desc, 2.0, /*compute_mode=*/2)
                 : torch::cdist(ref_desc, tgt_desc, 2.0);  // [B,N,N]
  const auto diag = d.diagonal(0, 1, 2);
  const float inf = std::numeric_limits<float>::infinity();
  auto others = d.masked_fill(torch::eye(n, torch::kBool).unsqueeze(0), inf);
  if (distractor.defined()) others = others.masked_fill(~distractor.unsqueeze(1), inf);
  const auto nearest = std::get<0>(others.min(2));
  return diag / (nearest + 1e-8);
}

namespace {

struct Shapes {
  int64_t b, f, h, w, n;
};

Shapes CheckInputs(const TrackRewardInputs& in) {
  THROW_CHECK_EQ(in.depths.dim(), 4, "depths must be [B,F,H,W]");
  Shapes s{in.depths.size(0), in.depths.size(1), in.depths.size(2), in.depths.size(3),
           in.coords.size(1)};
  THROW_CHECK_GE(s.f, 2, "a sequence needs a reference and at least one target");
  THROW_CHECK(in.coords.dim() == 3 && in.coords.size(0) == s.b && in.coords.size(2) == 2,
              "coords must be [B,N,2]");
  THROW_CHECK(in.intrinsics.dim() == 4 && in.intrinsics.size(1) == s.f,
              "intrinsics must be [B,F,3,3]");
  THROW_CHECK(in.target_from_ref.dim() == 4 && in.target_from_ref.size(1) == s.f - 1,
              "target_from_ref must be [B,F-1,4,4]");
  THROW_CHECK(in.desc_maps.dim() == 5 && in.desc_maps.size(1) == s.f,
              "desc_maps must be [B,F,D,h,w]");
  THROW_CHECK(in.logits.dim() == 5 && in.logits.size(1) == s.f && in.logits.size(3) == s.h &&
                  in.logits.size(4) == s.w,
              "logits must be [B,F,1,H,W]");
  return s;
}

// The per-target pieces shared by the track and match rewards.
struct TargetPieces {
  torch::Tensor uv, z, in_bounds, target_depth, depth_ok, similarity, desc_ok, visible, in_view;
  torch::Tensor tgt_n;
};

TargetPieces ComputeTarget(const TrackRewardInputs& in, const Shapes& s, int64_t t,
                           const torch::Tensor& points, const torch::Tensor& ref_valid,
                           const torch::Tensor& ref_n, const RewardOptions& o) {
  TargetPieces p;
  const auto proj = ProjectPoints(points, in.target_from_ref.select(1, t - 1).to(torch::kFloat),
                                  in.intrinsics.select(1, t).to(torch::kFloat));
  p.uv = proj.uv;
  p.z = proj.z.clamp_min(1e-6);
  const auto u = p.uv.select(2, 0), v = p.uv.select(2, 1);
  if (o.parity) {
    p.in_bounds = (u >= 0) & (u < s.w) & (v >= 0) & (v < s.h);
  } else {
    // Bilinear sampling is defined up to the last pixel centre.
    p.in_bounds = (u >= 0) & (u <= s.w - 1) & (v >= 0) & (v <= s.h - 1);
  }
  p.target_depth = SamplePixel(in.depths.select(1, t), p.uv, o.parity);
  const auto rel = (p.z - p.target_depth).abs() / p.target_depth.clamp_min(1e-6);
  p.depth_ok = (rel < o.depth_rel_thresh) | (p.target_depth <= 0) | ~ref_valid;
  p.tgt_n = F::normalize(SampleBilinear(in.desc_maps.select(1, t), p.uv, s.h, s.w),
                         F::NormalizeFuncOptions().dim(2));
  // Without reference depth the projection is meaningless: a zero vector, like off-image.
  if (!o.parity) p.tgt_n = p.tgt_n * ref_valid.unsqueeze(2).to(p.tgt_n.dtype());
  p.similarity = (ref_n * p.tgt_n).sum(2);
  p.desc_ok = p.similarity > o.desc_cos_thresh;
  p.in_view = p.in_bounds & p.depth_ok & ref_valid;
  p.visible = o.parity ? p.in_bounds & p.depth_ok & p.desc_ok : p.in_view & p.desc_ok;
  return p;
}

bool ReferenceAggregation(const RewardOptions& o) {
  return o.parity || o.aggregation == "reference";
}

void Aggregate(const RewardOptions& o, TrackRewardResult* r) {
  torch::Tensor in_view = r->in_bounds;
  // Outside parity mode a point without reference depth has no real projection; it is a
  // point the policy should not pick, so it is in view and failing in every target.
  if (!o.parity) in_view = in_view | ~r->ref_depth_valid.unsqueeze(1);
  r->count = (ReferenceAggregation(o) ? in_view : r->visible).to(torch::kFloat).sum(1);
  r->accumulated = r->frame_reward.sum(1);
  r->counted = r->count > 0;
  r->per_point = (r->accumulated / r->count.clamp_min(1)) * r->counted;
  const auto total = r->per_point.sum(1) / r->counted.sum(1).clamp_min(1).to(torch::kFloat);
  r->total = total * o.w_track;
  const auto vis = r->visible.to(torch::kFloat);
  const auto nvis = vis.sum({1, 2}).clamp_min(1);
  // The mean over the pairs that can earn the rank term (its gate).
  const auto nrank =
      o.rank_gate == "in-view" ? r->in_view.to(torch::kFloat).sum({1, 2}).clamp_min(1) : nvis;
  r->mean_rank_part = r->rank_score.sum({1, 2}) / nrank;
  r->mean_dist_part = r->ratio_score.sum({1, 2}) / nvis;
  r->visible_fraction = vis.mean().item<double>();
  // A point without reference depth has no real projection: never in view.
  r->in_view_fraction = r->in_view.to(torch::kFloat).mean().item<double>();
}

TrackRewardResult ComputeReward(const TrackRewardInputs& in, const RewardOptions& o,
                                bool match_reward) {
  o.Check();
  torch::NoGradGuard no_grad;
  const Shapes s = CheckInputs(in);
  TrackRewardResult r;
  const auto coords = in.coords.to(torch::kFloat);
  const auto depths = in.depths.to(torch::kFloat);
  r.ref_depth = SamplePixel(depths.select(1, 0), coords, o.parity);
  r.ref_depth_valid = r.ref_depth > 0;
  r.ref_points = Unproject(coords, r.ref_depth, in.intrinsics.select(1, 0).to(torch::kFloat));
  r.ref_desc = SampleBilinear(in.desc_maps.select(1, 0).to(torch::kFloat), coords, s.h, s.w);
  const auto ref_n = F::normalize(r.ref_desc, F::NormalizeFuncOptions().dim(2));
  const int patch = o.RankPatch(s.h);
  const int64_t last = match_reward ? 2 : s.f;
  std::vector<torch::Tensor> uv, z, inb, td, dok, sim, desc_ok, vis, inv, pl, cell, cnt, rank, rs,
      ratio, ras, fr;
  TrackRewardInputs fin = in;
  fin.depths = depths;
  fin.desc_maps = in.desc_maps.to(torch::kFloat);
  for (int64_t t = 1; t < last; ++t) {
    const auto p = ComputeTarget(fin, s, t, r.ref_points, r.ref_depth_valid, ref_n, o);
    const auto rk = RankReward(in.logits.select(1, t).to(torch::kFloat), p.uv, patch,
                               o.rank_floor, o.parity);
    // Reference aggregation: all N projections are distractors (off-image and depth-less ones
    // as zero vectors, distance 1); paper: the in-image ones only.
    const auto ra = DistinctivenessRatio(ref_n, p.tgt_n,
                                         ReferenceAggregation(o) ? torch::Tensor() : p.in_bounds,
                                         !o.parity);
    const auto visf = p.visible.to(torch::kFloat);
    const auto rank_gate = o.rank_gate == "in-view" ? p.in_view.to(torch::kFloat) : visf;
    torch::Tensor rank_score =
        (o.redetect_radius > 0
             ? RedetectScore(in.logits.select(1, t).to(torch::kFloat), p.uv, o.redetect_radius,
                             o.redetect_topk > 0 ? o.redetect_topk : s.n)
             : rk.score) *
        rank_gate;
    torch::Tensor ratio_score = DistinctivenessScore(ra, o.ratio_max) * visf;
    torch::Tensor frame;
    if (match_reward) {
      frame = (ra < 1.0).to(torch::kFloat) * visf;
    } else {
      frame = torch::zeros_like(visf);
      if (o.use_rank) frame = frame + rank_score;
      if (o.use_dist) frame = frame + ratio_score;
      if (o.average_parts && o.use_rank && o.use_dist) frame = frame * 0.5;
    }
    uv.push_back(p.uv), z.push_back(p.z), inb.push_back(p.in_bounds);
    td.push_back(p.target_depth), dok.push_back(p.depth_ok), sim.push_back(p.similarity);
    desc_ok.push_back(p.desc_ok), vis.push_back(p.visible), inv.push_back(p.in_view);
    pl.push_back(rk.proj_logit);
    cell.push_back(rk.cell), cnt.push_back(rk.count), rank.push_back(rk.rank);
    rs.push_back(rank_score), ratio.push_back(ra), ras.push_back(ratio_score);
    fr.push_back(frame);
  }
  r.uv = torch::stack(uv, 1), r.z = torch::stack(z, 1), r.in_bounds = torch::stack(inb, 1);
  r.target_depth = torch::stack(td, 1), r.depth_ok = torch::stack(dok, 1);
  r.similarity = torch::stack(sim, 1), r.desc_ok = torch::stack(desc_ok, 1);
  r.visible = torch::stack(vis, 1), r.in_view = torch::stack(inv, 1);
  r.proj_logit = torch::stack(pl, 1);
  r.cell = torch::stack(cell, 1), r.rank_count = torch::stack(cnt, 1);
  r.rank = torch::stack(rank, 1), r.rank_score = torch::stack(rs, 1);
  r.ratio = torch::stack(ratio, 1), r.ratio_score = torch::stack(ras, 1);
  r.frame_reward = torch::stack(fr, 1);
  Aggregate(o, &r);
  return r;
}

}  // namespace

TrackRewardResult ComputeTrackReward(const TrackRewardInputs& in, const RewardOptions& options) {
  return ComputeReward(in, options, false);
}

TrackRewardResult ComputeMatchReward(const TrackRewardInputs& in, const RewardOptions& options) {
  return ComputeReward(in, options, true);
}

}  // namespace traqpoint
