// Matchers: dual-softmax, mutual NN and ratio test in libtorch; Hamming for binary descriptors.
#include "traqpoint/features/matcher.h"

#include <ATen/Parallel.h>
#include <torch/torch.h>

#include <atomic>
#include <cmath>
#include <mutex>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>

#include "traqpoint/features/dense_match.h"
#include "traqpoint/util/check.h"

namespace traqpoint {

namespace {
std::atomic<float> g_default_min_probability{kDefaultMinProbability};
}  // namespace

void SetDefaultMinProbability(float p) {
  if (!(p >= 0.0f && p <= 1.0f))
    THROW_USER_ERROR("--min-probability must be in [0,1], got ", p);
  g_default_min_probability = p;
}

float DefaultMinProbability() { return g_default_min_probability; }

bool MatcherOptions::Check() const {
  if (method != "dual-softmax" && method != "mnn" && method != "ratio" &&
      method != "hamming-ratio" && method != "hamming-mnn")
    THROW_USER_ERROR("--matcher: unknown method '", method,
                     "' (known: dual-softmax, mnn, ratio, hamming-ratio, hamming-mnn)");
  if (!(temperature > 0.0f)) THROW_USER_ERROR("matcher: temperature must be > 0");
  if (!(min_probability >= 0.0f && min_probability <= 1.0f))
    THROW_USER_ERROR("matcher: min_probability must be in [0,1], got ", min_probability);
  if (!(ratio > 0.0f && ratio <= 1.0f))
    THROW_USER_ERROR("--ratio must be in (0,1], got ", ratio);
  return true;
}

namespace {

DenseMatches Empty(int64_t n) {
  return {torch::full({n}, -1, torch::kLong), torch::zeros({n}, torch::kFloat)};
}

void CheckPair(const torch::Tensor& d0, const torch::Tensor& d1) {
  THROW_CHECK_EQ(d0.dim(), 2, "descriptors must be [N,D]");
  THROW_CHECK_EQ(d1.dim(), 2, "descriptors must be [N,D]");
  THROW_CHECK_EQ(d0.size(1), d1.size(1), "descriptor dimensions differ");
}

// Keeps i -> best1[i] when best0[best1[i]] == i.
torch::Tensor MutualMask(const torch::Tensor& best1, const torch::Tensor& best0) {
  const torch::Tensor back = best0.index_select(0, best1);
  return back == torch::arange(best1.size(0), best1.options());
}

}  // namespace

torch::Tensor DualSoftmaxProbabilities(const torch::Tensor& d0, const torch::Tensor& d1,
                                       float temperature) {
  CheckPair(d0, d1);
  torch::NoGradGuard no_grad;
  const torch::Tensor s = torch::mm(d0.to(torch::kFloat), d1.to(torch::kFloat).t()) * temperature;
  return torch::softmax(s, 0) * torch::softmax(s, 1);
}

namespace {

// Dual-softmax when every similarity lies within [-bound, bound] with 2*bound small enough
// that exp(S - bound) cannot underflow in float (always true for unit descriptors and
// temperature 20): E = exp(S - bound) once, in place, with row and column sums in the same
// pass; P[i,j] = E^2 / (rowsum_i * colsum_j), so the row arg-max of P is the arg-max of
// E * colsum^-1/2 and the column arg-max that of E * rowsum^-1/2 (one more read pass).
// Two passes over S besides the product, instead of the ~8 of the generic version.
DenseMatches DualSoftmaxBounded(torch::Tensor s, float bound, float min_prob) {
  const int64_t n = s.size(0), m = s.size(1);
  float* data = s.data_ptr<float>();
  // Sums in double: float accumulation over thousands of terms moved P by ~3e-6, above the
  // reference's 1e-6 confidence tolerance (features/ParityFeatures.*).
  std::vector<double> row_sum(n);
  std::vector<double> col_sum(m, 0.0);
  std::mutex mu;
  const int64_t grain = std::max<int64_t>(1, 32768 / std::max<int64_t>(m, 1));
  at::parallel_for(0, n, grain, [&](int64_t a, int64_t b) {
    // Vectorised exp from ATen (nested ops run single-threaded inside parallel_for).
    s.slice(0, a, b).sub_(bound).exp_();
    std::vector<double> cs(m, 0.0);
    for (int64_t i = a; i < b; ++i) {
      const float* row = data + i * m;
      double r = 0.0;
      for (int64_t j = 0; j < m; ++j) {
        r += row[j];
        cs[j] += row[j];
      }
      row_sum[i] = r;
    }
    std::lock_guard<std::mutex> lock(mu);
    for (int64_t j = 0; j < m; ++j) col_sum[j] += cs[j];
  });
  std::vector<double> isr_d(n), isc_d(m);
  for (int64_t i = 0; i < n; ++i) isr_d[i] = 1.0 / std::sqrt(std::max(row_sum[i], 1e-300));
  for (int64_t j = 0; j < m; ++j) isc_d[j] = 1.0 / std::sqrt(std::max(col_sum[j], 1e-300));
  const std::vector<float> isr(isr_d.begin(), isr_d.end()), isc(isc_d.begin(), isc_d.end());

  std::vector<int64_t> best1(n);
  std::vector<float> best_col_v(m, -1.0f);
  std::vector<int64_t> best0(m, 0);
  at::parallel_for(0, n, grain, [&](int64_t a, int64_t b) {
    std::vector<float> cv(m, -1.0f);
    std::vector<int64_t> ci(m, 0);
    for (int64_t i = a; i < b; ++i) {
      const float* row = data + i * m;
      float bv = -1.0f;
      int64_t bj = 0;
      for (int64_t j = 0; j < m; ++j) {
        const float v = row[j] * isc[j];
        if (v > bv) {
          bv = v;
          bj = j;
        }
        const float w = row[j] * isr[i];
        if (w > cv[j]) {
          cv[j] = w;
          ci[j] = i;
        }
      }
      best1[i] = bj;
    }
    std::lock_guard<std::mutex> lock(mu);
    // Blocks arrive in any order: on equal values keep the lowest row, as a serial scan.
    for (int64_t j = 0; j < m; ++j)
      if (cv[j] > best_col_v[j] || (cv[j] == best_col_v[j] && ci[j] < best0[j])) {
        best_col_v[j] = cv[j];
        best0[j] = ci[j];
      }
  });
  DenseMatches out{torch::full({n}, -1, torch::kLong), torch::zeros({n}, torch::kFloat)};
  auto mo = out.matches0.accessor<int64_t, 1>();
  auto so = out.scores0.accessor<float, 1>();
  for (int64_t i = 0; i < n; ++i) {
    const int64_t j = best1[i];
    if (best0[j] != i) continue;
    const double q = double(data[i * m + j]) * isr_d[i] * isc_d[j];
    const double p = q * q;
    if (p >= min_prob) {
      mo[i] = j;
      so[i] = float(p);
    }
  }
  return out;
}

}  // namespace

DenseMatches DualSoftmaxMatch(const torch::Tensor& d0, const torch::Tensor& d1,
                              float temperature, float min_prob) {
  CheckPair(d0, d1);
  const int64_t n = d0.size(0), m = d1.size(0);
  if (n == 0 || m == 0) return Empty(n);
  torch::NoGradGuard no_grad;
  const torch::Tensor a = d0.to(torch::kFloat).contiguous();
  const torch::Tensor b = d1.to(torch::kFloat).contiguous();
  // Scale after the product, as the reference does: scaling d0 first rounds differently and
  // moved P by 2e-6 (over the 1e-6 parity tolerance); the extra N*M pass costs ~1/D of the mm.
  torch::Tensor s = torch::mm(a, b.t()).mul_(temperature).contiguous();
  // |S_ij| <= temperature * |d0_i| * |d1_j| (Cauchy-Schwarz).
  const float bound = temperature * a.norm(2, 1).max().item<float>() *
                      b.norm(2, 1).max().item<float>();
  if (2.0f * bound <= 80.0f) return DualSoftmaxBounded(s, bound, min_prob);
  // Generic log-domain version for large similarities.
  const torch::Tensor lse_rows = torch::logsumexp(s, 1, true);  // [N,1]
  const torch::Tensor lse_cols = torch::logsumexp(s, 0, true);  // [1,M]
  // log P = (S - lse_rows) + (S - lse_cols), in place to avoid another N*M buffer.
  s.mul_(2).sub_(lse_rows).sub_(lse_cols);
  const auto row = s.max(1);
  const torch::Tensor best1 = std::get<1>(row);
  const torch::Tensor best0 = std::get<1>(s.max(0));
  const torch::Tensor prob = std::get<0>(row).exp();
  const torch::Tensor keep = MutualMask(best1, best0) & (prob >= min_prob);
  return {torch::where(keep, best1, torch::full_like(best1, -1)),
          torch::where(keep, prob, torch::zeros_like(prob))};
}

DenseMatches MutualNearestMatch(const torch::Tensor& d0, const torch::Tensor& d1) {
  CheckPair(d0, d1);
  const int64_t n = d0.size(0), m = d1.size(0);
  if (n == 0 || m == 0) return Empty(n);
  torch::NoGradGuard no_grad;
  const torch::Tensor s = torch::mm(d0.to(torch::kFloat), d1.to(torch::kFloat).t());
  const auto row = s.max(1);
  const torch::Tensor best1 = std::get<1>(row);
  const torch::Tensor keep = MutualMask(best1, std::get<1>(s.max(0)));
  return {torch::where(keep, best1, torch::full_like(best1, -1)),
          torch::where(keep, std::get<0>(row), torch::zeros_like(std::get<0>(row)))};
}

DenseMatches RatioMatch(const torch::Tensor& d0, const torch::Tensor& d1, float ratio,
                        bool mutual) {
  CheckPair(d0, d1);
  const int64_t n = d0.size(0), m = d1.size(0);
  if (n == 0 || m == 0) return Empty(n);
  torch::NoGradGuard no_grad;
  const torch::Tensor a = d0.to(torch::kFloat), b = d1.to(torch::kFloat);
  // Squared distances; clamped because the expansion can go slightly negative.
  const torch::Tensor dist2 =
      (a.pow(2).sum(1, true) + b.pow(2).sum(1).unsqueeze(0) - 2 * torch::mm(a, b.t()))
          .clamp_min(0);
  const auto top = torch::topk(dist2, std::min<int64_t>(2, m), 1, /*largest=*/false);
  const torch::Tensor dist = std::get<0>(top).sqrt();
  const torch::Tensor best1 = std::get<1>(top).select(1, 0).contiguous();
  torch::Tensor r = torch::zeros({n}, torch::kFloat);
  if (m >= 2) r = dist.select(1, 0) / dist.select(1, 1).clamp_min(1e-12);
  torch::Tensor keep = r < ratio;
  if (mutual) keep = keep & MutualMask(best1, std::get<1>(dist2.min(0)));
  return {torch::where(keep, best1, torch::full_like(best1, -1)),
          torch::where(keep, 1 - r, torch::zeros_like(r))};
}

namespace {

// Hamming-distance matching of binary descriptors with OpenCV's brute-force matcher.
Matches MatchBinary(const cv::Mat& desc0, const cv::Mat& desc1, const MatcherOptions& o) {
  Matches out;
  out.matches0.assign(desc0.rows, -1);
  out.scores0.assign(desc0.rows, 0.0f);
  if (desc0.rows == 0 || desc1.rows == 0) return out;
  const bool ratio_test = o.method == "ratio" || o.method == "hamming-ratio";
  cv::BFMatcher bf(cv::NORM_HAMMING);
  std::vector<std::vector<cv::DMatch>> knn;
  bf.knnMatch(desc0, desc1, knn, 2);
  std::vector<int> back(desc1.rows, -1);
  if (o.mutual || !ratio_test) {
    std::vector<cv::DMatch> rev;
    bf.match(desc1, desc0, rev);
    for (const auto& mt : rev) back[mt.queryIdx] = mt.trainIdx;
  }
  const int bits = desc0.cols * 8;
  for (const auto& cand : knn) {
    if (cand.empty()) continue;
    const cv::DMatch& best = cand[0];
    float r = 0.0f;
    if (cand.size() > 1) r = best.distance / std::max(cand[1].distance, 1e-6f);
    if (ratio_test && r >= o.ratio) continue;
    if ((o.mutual || !ratio_test) && back[best.trainIdx] != best.queryIdx) continue;
    out.matches0[best.queryIdx] = best.trainIdx;
    out.scores0[best.queryIdx] = ratio_test ? 1.0f - r : 1.0f - best.distance / bits;
  }
  return out;
}

torch::Tensor MatToTensor(const cv::Mat& m) {
  THROW_CHECK_EQ(m.type(), CV_32F, "float descriptors expected");
  const cv::Mat c = m.isContinuous() ? m : m.clone();
  return torch::from_blob(const_cast<float*>(c.ptr<float>()), {c.rows, c.cols}, torch::kFloat)
      .clone();
}

}  // namespace

Matches MatchDescriptors(const cv::Mat& desc0, const cv::Mat& desc1,
                         const MatcherOptions& options) {
  options.Check();
  // An empty set (no keypoint detected) matches nothing, whatever its Mat type.
  if (desc0.rows == 0 || desc1.rows == 0) {
    Matches none;
    none.matches0.assign(desc0.rows, -1);
    none.scores0.assign(desc0.rows, 0.0f);
    return none;
  }
  if (desc0.type() != desc1.type())
    THROW_USER_ERROR("cannot match descriptors of different types (binary vs float)");
  if (!desc0.empty() && !desc1.empty() && desc0.cols != desc1.cols)
    THROW_USER_ERROR("cannot match descriptors of different sizes: ", desc0.cols, " vs ",
                     desc1.cols);
  const bool binary = desc0.type() == CV_8U;
  if (binary) {
    if (options.method == "dual-softmax")
      THROW_USER_ERROR("--matcher dual-softmax needs float descriptors; binary descriptors "
                       "(ORB, AKAZE) match with hamming-ratio or mnn");
    return MatchBinary(desc0, desc1, options);
  }
  if (options.method.rfind("hamming", 0) == 0)
    THROW_USER_ERROR("--matcher ", options.method, " needs binary descriptors");
  Matches out;
  out.matches0.assign(desc0.rows, -1);
  out.scores0.assign(desc0.rows, 0.0f);
  if (desc0.rows == 0 || desc1.rows == 0) return out;
  const torch::Tensor a = MatToTensor(desc0), b = MatToTensor(desc1);
  DenseMatches dm;
  if (options.method == "dual-softmax") {
    dm = DualSoftmaxMatch(a, b, options.temperature, options.min_probability);
  } else if (options.method == "mnn") {
    dm = MutualNearestMatch(a, b);
  } else {
    dm = RatioMatch(a, b, options.ratio, options.mutual);
  }
  const auto m = dm.matches0.accessor<int64_t, 1>();
  const auto s = dm.scores0.accessor<float, 1>();
  for (int i = 0; i < desc0.rows; ++i) {
    out.matches0[i] = static_cast<int>(m[i]);
    out.scores0[i] = s[i];
  }
  return out;
}

}  // namespace traqpoint
