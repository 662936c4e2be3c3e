// Matchers against brute-force references written with plain loops.
#include "traqpoint/features/matcher.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <random>

#include "traqpoint/features/dense_match.h"

namespace traqpoint {
namespace {

cv::Mat RandomDescriptors(int n, int d, uint32_t seed) {
  cv::Mat m(n, d, CV_32F);
  cv::RNG rng(seed);
  rng.fill(m, cv::RNG::NORMAL, 0, 1);
  for (int i = 0; i < n; ++i) m.row(i) /= cv::norm(m.row(i));
  return m;
}

// Descriptor sets where many rows of b are noisy copies of rows of a (so matches exist).
void MakePair(int n, int m, int d, cv::Mat* a, cv::Mat* b) {
  *a = RandomDescriptors(n, d, 1);
  *b = RandomDescriptors(m, d, 2);
  cv::RNG rng(3);
  for (int j = 0; j < std::min(n, m) / 2; ++j) {
    cv::Mat noise(1, d, CV_32F);
    rng.fill(noise, cv::RNG::NORMAL, 0, 0.15);
    cv::Mat row = a->row((j * 7) % n) + noise;
    row /= cv::norm(row);
    row.copyTo(b->row(j));
  }
}

double Dot(const cv::Mat& a, int i, const cv::Mat& b, int j) {
  double s = 0;
  for (int k = 0; k < a.cols; ++k) s += double(a.at<float>(i, k)) * b.at<float>(j, k);
  return s;
}

Matches BruteDualSoftmax(const cv::Mat& a, const cv::Mat& b, double t, double thr) {
  const int n = a.rows, m = b.rows;
  std::vector<double> s(size_t(n) * m), p(size_t(n) * m);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < m; ++j) s[i * m + j] = t * Dot(a, i, b, j);
  std::vector<double> row_sum(n, 0), col_sum(m, 0);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < m; ++j) {
      row_sum[i] += std::exp(s[i * m + j]);
      col_sum[j] += std::exp(s[i * m + j]);
    }
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < m; ++j)
      p[i * m + j] = std::exp(s[i * m + j]) / row_sum[i] * std::exp(s[i * m + j]) / col_sum[j];
  Matches out;
  out.matches0.assign(n, -1);
  out.scores0.assign(n, 0);
  for (int i = 0; i < n; ++i) {
    int bj = 0;
    for (int j = 1; j < m; ++j)
      if (p[i * m + j] > p[i * m + bj]) bj = j;
    int bi = 0;
    for (int k = 1; k < n; ++k)
      if (p[k * m + bj] > p[bi * m + bj]) bi = k;
    if (bi == i && p[i * m + bj] >= thr) {
      out.matches0[i] = bj;
      out.scores0[i] = float(p[i * m + bj]);
    }
  }
  return out;
}

TEST(DualSoftmax, MatchesBruteForce) {
  cv::Mat a, b;
  MakePair(120, 90, 32, &a, &b);
  MatcherOptions o;  // dual-softmax, T = 20, 0.01
  const Matches got = MatchDescriptors(a, b, o);
  const Matches want = BruteDualSoftmax(a, b, 20.0, 0.01);
  ASSERT_GT(want.num_matches(), 20);
  EXPECT_EQ(got.matches0, want.matches0);
  for (size_t i = 0; i < got.scores0.size(); ++i)
    EXPECT_NEAR(got.scores0[i], want.scores0[i], 1e-5);
}

TEST(DualSoftmax, ThresholdZeroKeepsEveryMutualNeighbourAndProbabilitiesMatch) {
  cv::Mat a, b;
  MakePair(40, 50, 16, &a, &b);
  MatcherOptions o;
  o.min_probability = 0.0f;
  const Matches got = MatchDescriptors(a, b, o);
  EXPECT_EQ(got.matches0, BruteDualSoftmax(a, b, 20.0, 0.0).matches0);
  // The dense probability matrix agrees with the brute force as well.
  const torch::Tensor ta = torch::from_blob(a.data, {a.rows, a.cols}).clone();
  const torch::Tensor tb = torch::from_blob(b.data, {b.rows, b.cols}).clone();
  const torch::Tensor p = DualSoftmaxProbabilities(ta, tb, 20.0f);
  for (int i = 0; i < 40; ++i)
    if (got.matches0[i] >= 0)
      EXPECT_NEAR(p[i][got.matches0[i]].item<float>(), got.scores0[i], 1e-5);
}

TEST(DualSoftmax, GenericPathForLargeSimilaritiesMatchesBruteForce) {
  // Descriptors of norm 2 make |S| up to 80, beyond the bounded fast path.
  cv::Mat a, b;
  MakePair(50, 40, 16, &a, &b);
  a *= 2.0;
  b *= 2.0;
  MatcherOptions o;
  o.min_probability = 0.0f;
  EXPECT_EQ(MatchDescriptors(a, b, o).matches0, BruteDualSoftmax(a, b, 20.0, 0.0).matches0);
}

