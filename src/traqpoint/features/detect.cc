// Soft detection (NMS, border, top-k, soft-argmax refinement) and descriptor sampling.
#include "traqpoint/features/detect.h"

#include <torch/torch.h>

#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <tuple>
#include <vector>
#include <opencv2/imgproc.hpp>

#include "traqpoint/util/check.h"

namespace traqpoint {
namespace F = torch::nn::functional;

bool DetectOptions::Check() const {
  if (nms_radius < 0) THROW_USER_ERROR("detect: nms_radius must be >= 0, got ", nms_radius);
  if (nms_rounds < 0) THROW_USER_ERROR("detect: nms_rounds must be >= 0, got ", nms_rounds);
  if (border_top_left < 0 || border_bottom_right < 0)
    THROW_USER_ERROR("detect: borders must be >= 0, got ", border_top_left, " and ",
                     border_bottom_right);
  if (top_k <= 0) THROW_USER_ERROR("detect: top_k (--max-keypoints) must be > 0, got ", top_k);
  if (refine_radius < 0)
    THROW_USER_ERROR("detect: refine_radius must be >= 0, got ", refine_radius);
  if (!(temperature > 0.0f))
    THROW_USER_ERROR("detect: temperature must be > 0, got ", temperature);
  if (!(edge_ratio == 0.0f || (edge_ratio >= 1.0f && std::isfinite(edge_ratio))))
    THROW_USER_ERROR("detect: edge_ratio must be 0 (off) or a finite value >= 1, got ",
                     edge_ratio);
  if (edge_step < 1) THROW_USER_ERROR("detect: edge_step must be >= 1, got ", edge_step);
  return true;
}

namespace {

// (2r+1)^2 max filter with -inf padding. Without gradients on CPU float maps it is OpenCV's
// dilation (SIMD, about 30x faster than max_pool2d with stride 1 here); both give the same
// values: the maximum over the window's in-image pixels.
torch::Tensor MaxPool(const torch::Tensor& x, int radius) {
  if (x.requires_grad() || !x.device().is_cpu() || x.scalar_type() != torch::kFloat ||
      radius == 0) {
    return torch::max_pool2d(x, {2 * radius + 1, 2 * radius + 1}, {1, 1}, {radius, radius});
  }
  const auto in = x.contiguous();
  auto out = torch::empty_like(in);
  const int64_t h = in.size(-2), w = in.size(-1), planes = in.numel() / (h * w);
  const cv::Mat kernel = cv::getStructuringElement(cv::MORPH_RECT,
                                                   cv::Size(2 * radius + 1, 2 * radius + 1));
  for (int64_t p = 0; p < planes; ++p) {
    const cv::Mat src(int(h), int(w), CV_32F, in.data_ptr<float>() + p * h * w);
    cv::Mat dst(int(h), int(w), CV_32F, out.data_ptr<float>() + p * h * w);
    // The default border value of dilate is the type's minimum, i.e. -inf padding.
    cv::dilate(src, dst, kernel);
  }
  return out;
}

void CheckMap(const torch::Tensor& map, const char* what) {
  THROW_CHECK_EQ(map.dim(), 4, what, " must be [B,C,H,W]");
}

}  // namespace

torch::Tensor SimpleNmsTensors(const torch::Tensor& scores, int radius, int rounds) {
  CheckMap(scores, "SimpleNms: scores");
  THROW_CHECK_EQ(scores.size(1), 1);
  const torch::Tensor zeros = torch::zeros_like(scores);
  torch::Tensor is_max = scores == MaxPool(scores, radius);
  for (int i = 0; i < rounds; ++i) {
    // Pixels near a kept maximum are suppressed; a maximum of what remains is kept too, so
    // a peak next to a stronger one that was itself suppressed is not lost.
    const torch::Tensor suppressed = MaxPool(is_max.to(scores.dtype()), radius) > 0;
    const torch::Tensor rest = torch::where(suppressed, zeros, scores);
    const torch::Tensor new_max = rest == MaxPool(rest, radius);
    is_max = is_max | (new_max & suppressed.logical_not());
  }
  return torch::where(is_max, scores, zeros);
}

namespace {

// SimpleNms on one CPU float plane with OpenCV's SIMD dilations and 8-bit masks: the same
// comparisons as SimpleNmsTensors above, in a few passes instead of about 20 tensor ops.
void SimpleNmsPlane(const float* scores, float* out, int h, int w, int radius, int rounds) {
  const cv::Mat kernel = cv::getStructuringElement(cv::MORPH_RECT,
                                                   cv::Size(2 * radius + 1, 2 * radius + 1));
  const cv::Mat s(h, w, CV_32F, const_cast<float*>(scores));
  cv::Mat mx, is_max, supp, rest, new_max;
  cv::dilate(s, mx, kernel);  // -inf border: the maximum over in-image pixels
  cv::compare(s, mx, is_max, cv::CMP_EQ);
  for (int i = 0; i < rounds; ++i) {
    cv::dilate(is_max, supp, kernel);  // 0 border; > 0 where a kept maximum is near
    s.copyTo(rest);
    rest.setTo(0.0f, supp);
    cv::dilate(rest, mx, kernel);
    cv::compare(rest, mx, new_max, cv::CMP_EQ);
    cv::bitwise_not(supp, supp);
    cv::bitwise_and(new_max, supp, new_max);
    cv::bitwise_or(is_max, new_max, is_max);
  }
  cv::Mat o(h, w, CV_32F, out);
  o.setTo(0.0f);
  s.copyTo(o, is_max);
}

}  // namespace

torch::Tensor SimpleNms(const torch::Tensor& scores, int radius, int rounds) {
  CheckMap(scores, "SimpleNms: scores");
  THROW_CHECK_EQ(scores.size(1), 1);
  if (!scores.requires_grad() && scores.device().is_cpu() &&
      scores.scalar_type() == torch::kFloat && radius > 0 && scores.numel() > 0) {
    const auto in = scores.contiguous();
    auto out = torch::empty_like(in);
    const int64_t h = in.size(2), w = in.size(3);
    for (int64_t b = 0; b < in.size(0); ++b)
      SimpleNmsPlane(in.data_ptr<float>() + b * h * w, out.data_ptr<float>() + b * h * w,
                     int(h), int(w), radius, rounds);
    return out;
  }
  return SimpleNmsTensors(scores, radius, rounds);
}

namespace {

// The logit of a score, clamped as the parabola refinement clamps it (one log).
inline float ScoreLogit(float s) {
  s = std::min(std::max(s, 1e-6f), 1.0f - 1e-6f);
  return std::log(s / (1.0f - s));
}

// SIFT's edge test on the Hessian entries of one peak.
inline bool PassesEdgeTest(float dxx, float dyy, float dxy, float bound) {
  const float tr = dxx + dyy, det = dxx * dyy - dxy * dxy;
  return det > 0 && tr * tr < bound * det;
}

void CheckEdgeInputs(const torch::Tensor& scores, const torch::Tensor& nms, float edge_ratio,
                     int step) {
  CheckMap(scores, "RejectEdgePeaks: scores");
  THROW_CHECK(scores.sizes() == nms.sizes(), "RejectEdgePeaks: scores ", scores.sizes(),
              " and nms ", nms.sizes(), " differ");
  if (!(edge_ratio >= 1.0f && std::isfinite(edge_ratio)))
    THROW_USER_ERROR("RejectEdgePeaks: edge_ratio must be a finite value >= 1, got ", edge_ratio);
  if (step < 1) THROW_USER_ERROR("RejectEdgePeaks: edge_step must be >= 1, got ", step);
}

}  // namespace

void RejectEdgePeaksTensors(const torch::Tensor& scores, torch::Tensor& nms, float edge_ratio,
                            int step) {
  CheckEdgeInputs(scores, nms, edge_ratio, step);
  const int d = step;
  torch::NoGradGuard no_grad;
  const torch::Tensor s = scores.to(torch::kFloat).clamp(1e-6, 1.0 - 1e-6);
  const torch::Tensor logit = torch::log(s / (1.0f - s));  // as ScoreLogit
  const int64_t h = scores.size(2), w = scores.size(3);
  // Replicate padding by d (one pass per pixel of it: ATen's replicate pad needs d < size).
  torch::Tensor p = logit;
  for (int i = 0; i < d; ++i)
    p = F::pad(p, F::PadFuncOptions({1, 1, 1, 1}).mode(torch::kReplicate));
  // The map moved by (dx, dy) steps: at pixel (x, y) it reads the logit at (x + d dx, y + d dy).
  const auto at = [&](int64_t dx, int64_t dy) {
    return p.slice(2, d + d * dy, d + d * dy + h).slice(3, d + d * dx, d + d * dx + w);
  };
  const torch::Tensor c = at(0, 0);
  const torch::Tensor dxx = at(1, 0) - 2.0f * c + at(-1, 0);
  const torch::Tensor dyy = at(0, 1) - 2.0f * c + at(0, -1);
  const torch::Tensor dxy = (at(1, 1) - at(-1, 1) - at(1, -1) + at(-1, -1)) / 4.0f;
  const float bound = (edge_ratio + 1) * (edge_ratio + 1) / edge_ratio;
  const torch::Tensor tr = dxx + dyy, det = dxx * dyy - dxy * dxy;
  const torch::Tensor keep = (det > 0) & (tr * tr < bound * det);
  nms.copy_(torch::where(keep, nms, torch::zeros_like(nms)));
}

void RejectEdgePeaks(const torch::Tensor& scores, torch::Tensor& nms, float edge_ratio, int step) {
  CheckEdgeInputs(scores, nms, edge_ratio, step);
  const int64_t d = step;
  if (!scores.device().is_cpu() || scores.scalar_type() != torch::kFloat ||
      !nms.device().is_cpu() || nms.scalar_type() != torch::kFloat || !nms.is_contiguous() ||
      nms.requires_grad()) {
    RejectEdgePeaksTensors(scores, nms, edge_ratio, step);
    return;
  }
  const torch::Tensor in = scores.contiguous();
  const int64_t h = in.size(2), w = in.size(3), planes = in.size(0);
  const float bound = (edge_ratio + 1) * (edge_ratio + 1) / edge_ratio;
  // Rows in parallel: each reads the scores and writes only its own peaks.
  at::parallel_for(0, planes * h, 16, [&](int64_t begin, int64_t end) {
    for (int64_t row = begin; row < end; ++row) {
      const int64_t b = row / h, y = row % h;
      const float* s = in.data_ptr<float>() + b * h * w;
      float* o = nms.data_ptr<float>() + b * h * w;
      const auto l = [&](int64_t x, int64_t yy) {
        x = std::min<int64_t>(std::max<int64_t>(x, 0), w - 1);
        yy = std::min<int64_t>(std::max<int64_t>(yy, 0), h - 1);
        return ScoreLogit(s[yy * w + x]);
      };
      for (int64_t x = 0; x < w; ++x) {
        if (o[y * w + x] == 0.0f) continue;
        const float c = l(x, y);
        const float dxx = l(x + d, y) - 2.0f * c + l(x - d, y);
        const float dyy = l(x, y + d) - 2.0f * c + l(x, y - d);
        const float dxy =
            (l(x + d, y + d) - l(x - d, y + d) - l(x + d, y - d) + l(x - d, y - d)) / 4.0f;
        if (!PassesEdgeTest(dxx, dyy, dxy, bound)) o[y * w + x] = 0.0f;
      }
    }
  });
}

void ZeroBorder(torch::Tensor& map, int top_left, int bottom_right) {
  CheckMap(map, "ZeroBorder: map");
  const int64_t h = map.size(2), w = map.size(3);
  const int64_t tl_h = std::min<int64_t>(top_left, h), tl_w = std::min<int64_t>(top_left, w);
  const int64_t br_h = std::min<int64_t>(bottom_right, h);
  const int64_t br_w = std::min<int64_t>(bottom_right, w);
  if (tl_h > 0) map.slice(2, 0, tl_h).zero_();
  if (tl_w > 0) map.slice(3, 0, tl_w).zero_();
  if (br_h > 0) map.slice(2, h - br_h, h).zero_();
  if (br_w > 0) map.slice(3, w - br_w, w).zero_();
}

torch::Tensor SampleBilinear(const torch::Tensor& map, const torch::Tensor& points) {
  CheckMap(map, "SampleBilinear: map");
  THROW_CHECK_EQ(points.dim(), 3);
  const int64_t h = map.size(2), w = map.size(3);
  const torch::Tensor wh =
      torch::tensor({float(w - 1), float(h - 1)}, points.options().dtype(torch::kFloat));
  const torch::Tensor grid = (points / wh * 2 - 1).unsqueeze(1);  // [B,1,K,2]
  // mode 0 = bilinear, padding 0 = zeros.
  const torch::Tensor s = torch::grid_sampler(map, grid.to(map.dtype()), 0, 0, true);
  return s.squeeze(2).permute({0, 2, 1}).contiguous();  // [B,K,C]
}

namespace {
// torch::topk(flat, k, 1) of an NMS map [B,N], which is zero but at its peaks. Where a row
// has at least k entries above 0 (or NaN, which topk ranks first), its top k are among them,
// so the CPU path ranks only those: a few thousand candidates instead of a 640x480 map
// (topk was 1.6 ms of a 40 ms extraction). Equal scores may come out in another order than
// the full topk's (whose order among ties is unspecified too). Other rows, devices and types
// use the full topk.
std::tuple<torch::Tensor, torch::Tensor> TopKOfPeaks(const torch::Tensor& flat, int64_t k) {
  if (!flat.device().is_cpu() || flat.scalar_type() != torch::kFloat || flat.requires_grad())
    return torch::topk(flat, k, /*dim=*/1);
  const auto map = flat.contiguous();
  const int64_t B = map.size(0), N = map.size(1);
  std::vector<torch::Tensor> values, indices;
  for (int64_t b = 0; b < B; ++b) {
    const float* row = map.data_ptr<float>() + b * N;
    std::vector<int64_t> cand;
    for (int64_t i = 0; i < N; ++i)
      if (row[i] > 0.0f || std::isnan(row[i])) cand.push_back(i);
    if (int64_t(cand.size()) < k) {
      const auto [v, i] = torch::topk(map.slice(0, b, b + 1), k, /*dim=*/1);
      values.push_back(v);
      indices.push_back(i);
      continue;
    }
    const auto cand_index = torch::from_blob(cand.data(), {int64_t(cand.size())}, torch::kLong);
    const auto cand_value = map[b].index_select(0, cand_index);
    const auto [v, pos] = torch::topk(cand_value, k, /*dim=*/0);
    values.push_back(v.unsqueeze(0));
    indices.push_back(cand_index.index_select(0, pos).unsqueeze(0));
  }
  return {torch::cat(values), torch::cat(indices)};
}
}  // namespace

Detections SoftDetect(const torch::Tensor& score_map, const DetectOptions& options) {
  options.Check();
  CheckMap(score_map, "SoftDetect: score_map");
  THROW_CHECK_EQ(score_map.size(1), 1, "SoftDetect: score_map must have one channel");
  torch::NoGradGuard no_grad;
  const torch::Tensor scores = score_map.to(torch::kFloat).contiguous();
  const int64_t b = scores.size(0), h = scores.size(2), w = scores.size(3);

  torch::Tensor nms = SimpleNms(scores, options.nms_radius, options.nms_rounds);
  ZeroBorder(nms, options.border_top_left, options.border_bottom_right);
  if (options.edge_ratio > 0) RejectEdgePeaks(scores, nms, options.edge_ratio, options.edge_step);
  const int64_t k = std::min<int64_t>(options.top_k, h * w);
  const auto top = TopKOfPeaks(nms.view({b, h * w}), k);
  const torch::Tensor peaks = std::get<1>(top);  // [B,K]
  const torch::Tensor px = (peaks % w), py = torch::div(peaks, w, "floor");

  // Gather the (2r+1)^2 patch around each peak from a map zero-padded by p >= r (at least 1:
  // the parabola reads the 4-neighbours from the same map).
  const int r = options.refine_radius, side = 2 * r + 1, p = std::max(r, 1);
  const torch::Tensor padded = F::pad(scores, F::PadFuncOptions({p, p, p, p}));
  const int64_t wp = w + 2 * p;
  const torch::Tensor flat = padded.view({b, -1});
  const torch::Tensor d = torch::arange(-r, r + 1, peaks.options());
  const torch::Tensor dy = d.view({side, 1}).expand({side, side}).reshape({-1});
  const torch::Tensor dx = d.view({1, side}).expand({side, side}).reshape({-1});
  const torch::Tensor offsets = dy * wp + dx;                              // [S]
  const torch::Tensor base = (py + p) * wp + (px + p);                     // [B,K] the peak
  const torch::Tensor index = (base.unsqueeze(-1) + offsets).view({b, -1});  // [B,K*S]
  const torch::Tensor patch = flat.gather(1, index).view({b, k, side * side});  // [B,K,S]

  const torch::Tensor max_v = std::get<0>(patch.max(-1, true));
  const torch::Tensor e = ((patch - max_v) / options.temperature).exp();
  const torch::Tensor grid =
      torch::stack({dx, dy}, 1).to(torch::kFloat);  // [S,2], (dx, dy) at k = (dy+r)*side+dx+r
  const torch::Tensor sum_e = e.sum(-1, true);
  const torch::Tensor residual = torch::matmul(e, grid) / sum_e;  // [B,K,2]
  const float rr = std::max(r, 1);
  const torch::Tensor dist2 =
      ((grid.unsqueeze(0).unsqueeze(0) - residual.unsqueeze(2)) / rr).pow(2).sum(-1);
  const torch::Tensor dispersity = (e * dist2).sum(-1) / sum_e.squeeze(-1);

  torch::Tensor offset = residual;
  if (options.subpixel == DetectOptions::Subpixel::kParabola) {
    // The peak and its 4-neighbours; a neighbour outside the map reads the zero padding
    // (score 0), which the clamp turns into a very low logit.
    const auto at = [&](int64_t ddx, int64_t ddy) {
      const torch::Tensor s = flat.gather(1, base + ddy * wp + ddx).clamp(1e-6, 1 - 1e-6);
      return torch::log(s) - torch::log1p(-s);
    };
    const torch::Tensor c = at(0, 0);
    const auto vertex = [&](const torch::Tensor& lo, const torch::Tensor& hi) {
      const torch::Tensor curv = lo - 2 * c + hi;  // < 0 at a strict maximum
      const torch::Tensor t = 0.5f * (lo - hi) / curv.clamp_max(-1e-12);
      return torch::where(curv < 0, t.clamp(-0.5, 0.5), torch::zeros_like(t));
    };
    offset = torch::stack({vertex(at(-1, 0), at(1, 0)), vertex(at(0, -1), at(0, 1))}, -1);
  }
  const torch::Tensor kpts = torch::stack({px, py}, -1).to(torch::kFloat) + offset;
  Detections out;
  out.keypoints = kpts;
  out.scores = SampleBilinear(scores, kpts).squeeze(-1);
  out.dispersity = dispersity;
  out.peaks = peaks;
  out.valid = out.scores > options.score_threshold;
  if (!options.keep_suppressed) out.valid = out.valid & (std::get<0>(top) > 0);
  return out;
}

namespace {

// Keys' cubic convolution weights (A = -0.75, as grid_sample's bicubic mode) of the 4 taps
// at offsets -1, 0, 1, 2 from floor(x), for t = x - floor(x).
inline void CubicWeights(float t, float w[4]) {
  constexpr float A = -0.75f;
  const auto near = [](float x) { return ((A + 2) * x - (A + 3)) * x * x + 1; };           // |x| <= 1
  const auto far = [](float x) { return ((A * x - 5 * A) * x + 8 * A) * x - 4 * A; };  // 1 < |x| < 2
  w[0] = far(t + 1);
  w[1] = near(t);
  w[2] = near(1 - t);
  w[3] = far(2 - t);
}

// SampleDescriptors on the CPU without torch::grid_sampler, which gathers one channel at a
// time (10 ms for 4096 keypoints of a 64-channel map at 640x480, a sixth of an extraction).
// Here the map is pixel-major [B,h,w,D] (free when the fusion left it channels-last), every
// pixel normalised once, and each of a keypoint's 16 taps adds D contiguous channels. Same
// coordinates, weights and row-then-column order as grid_sample; the result differs from it
// by rounding only (1e-7; test SampleDescriptors.CpuPathEqualsGridSample).
torch::Tensor SampleNormalisedBicubicCpu(const torch::Tensor& desc_map, const torch::Tensor& kpts,
                                         int image_width, int image_height) {
  const int64_t B = desc_map.size(0), D = desc_map.size(1), h = desc_map.size(2),
                w = desc_map.size(3), K = kpts.size(1);
  const torch::Tensor src = desc_map.permute({0, 2, 3, 1}).contiguous();  // [B,h,w,D]
  torch::Tensor normed = torch::empty_like(src);
  const float* in = src.data_ptr<float>();
  float* m = normed.data_ptr<float>();
  at::parallel_for(0, B * h * w, 256, [&](int64_t begin, int64_t end) {
    for (int64_t p = begin; p < end; ++p) {
      const float* v = in + p * D;
      float ss = 0;
      for (int64_t j = 0; j < D; ++j) ss += v[j] * v[j];
      const float n = std::max(std::sqrt(ss), 1e-12f);  // F::normalize's eps
      for (int64_t j = 0; j < D; ++j) m[p * D + j] = v[j] / n;
    }
  });
  const torch::Tensor pts = kpts.to(torch::kFloat).contiguous();
  const float* k = pts.data_ptr<float>();
  torch::Tensor out = torch::zeros({B, K, D});
  float* o = out.data_ptr<float>();
  const float iw = float(image_width - 1), ih = float(image_height - 1);
  at::parallel_for(0, B * K, 64, [&](int64_t begin, int64_t end) {
    std::vector<float> row(D);
    for (int64_t bk = begin; bk < end; ++bk) {
      const int64_t b = bk / K;
      // The grid coordinate and its unnormalisation, as SampleDescriptors' grid_sample path.
      const float gx = 2 * (k[2 * bk] / iw) - 1, gy = 2 * (k[2 * bk + 1] / ih) - 1;
      const float x = (gx + 1) / 2 * float(w - 1), y = (gy + 1) / 2 * float(h - 1);
      // Non-finite or far outside: every tap is padding, the descriptor stays 0.
      if (!std::isfinite(x) || !std::isfinite(y) || std::abs(x) > 1e7f || std::abs(y) > 1e7f)
        continue;
      const float x0 = std::floor(x), y0 = std::floor(y);
      float wx[4], wy[4];
      CubicWeights(x - x0, wx);
      CubicWeights(y - y0, wy);
      float* acc = o + bk * D;
      for (int i = 0; i < 4; ++i) {
        const int64_t yi = int64_t(y0) - 1 + i;
        std::fill(row.begin(), row.end(), 0.0f);
        if (yi >= 0 && yi < h) {
          for (int j = 0; j < 4; ++j) {
            const int64_t xi = int64_t(x0) - 1 + j;
            if (xi < 0 || xi >= w) continue;  // zero padding
            const float* v = m + ((b * h + yi) * w + xi) * D;
            for (int64_t c = 0; c < D; ++c) row[c] += wx[j] * v[c];
          }
        }
        for (int64_t c = 0; c < D; ++c) acc[c] += wy[i] * row[c];
      }
    }
  });
  return out;
}

}  // namespace

torch::Tensor SampleDescriptors(const torch::Tensor& desc_map, const torch::Tensor& kpts,
                                int image_width, int image_height) {
  CheckMap(desc_map, "SampleDescriptors: desc_map");
  THROW_CHECK_EQ(kpts.dim(), 3);
  THROW_CHECK_EQ(kpts.size(0), desc_map.size(0));
  THROW_CHECK_GT(image_width, 1);
  THROW_CHECK_GT(image_height, 1);
  torch::NoGradGuard no_grad;
  if (desc_map.device().is_cpu() && desc_map.scalar_type() == torch::kFloat &&
      kpts.device().is_cpu() && desc_map.size(2) > 1 && desc_map.size(3) > 1) {
    const torch::Tensor desc = SampleNormalisedBicubicCpu(desc_map, kpts, image_width, image_height);
    return F::normalize(desc, F::NormalizeFuncOptions().dim(-1)).contiguous();
  }
  const torch::Tensor map = F::normalize(desc_map, F::NormalizeFuncOptions().dim(1));
  const torch::Tensor wh = torch::tensor({float(image_width - 1), float(image_height - 1)},
                                         kpts.options().dtype(torch::kFloat));
  const torch::Tensor grid = (2 * (kpts.to(torch::kFloat) / wh) - 1).unsqueeze(1);
  // mode 2 = bicubic, padding 0 = zeros.
  const torch::Tensor s = torch::grid_sampler(map, grid.to(map.dtype()), 2, 0, true);
  const torch::Tensor desc = s.squeeze(2).permute({0, 2, 1});  // [B,K,D]
  return F::normalize(desc, F::NormalizeFuncOptions().dim(-1)).contiguous();
}

torch::Tensor MapToOriginal(const torch::Tensor& points, int net_w, int net_h, int orig_w,
                            int orig_h, bool reference_quirk) {
  THROW_CHECK_EQ(points.size(-1), 2);
  const auto opts = points.options().dtype(torch::kFloat);
  if (reference_quirk) {
    const torch::Tensor scale =
        torch::tensor({float(net_w) / float(net_w - 1) * (float(orig_w) / float(net_w)),
                       float(net_h) / float(net_h - 1) * (float(orig_h) / float(net_h))},
                      opts);
    return points * scale;
  }
  const torch::Tensor scale =
      torch::tensor({float(orig_w) / float(net_w), float(orig_h) / float(net_h)}, opts);
  return (points + 0.5f) * scale - 0.5f;
}

void RoundedSize(int width, int height, int multiple, int* out_width, int* out_height) {
  THROW_CHECK_GT(multiple, 0);
  *out_width = std::max(multiple, width / multiple * multiple);
  *out_height = std::max(multiple, height / multiple * multiple);
}

}  // namespace traqpoint
