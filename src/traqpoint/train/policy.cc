// Stage-2 policy pieces: sampler, REINFORCE, entropy, FAST warm-up, schedules.
#include "traqpoint/train/policy.h"

#include <algorithm>
#include <cstring>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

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

torch::Tensor FastWarmupTarget(const torch::Tensor& rgb01, int fast_threshold, double sigma) {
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
    cv::Mat heat = cv::Mat::zeros(gray.size(), CV_32F);
    for (const auto& kp : kps) {
      const int x = static_cast<int>(kp.pt.x), y = static_cast<int>(kp.pt.y);
      if (x >= 0 && y >= 0 && x < w && y < h) heat.at<float>(y, x) = 1.f;
    }
    cv::Mat blurred;
    cv::GaussianBlur(heat, blurred, cv::Size(13, 13), sigma);
    double mx = 0;
    cv::minMaxLoc(blurred, nullptr, &mx);
    if (mx > 0) blurred /= mx;
    std::memcpy(out[i][0].data_ptr<float>(), blurred.ptr<float>(), sizeof(float) * h * w);
  }
  return out.to(rgb01.device());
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