TEST(DualSoftmax, ProcessDefaultThresholdIsTheReferencesAndTheFlagMovesIt) {
  EXPECT_FLOAT_EQ(MatcherOptions().min_probability, 0.01f);  // the reference's threshold
  cv::Mat a, b;
  MakePair(60, 60, 16, &a, &b);
  const Matches loose = MatchDescriptors(a, b, MatcherOptions());
  SetDefaultMinProbability(0.5f);  // what the CLI's --min-probability does
  const MatcherOptions strict_options;
  SetDefaultMinProbability(kDefaultMinProbability);
  EXPECT_FLOAT_EQ(strict_options.min_probability, 0.5f);
  const Matches strict = MatchDescriptors(a, b, strict_options);
  EXPECT_EQ(strict.matches0, BruteDualSoftmax(a, b, 20.0, 0.5).matches0);
  // A higher threshold keeps a subset of the matches: the same pairs, fewer of them.
  ASSERT_GT(loose.num_matches(), strict.num_matches());
  for (size_t i = 0; i < strict.matches0.size(); ++i)
    if (strict.matches0[i] >= 0) EXPECT_EQ(strict.matches0[i], loose.matches0[i]);
  EXPECT_THROW(SetDefaultMinProbability(1.5f), std::exception);
  EXPECT_THROW(SetDefaultMinProbability(-0.1f), std::exception);
  EXPECT_FLOAT_EQ(DefaultMinProbability(), kDefaultMinProbability);
}

TEST(MutualNearest, MatchesBruteForce) {
  cv::Mat a, b;
  MakePair(60, 70, 24, &a, &b);
  MatcherOptions o;
  o.method = "mnn";
  const Matches got = MatchDescriptors(a, b, o);
  int count = 0;
  for (int i = 0; i < a.rows; ++i) {
    int bj = 0;
    for (int j = 1; j < b.rows; ++j)
      if (Dot(a, i, b, j) > Dot(a, i, b, bj)) bj = j;
    int bi = 0;
    for (int k = 1; k < a.rows; ++k)
      if (Dot(a, k, b, bj) > Dot(a, bi, b, bj)) bi = k;
    EXPECT_EQ(got.matches0[i], bi == i ? bj : -1) << i;
    count += bi == i;
  }
  EXPECT_GT(count, 20);
}

TEST(RatioTest, MatchesBruteForceWithAndWithoutMutual) {
  cv::Mat a, b;
  MakePair(50, 60, 24, &a, &b);
  for (bool mutual : {false, true}) {
    MatcherOptions o;
    o.method = "ratio";
    o.ratio = 0.8f;
    o.mutual = mutual;
    const Matches got = MatchDescriptors(a, b, o);
    for (int i = 0; i < a.rows; ++i) {
      std::vector<std::pair<double, int>> d;
      for (int j = 0; j < b.rows; ++j)
        d.push_back({cv::norm(a.row(i), b.row(j)), j});
      std::sort(d.begin(), d.end());
      bool keep = d[0].first < 0.8 * d[1].first;
      if (mutual) {
        int bi = 0;
        for (int k = 1; k < a.rows; ++k)
          if (cv::norm(a.row(k), b.row(d[0].second)) < cv::norm(a.row(bi), b.row(d[0].second)))
            bi = k;
        keep = keep && bi == i;
      }
      EXPECT_EQ(got.matches0[i], keep ? d[0].second : -1) << i << " mutual " << mutual;
    }
  }
}

TEST(Hamming, BinaryDescriptorsMatchByHammingDistance) {
  cv::Mat a(30, 32, CV_8U), b(30, 32, CV_8U);
  cv::RNG rng(5);
  rng.fill(a, cv::RNG::UNIFORM, 0, 256);
  rng.fill(b, cv::RNG::UNIFORM, 0, 256);
  // b[j] = a[(j+3)%30] with one flipped bit.
  for (int j = 0; j < 30; ++j) {
    a.row((j + 3) % 30).copyTo(b.row(j));
    b.at<uint8_t>(j, j % 32) ^= 1;
  }
  for (const char* method : {"hamming-ratio", "mnn"}) {
    MatcherOptions o;
    o.method = method;
    const Matches got = MatchDescriptors(a, b, o);
    for (int i = 0; i < 30; ++i) EXPECT_EQ(got.matches0[i], (i + 27) % 30) << method;
  }
  MatcherOptions ds;  // dual-softmax on binary descriptors is a user error
  EXPECT_THROW(MatchDescriptors(a, b, ds), std::exception);
}

TEST(Matcher, EmptyInputsAndBadOptions) {
  const cv::Mat a = RandomDescriptors(5, 8, 1);
  const cv::Mat none(0, 8, CV_32F);
  MatcherOptions o;
  const Matches m = MatchDescriptors(a, none, o);
  EXPECT_EQ(m.matches0, std::vector<int>(5, -1));
  EXPECT_EQ(MatchDescriptors(none, a, o).matches0.size(), 0u);
  // A frame without keypoints has an empty Mat of no particular type (here 8-bit): it
  // matches nothing instead of failing the type checks.
  EXPECT_EQ(MatchDescriptors(a, cv::Mat(), o).matches0, std::vector<int>(5, -1));
  EXPECT_EQ(MatchDescriptors(cv::Mat(), a, o).matches0.size(), 0u);
  o.method = "nope";
  EXPECT_THROW(o.Check(), std::exception);
}

}  // namespace
}  // namespace traqpoint
