// Stage-2 policy pieces: sampler, REINFORCE, entropy, FAST warm-up, schedules.
#include "traqpoint/train/policy.h"

#include <algorithm>
#include <cstring>
#include <vector>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include "traqpoint/train/rewards.h"
#include "traqpoint/util/check.h"

namespace traqpoint {

namespace F = torch::nn::functional;

torch::Tensor LogPolicy(const torch::Tensor& logits) {
  THROW_CHECK_EQ(logits.dim(), 4, "logits must be [B,1,H,W]");
  const auto b = logits.size(0);
  return torch::log_softmax(logits.reshape({b, -1}), 1).view_as(logits);
}

bool HybridSamplerOptions::Check() const {
  THROW_CHECK_GT(grid_cell, 0, "grid_cell");
  THROW_CHECK_GE(num_global, 0, "num_global");
  return true;
}

torch::Tensor GatherAtPixels(const torch::Tensor& map, const torch::Tensor& coords) {
  THROW_CHECK_EQ(map.dim(), 4, "map must be [B,1,H,W]");
  THROW_CHECK_EQ(coords.dim(), 3, "coords must be [B,N,2]");
  const auto b = map.size(0), w = map.size(3);
  const auto xy = coords.to(torch::kLong);
  const auto flat = xy.select(2, 1) * w + xy.select(2, 0);  // [B,N]
  return map.reshape({b, -1}).gather(1, flat);
}

PolicySample HybridSample(const torch::Tensor& logits, const HybridSamplerOptions& options,
                          c10::optional<at::Generator> gen) {
  options.Check();
  THROW_CHECK_EQ(logits.dim(), 4, "logits must be [B,1,H,W]");
  THROW_CHECK_EQ(logits.size(1), 1);
  const int64_t b = logits.size(0), h = logits.size(2), w = logits.size(3);
  const int64_t g = options.grid_cell;
  const int64_t gh = h / g, gw = w / g;
  torch::NoGradGuard no_grad;
  const auto l = logits.detach().to(torch::kFloat).select(1, 0);  // [B,H,W]
  std::vector<torch::Tensor> parts;
  if (gh > 0 && gw > 0) {
    const auto cells = l.slice(1, 0, gh * g)
                           .slice(2, 0, gw * g)
                           .reshape({b, gh, g, gw, g})
                           .permute({0, 1, 3, 2, 4})
                           .reshape({b * gh * gw, g * g});
    const auto idx = torch::multinomial(torch::softmax(cells, 1), 1, false, gen)
                         .view({b, gh, gw});
    const auto cy = torch::arange(gh, torch::kLong).view({1, gh, 1});
    const auto cx = torch::arange(gw, torch::kLong).view({1, 1, gw});
    const auto y = (cy * g + torch::div(idx, g, "floor")).reshape({b, gh * gw});
    const auto x = (cx * g + torch::remainder(idx, g)).reshape({b, gh * gw});
    parts.push_back(torch::stack({x, y}, 2));
  }
  if (options.num_global > 0) {
    const auto p = torch::softmax(l.reshape({b, h * w}), 1);
    const auto idx = torch::multinomial(p, options.num_global, true, gen);  // [B,Ng]
    parts.push_back(torch::stack({torch::remainder(idx, w), torch::div(idx, w, "floor")}, 2));
  }
  THROW_CHECK(!parts.empty(), "the sampler draws no point: image smaller than a cell and "
                              "no global samples");
  PolicySample out;
  out.num_grid = gh * gw;
  out.coords = torch::cat(parts, 1).to(torch::kFloat);
  // Outside no-grad: the log-probabilities carry the policy gradient.
  {
    at::AutoGradMode grad_mode(true);
    out.log_probs = GatherAtPixels(LogPolicy(logits), out.coords);
    if (options.local_grid_logp && out.num_grid > 0) {
      const auto cells = logits.select(1, 0)
                             .slice(1, 0, gh * g)
                             .slice(2, 0, gw * g)
                             .reshape({b, gh, g, gw, g})
                             .permute({0, 1, 3, 2, 4})
                             .reshape({b, gh * gw, g * g});
      const auto xy = out.coords.narrow(1, 0, out.num_grid).to(torch::kLong);
      const auto within = torch::remainder(xy.select(2, 1), g) * g +
                          torch::remainder(xy.select(2, 0), g);  // [B,cells], row-major cells
      const auto local = torch::log_softmax(cells, 2).gather(2, within.unsqueeze(2)).squeeze(2);
      out.log_probs = torch::cat({local, out.log_probs.narrow(1, out.num_grid,
                                                              out.log_probs.size(1) -
                                                                  out.num_grid)},
                                 1);
    }
  }
  return out;
}

torch::Tensor SpatialEntropy(const torch::Tensor& policy, int grid) {
  THROW_CHECK_EQ(policy.dim(), 4, "policy must be [B,1,H,W]");
  const int64_t b = policy.size(0), h = policy.size(2), w = policy.size(3);
  THROW_CHECK(h % grid == 0 && w % grid == 0, "image ", h, "x", w,
              " is not a multiple of the entropy grid ", grid);
  const int64_t ch = h / grid, cw = w / grid;
  const auto cells = policy.reshape({b, grid, ch, grid, cw})
                         .permute({0, 1, 3, 2, 4})
                         .reshape({b, grid * grid, ch * cw});
  const auto p = cells / (cells.sum(2, true) + 1e-8);
  const auto ent = -(p * torch::log(p + 1e-8)).sum(2);  // [B,cells]
  return ent.mean();
}

torch::Tensor ReinforceLoss(const torch::Tensor& reward, const torch::Tensor& log_probs) {
  THROW_CHECK_EQ(log_probs.dim(), 2, "log_probs must be [B,N]");
  THROW_CHECK_EQ(reward.numel(), log_probs.size(0), "one reward per batch element");
  return -(reward.detach().view({-1}) * log_probs.sum(1)).mean();
}

torch::Tensor LeaveOneOutReinforceLoss(const torch::Tensor& rewards,
                                       const torch::Tensor& log_prob_sums) {
  THROW_CHECK_EQ(rewards.dim(), 2, "set rewards must be [B,K]");
  THROW_CHECK(rewards.sizes() == log_prob_sums.sizes(), "set rewards ", rewards.sizes(),
              " and log-probability sums ", log_prob_sums.sizes(), " must match");
  const int64_t k = rewards.size(1);
  THROW_CHECK_GE(k, 2, "a leave-one-out baseline needs at least 2 sets per sequence");
  const auto r = rewards.detach();
  const auto others = (r.sum(1, true) - r) / double(k - 1);
  return -((r - others) * log_prob_sums).mean();
}

torch::Tensor PointReinforceLoss(const torch::Tensor& per_point, const torch::Tensor& log_probs,
                                 bool mean_over_points, const torch::Tensor& mask) {
  THROW_CHECK_EQ(log_probs.dim(), 2, "log_probs must be [B,N]");
  THROW_CHECK(per_point.sizes() == log_probs.sizes(), "per-point rewards must be [B,N] like ",
              "log_probs, got ", per_point.sizes(), " vs ", log_probs.sizes());
  const auto r = per_point.detach();
  torch::Tensor advantage;
  if (mask.defined()) {
    THROW_CHECK(mask.sizes() == log_probs.sizes(), "credit mask must be [B,N], got ",
                mask.sizes());
    const auto m = mask.detach().to(r.dtype());
    const auto baseline = (r * m).sum() / m.sum().clamp_min(1.0);
    advantage = (r - baseline) * m;
  } else {
    advantage = r - r.mean();
  }
  const auto per_sample = (advantage * log_probs).sum(1);
  return -(mean_over_points ? per_sample / log_probs.size(1) : per_sample).mean();
}

torch::Tensor FastCornerMap(const torch::Tensor& rgb01, int fast_threshold) {
  THROW_CHECK_EQ(rgb01.dim(), 4, "images must be [B,3,H,W]");
  THROW_CHECK_EQ(rgb01.size(1), 3);
  const int64_t b = rgb01.size(0), h = rgb01.size(2), w = rgb01.size(3);
  // (clip * 255) truncated to uint8, as the reference does; exact for u8/255 inputs.
  const auto u8 = (rgb01.detach().to(torch::kFloat).clamp(0, 1) * 255)
                      .to(torch::kUInt8)
                      .permute({0, 2, 3, 1})
                      .contiguous();
  auto out = torch::zeros({b, 1, h, w}, torch::kFloat);
  auto detector = cv::FastFeatureDetector::create(fast_threshold, true);
  for (int64_t i = 0; i < b; ++i) {
    cv::Mat rgb(static_cast<int>(h), static_cast<int>(w), CV_8UC3, u8[i].data_ptr<uint8_t>());
    cv::Mat gray;
    cv::cvtColor(rgb, gray, cv::COLOR_RGB2GRAY);
    std::vector<cv::KeyPoint> kps;
    detector->detect(gray, kps);
    float* map = out[i][0].data_ptr<float>();
    for (const auto& kp : kps) {
      const int x = static_cast<int>(kp.pt.x), y = static_cast<int>(kp.pt.y);
      if (x >= 0 && y >= 0 && x < w && y < h) {
        float& v = map[static_cast<int64_t>(y) * w + x];
        v = std::max(v, std::max(kp.response, 1.f));
      }
    }
  }
  return out.to(rgb01.device());
}

torch::Tensor BlurredCornerTarget(const torch::Tensor& corners, double sigma) {
  THROW_CHECK(corners.dim() == 4 && corners.size(1) == 1, "corner maps must be [B,1,H,W]");
  const int64_t b = corners.size(0), h = corners.size(2), w = corners.size(3);
  const auto heat = (corners.detach().cpu() > 0).to(torch::kFloat).contiguous();
  auto out = torch::zeros({b, 1, h, w}, torch::kFloat);
  for (int64_t i = 0; i < b; ++i) {
    cv::Mat src(static_cast<int>(h), static_cast<int>(w), CV_32F, heat[i][0].data_ptr<float>());
    cv::Mat blurred;
    cv::GaussianBlur(src, blurred, cv::Size(13, 13), sigma);
    double mx = 0;
    cv::minMaxLoc(blurred, nullptr, &mx);
    if (mx > 0) blurred /= mx;
    std::memcpy(out[i][0].data_ptr<float>(), blurred.ptr<float>(), sizeof(float) * h * w);
  }
  return out.to(corners.device());
}

torch::Tensor FastWarmupTarget(const torch::Tensor& rgb01, int fast_threshold, double sigma) {
  return BlurredCornerTarget(FastCornerMap(rgb01, fast_threshold), sigma);
}

torch::Tensor RepeatableCorners(const torch::Tensor& corner_maps, const torch::Tensor& depths,
                                const torch::Tensor& intrinsics,
                                const torch::Tensor& target_from_ref, int radius,
                                double depth_rel_thresh, double* kept_fraction) {
  THROW_CHECK(corner_maps.dim() == 5 && corner_maps.size(2) == 1,
              "corner maps must be [B,F,1,H,W], got ", corner_maps.sizes());
  const int64_t b = corner_maps.size(0), f = corner_maps.size(1);
  const int64_t h = corner_maps.size(3), w = corner_maps.size(4);
  THROW_CHECK_GE(f, 2, "re-detection needs at least one target frame (--seq-len >= 2)");
  THROW_CHECK(depths.dim() == 4 && depths.size(0) == b && depths.size(1) == f &&
                  depths.size(2) == h && depths.size(3) == w,
              "depths must be [B,F,H,W] like the corner maps, got ", depths.sizes());
  THROW_CHECK(intrinsics.dim() == 4 && intrinsics.size(1) == f, "intrinsics must be [B,F,3,3]");
  THROW_CHECK(target_from_ref.dim() == 4 && target_from_ref.size(1) == f - 1,
              "target_from_ref must be [B,F-1,4,4]");
  THROW_CHECK_GE(radius, 0, "re-detection radius");
  const auto maps = corner_maps.detach().cpu().to(torch::kFloat);
  const auto dep = depths.detach().cpu().to(torch::kFloat);
  const auto K = intrinsics.detach().cpu().to(torch::kFloat);
  const auto T = target_from_ref.detach().cpu().to(torch::kFloat);
  // A target pixel "has a corner within radius" after a (2r+1)^2 max filter of its corners.
  const auto targets = maps.slice(1, 1).reshape({b * (f - 1), 1, h, w});
  const auto near = F::max_pool2d(targets, F::MaxPool2dFuncOptions(2 * radius + 1)
                                               .stride(1)
                                               .padding(radius))
                        .view({b, f - 1, h, w}) > 0;
  auto out = maps.select(1, 0).clone();  // [B,1,H,W]
  int64_t all = 0, kept = 0;
  for (int64_t i = 0; i < b; ++i) {
    const auto yx = out[i][0].nonzero();  // [N,2]
    const int64_t n = yx.size(0);
    all += n;
    if (n == 0) continue;
    const auto y = yx.select(1, 0), x = yx.select(1, 1);
    const auto d = dep[i][0].index({y, x});
    const auto uv = torch::stack({x, y}, 1).to(torch::kFloat).unsqueeze(0);  // [1,N,2]
    const auto pts = Unproject(uv, d.unsqueeze(0), K[i][0].unsqueeze(0));    // [1,N,3]
    auto consistent = torch::ones({n}, torch::kBool);  // no in-view target has missed it
    for (int64_t t = 0; t + 1 < f; ++t) {
      const auto p = ProjectPoints(pts, T[i][t].unsqueeze(0), K[i][t + 1].unsqueeze(0));
      const auto u = p.uv[0].select(1, 0).round(), v = p.uv[0].select(1, 1).round();
      const auto z = p.z[0];
      const auto inside = (d > 0) & (z > 0) & (u >= 0) & (v >= 0) & (u <= w - 1) & (v <= h - 1);
      const auto ui = u.clamp(0, w - 1).to(torch::kLong), vi = v.clamp(0, h - 1).to(torch::kLong);
      const auto zt = dep[i][t + 1].index({vi, ui});
      const auto depth_ok = (zt <= 0) | ((z - zt).abs() < depth_rel_thresh * zt);
      const auto in_view = inside & depth_ok;
      const auto found = near[i][t].index({vi, ui});
      consistent = consistent & (~in_view | found);
    }
    const auto dropped = ~consistent;
    kept += n - dropped.sum().item<int64_t>();
    out[i][0].index_put_({y.index({dropped}), x.index({dropped})}, 0.f);
  }
  if (kept_fraction) *kept_fraction = all > 0 ? double(kept) / double(all) : 1.0;
  return out.to(corner_maps.device());
}

namespace {
// [B,1,H,W] (whole cells) -> [B,cell^2+1,H/cell,W/cell]: each block's pixel logits and a "no
// corner" logit at 0, the classes of CellWarmupLoss and CrossViewCellLoss.
torch::Tensor CellScores(const torch::Tensor& logits, int cell) {
  const auto l = torch::pixel_unshuffle(logits, cell);
  return torch::cat({l, torch::zeros_like(l.slice(1, 0, 1))}, 1);
}
torch::Tensor CellLogSoftmax(const torch::Tensor& logits, int cell) {
  return torch::log_softmax(CellScores(logits, cell), 1);
}
}  // namespace

torch::Tensor CellWarmupLoss(const torch::Tensor& logits, const torch::Tensor& corners,
                             int cell) {
  THROW_CHECK(logits.dim() == 4 && logits.size(1) == 1, "logits must be [B,1,H,W]");
  THROW_CHECK(logits.sizes() == corners.sizes(), "corner map shape ", corners.sizes(),
              " differs from the logits' ", logits.sizes());
  THROW_CHECK_GT(cell, 0, "cell size");
  const int64_t hc = logits.size(2) / cell * cell, wc = logits.size(3) / cell * cell;
  THROW_CHECK(hc > 0 && wc > 0, "a ", logits.size(2), "x", logits.size(3),
              " map holds no whole ", cell, "x", cell, " cell");
  const auto c = torch::pixel_unshuffle(
      corners.detach().to(logits.device(), torch::kFloat).slice(2, 0, hc).slice(3, 0, wc), cell);
  const auto best = c.max(1);  // strongest corner of each cell and its pixel
  const auto label = torch::where(std::get<0>(best) > 0, std::get<1>(best),
                                  torch::full_like(std::get<1>(best), int64_t(cell) * cell));
  return F::cross_entropy(CellScores(logits.slice(2, 0, hc).slice(3, 0, wc), cell), label);
}

torch::Tensor CrossViewCellLoss(const torch::Tensor& ref_logits,
                                const torch::Tensor& target_logits, const torch::Tensor& depths,
                                const torch::Tensor& intrinsics,
                                const torch::Tensor& target_from_ref, double depth_rel_thresh,
                                int cell, double* seen_fraction) {
  THROW_CHECK(ref_logits.dim() == 4 && ref_logits.size(1) == 1,
              "reference logits must be [B,1,H,W], got ", ref_logits.sizes());
  const int64_t b = ref_logits.size(0), h = ref_logits.size(2), w = ref_logits.size(3);
  THROW_CHECK(target_logits.dim() == 5 && target_logits.size(0) == b &&
                  target_logits.size(2) == 1 && target_logits.size(3) == h &&
                  target_logits.size(4) == w,
              "target logits must be [B,F-1,1,H,W] like the reference, got ",
              target_logits.sizes());
  const int64_t nt = target_logits.size(1);
  THROW_CHECK_GE(nt, 1, "cross-view consistency needs at least one target frame");
  THROW_CHECK(depths.dim() == 4 && depths.size(0) == b && depths.size(1) == nt + 1 &&
                  depths.size(2) == h && depths.size(3) == w,
              "depths must be [B,F,H,W] like the logits, got ", depths.sizes());
  THROW_CHECK(intrinsics.dim() == 4 && intrinsics.size(1) == nt + 1,
              "intrinsics must be [B,F,3,3]");
  THROW_CHECK(target_from_ref.dim() == 4 && target_from_ref.size(1) == nt,
              "target_from_ref must be [B,F-1,4,4]");
  THROW_CHECK_GT(cell, 0, "cell size");
  THROW_CHECK(depth_rel_thresh > 0, "depth_rel_thresh must be > 0");
  const int64_t hc = h / cell * cell, wc = w / cell * cell;
  THROW_CHECK(hc > 0 && wc > 0, "a ", h, "x", w, " map holds no whole ", cell, "x", cell,
              " cell");
  const auto dev = ref_logits.device();
  const auto dep = depths.detach().to(dev, torch::kFloat);
  const auto K = intrinsics.detach().to(dev, torch::kFloat);
  const auto T = target_from_ref.detach().to(dev, torch::kFloat);
  const auto tgt = target_logits.detach().to(dev, torch::kFloat);
  // Pixel centres of the whole blocks, row-major.
  const auto opts = torch::TensorOptions().dtype(torch::kFloat).device(dev);
  const auto ys = torch::arange(hc, opts), xs = torch::arange(wc, opts);
  const auto grid = torch::meshgrid({ys, xs}, "ij");
  const auto uv = torch::stack({grid[1].flatten(), grid[0].flatten()}, 1).unsqueeze(0);  // [1,P,2]
  const auto log_p = CellLogSoftmax(ref_logits.slice(2, 0, hc).slice(3, 0, wc), cell);
  std::vector<torch::Tensor> losses;
  int64_t blocks = 0, seen_blocks = 0;
  for (int64_t i = 0; i < b; ++i) {
    const auto d0 = dep[i][0].slice(0, 0, hc).slice(1, 0, wc).flatten();  // [P]
    const auto pts = Unproject(uv, d0.unsqueeze(0), K[i][0].unsqueeze(0));  // [1,P,3]
    auto q_sum = torch::zeros({1, int64_t(cell) * cell + 1, hc / cell, wc / cell}, opts);
    auto count = torch::zeros({1, 1, hc / cell, wc / cell}, opts);
    for (int64_t t = 0; t < nt; ++t) {
      const auto p = ProjectPoints(pts, T[i][t].unsqueeze(0), K[i][t + 1].unsqueeze(0));
      const auto u = p.uv[0].select(1, 0), v = p.uv[0].select(1, 1), z = p.z[0];
      const auto inside = (d0 > 0) & (z > 0) & (u >= 0) & (v >= 0) & (u <= w - 1) & (v <= h - 1);
      const auto ui = u.round().clamp(0, w - 1).to(torch::kLong);
      const auto vi = v.round().clamp(0, h - 1).to(torch::kLong);
      const auto zt = dep[i][t + 1].index({vi, ui});
      const auto seen = inside & (zt > 0) & ((z - zt).abs() < depth_rel_thresh * zt);  // [P]
      // Bilinear target logits at the landings (align_corners: -1 and 1 are pixel centres).
      const auto g = torch::stack({u / std::max<int64_t>(w - 1, 1) * 2 - 1,
                                   v / std::max<int64_t>(h - 1, 1) * 2 - 1},
                                  1)
                         .view({1, hc, wc, 2});
      const auto warped = F::grid_sample(tgt[i][t].unsqueeze(0), g,
                                         F::GridSampleFuncOptions()
                                             .mode(torch::kBilinear)
                                             .padding_mode(torch::kBorder)
                                             .align_corners(true));  // [1,1,hc,wc]
      const auto block_seen =
          std::get<0>(torch::pixel_unshuffle(seen.to(torch::kFloat).view({1, 1, hc, wc}), cell)
                          .min(1, /*keepdim=*/true));  // [1,1,hc/cell,wc/cell], 1 = all seen
      q_sum = q_sum + CellLogSoftmax(warped, cell).exp() * block_seen;
      count = count + block_seen;
    }
    const auto any = (count > 0).squeeze(1);  // [1,hc/cell,wc/cell]
    blocks += any.numel();
    const int64_t n_seen = any.sum().item<int64_t>();
    seen_blocks += n_seen;
    if (n_seen == 0) continue;
    const auto q = q_sum / count.clamp_min(1);
    const auto kl = (q * (q.clamp_min(1e-12).log() - log_p[i].unsqueeze(0))).sum(1);  // [1,..]
    losses.push_back(kl.masked_select(any));
  }
  if (seen_fraction) *seen_fraction = blocks > 0 ? double(seen_blocks) / double(blocks) : 0.0;
  if (losses.empty()) return ref_logits.sum() * 0;
  return torch::cat(losses).mean();
}

torch::Tensor WarmupLoss(const torch::Tensor& logits, const torch::Tensor& target, bool bce) {
  THROW_CHECK(logits.sizes() == target.sizes(), "warm-up target shape differs from logits");
  if (bce) return F::binary_cross_entropy_with_logits(logits, target);
  return F::mse_loss(torch::sigmoid(logits), target);
}

bool Stage2ScheduleOptions::Check() const {
  THROW_CHECK(warmup_fraction >= 0 && warmup_fraction <= 1, "warmup_fraction ",
              warmup_fraction);
  THROW_CHECK_GE(warmup_weight0, 0.0);
  THROW_CHECK_GE(lambda0, 0.0);
  THROW_CHECK_GE(lambda1, 0.0);
  THROW_CHECK_GE(warmup_floor, 0.0);
  THROW_CHECK_GE(pretrain_steps, 0, "pretrain_steps");
  return true;
}

Stage2Weights Stage2WeightsAt(int64_t step, int64_t total_steps,
                              const Stage2ScheduleOptions& o) {
  o.Check();
  Stage2Weights wt;
  if (step < o.pretrain_steps) {
    wt.rl = 0.0;
    wt.entropy = 0.0;
    wt.warmup = o.warmup_weight0;
    return wt;
  }
  step -= o.pretrain_steps;
  total_steps = std::max<int64_t>(total_steps - o.pretrain_steps, 1);
  const double t = static_cast<double>(step);
  const double total = static_cast<double>(total_steps);
  wt.entropy = o.lambda0 - (o.lambda0 - o.lambda1) * std::min(1.0, t / total);
  const int64_t cutoff = static_cast<int64_t>(total_steps * o.warmup_fraction + 1e-9);
  if (step < cutoff) {
    const double f = t / static_cast<double>(cutoff);
    wt.warmup = o.warmup_weight0 * (1.0 - f);
    wt.rl = o.rl_weight0 + (1.0 - o.rl_weight0) * f;
  } else {
    wt.warmup = 0.0;
    wt.rl = 1.0;
  }
  wt.warmup = std::max(wt.warmup, o.warmup_floor);
  return wt;
}

int64_t Stage2WarmupEnd(int64_t total_steps, const Stage2ScheduleOptions& o) {
  o.Check();
  const int64_t rest = std::max<int64_t>(total_steps - o.pretrain_steps, 1);
  return o.pretrain_steps + static_cast<int64_t>(rest * o.warmup_fraction + 1e-9);
}

}  // namespace traqpoint
