// Stereo match precision against a ground-truth disparity map.
#include "traqpoint/eval/stereo_benchmark.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "traqpoint/features/pipeline.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/log.h"
#include "traqpoint/util/progress.h"

namespace traqpoint {
namespace fs = std::filesystem;

bool StereoBenchmarkOptions::Check() const {
  const std::pair<const char*, fs::path> files[] = {
      {"--left", left}, {"--right", right}, {"--disparity", disparity}};
  for (const auto& [flag, p] : files)
    if (p.empty() || !fs::exists(p)) THROW_USER_ERROR(flag, ": not found: '", p.string(), "'");
  if (!(disparity_scale > 0)) THROW_USER_ERROR("--disparity-scale must be > 0");
  if (methods.empty()) THROW_USER_ERROR("--methods is empty");
  if (max_keypoints <= 0) THROW_USER_ERROR("--max-keypoints must be > 0");
  if (resize < 0 || (resize > 0 && resize < 32)) THROW_USER_ERROR("--resize must be 0 or >= 32");
  if (out.empty()) THROW_USER_ERROR("--out is required");
  return true;
}

Json StereoBenchmarkOptions::ToJson() const {
  Json j{{"benchmark", "stereo"},
              {"left", fs::absolute(left).string()},
              {"right", fs::absolute(right).string()},
              {"disparity", fs::absolute(disparity).string()},
              {"disparity_scale", disparity_scale},
              {"matcher", matcher},
              {"min_probability", DefaultMinProbability()},
              {"max_keypoints", max_keypoints},
              {"resize", resize}};
  AddRefineConfig(refine, &j);
  return j;
}

namespace {

// The disparity (px) at the nearest pixel of (x, y), or NaN outside the map or where it is
// unknown (0 or not finite): one rule for every judgement of this file.
float DisparityAt(const cv::Mat& disparity, double x, double y) {
  const int xi = int(std::lround(x)), yi = int(std::lround(y));
  if (xi < 0 || yi < 0 || xi >= disparity.cols || yi >= disparity.rows) return NAN;
  const float d = disparity.at<float>(yi, xi);
  return d > 0 && std::isfinite(d) ? d : NAN;
}

}  // namespace

std::vector<double> StereoMatchErrors(const MatchedPoints& mp, const cv::Mat& disparity) {
  THROW_CHECK_EQ(disparity.type(), CV_32F, "disparity must be CV_32F");
  std::vector<double> errors(mp.pts0.size(), NAN);
  for (size_t i = 0; i < mp.pts0.size(); ++i) {
    const float d = DisparityAt(disparity, mp.pts0[i].x, mp.pts0[i].y);
    if (std::isnan(d)) continue;
    errors[i] = std::hypot(mp.pts0[i].x - d - mp.pts1[i].x, mp.pts0[i].y - mp.pts1[i].y);
  }
  return errors;
}

std::vector<double> StereoPartnerDistances(const cv::Mat& kp0, const cv::Mat& kp1,
                                           const cv::Mat& disparity) {
  THROW_CHECK_EQ(disparity.type(), CV_32F, "disparity must be CV_32F");
  THROW_CHECK(kp0.empty() || (kp0.type() == CV_32F && kp0.cols == 2), "kp0 must be [N,2] CV_32F");
  THROW_CHECK(kp1.empty() || (kp1.type() == CV_32F && kp1.cols == 2), "kp1 must be [M,2] CV_32F");
  // Buckets of the search radius: the 3x3 buckets around a point hold every keypoint within
  // the radius of it.
  const double cell = kPartnerSearchRadius;
  const int gw = int(disparity.cols / cell) + 3, gh = int(disparity.rows / cell) + 3;
  const auto bucket = [&](double x, double y) {
    const int bx = std::clamp(int(std::floor(x / cell)) + 1, 0, gw - 1);
    const int by = std::clamp(int(std::floor(y / cell)) + 1, 0, gh - 1);
    return std::pair<int, int>(bx, by);
  };
  std::vector<std::vector<int>> grid(size_t(gw) * gh);
  for (int j = 0; j < kp1.rows; ++j) {
    const auto [bx, by] = bucket(kp1.at<float>(j, 0), kp1.at<float>(j, 1));
    grid[size_t(by) * gw + bx].push_back(j);
  }
  std::vector<double> out(size_t(kp0.rows), NAN);
  for (int i = 0; i < kp0.rows; ++i) {
    const double xl = kp0.at<float>(i, 0), yl = kp0.at<float>(i, 1);
    const float d = DisparityAt(disparity, xl, yl);
    if (std::isnan(d)) continue;
    const double tx = xl - d, ty = yl;
    const auto [bx, by] = bucket(tx, ty);
    double best = INFINITY;
    for (int gy = std::max(by - 1, 0); gy <= std::min(by + 1, gh - 1); ++gy)
      for (int gx = std::max(bx - 1, 0); gx <= std::min(bx + 1, gw - 1); ++gx)
        for (int j : grid[size_t(gy) * gw + gx])
          best = std::min(best, std::hypot(kp1.at<float>(j, 0) - tx, kp1.at<float>(j, 1) - ty));
    out[i] = best <= kPartnerSearchRadius ? best : INFINITY;
  }
  return out;
}

cv::Mat StereoTruePositions(const cv::Mat& kp0, const cv::Mat& disparity) {
  THROW_CHECK_EQ(disparity.type(), CV_32F, "disparity must be CV_32F");
  cv::Mat out(0, 2, CV_32F);
  for (int i = 0; i < kp0.rows; ++i) {
    const float xl = kp0.at<float>(i, 0), yl = kp0.at<float>(i, 1);
    const float d = DisparityAt(disparity, xl, yl);
    if (std::isnan(d) || xl - d < 0) continue;
    const cv::Mat row = (cv::Mat_<float>(1, 2) << xl - d, yl);
    out.push_back(row);
  }
  return out;
}

namespace {

// Precision at 1 and 3 px and the number of matches when the right image also has a keypoint
// at the true position of every left keypoint with a disparity (see the header).
void AddOracleMetrics(Method& method, const Features& f0, const Features& f1,
                      const cv::Mat& right, const cv::Mat& disparity, MetricRow* row) {
  (*row)["oracle_prec@1px"] = NAN;
  (*row)["oracle_prec@3px"] = NAN;
  (*row)["oracle_matches"] = NAN;
  if (!method.extractor->dense() || f0.size() == 0) return;
  const cv::Mat truth = StereoTruePositions(f0.keypoints, disparity);
  if (truth.empty()) return;
  Features g1;
  cv::vconcat(truth, f1.keypoints, g1.keypoints);
  g1.descriptors = method.extractor->DescribeAt(right, g1.keypoints);
  g1.scores = cv::Mat::ones(g1.keypoints.rows, 1, CV_32F);
  g1.image_size = f1.image_size;
  const Matches m = MatchDescriptors(f0.descriptors, g1.descriptors, method.matcher);
  const std::vector<double> errors = StereoMatchErrors(GatherMatches(f0, g1, m), disparity);
  int judged = 0, within1 = 0, within3 = 0;
  for (double e : errors) {
    if (!std::isfinite(e)) continue;
    ++judged;
    within1 += e < 1.0;
    within3 += e < 3.0;
  }
  (*row)["oracle_prec@1px"] = judged ? 100.0 * within1 / judged : NAN;
  (*row)["oracle_prec@3px"] = judged ? 100.0 * within3 / judged : NAN;
  (*row)["oracle_matches"] = double(errors.size());
}

cv::Mat ReadColour(const fs::path& p, const char* flag) {
  cv::Mat im = cv::imread(p.string(), cv::IMREAD_COLOR);
  if (im.empty()) THROW_USER_ERROR(flag, ": cannot read image ", p.string());
  return im;
}

}  // namespace

Json RunStereoBenchmark(const StereoBenchmarkOptions& options) {
  options.Check();
  const Json config = options.ToJson();
  PrepareRunDir(options.out, config);
  cv::Mat left = ReadColour(options.left, "--left"), right = ReadColour(options.right, "--right");
  const cv::Mat raw = cv::imread(options.disparity.string(), cv::IMREAD_UNCHANGED);
  if (raw.empty() || raw.channels() != 1)
    THROW_USER_ERROR("--disparity: cannot read a one-channel image from ",
                     options.disparity.string());
  if (raw.size() != left.size() || right.size() != left.size()) {
    THROW_USER_ERROR("--left, --right and --disparity must have one size; got ", left.cols, "x",
                     left.rows, ", ", right.cols, "x", right.rows, " and ", raw.cols, "x",
                     raw.rows);
  }
  cv::Mat disparity;
  raw.convertTo(disparity, CV_32F, options.disparity_scale);
  if (options.resize > 0) {
    // One scale for both axes keeps the pair rectified; disparities scale with x.
    const double f = double(options.resize) / std::max(left.cols, left.rows);
    const cv::Size sz(int(std::lround(left.cols * f)), int(std::lround(left.rows * f)));
    cv::resize(left, left, sz, 0, 0, cv::INTER_AREA);
    cv::resize(right, right, sz, 0, 0, cv::INTER_AREA);
    const double sx = double(sz.width) / raw.cols;
    cv::Mat d;
    cv::resize(disparity, d, sz, 0, 0, cv::INTER_NEAREST);  // never mixes a hole into a value
    disparity = d * sx;
  }

  std::map<std::string, MetricRow> rows;
  for (const auto& spec : options.methods) {
    const std::string name = MethodName(spec);
    ExtractorOptions eo;
    eo.max_keypoints = options.max_keypoints;
    options.refine.CopyDetectionOptionsTo(&eo);
    Method method = CreateMethod(spec, eo, options.matcher);
    const Features f0 = method.extractor->Extract(left);
    Features f1 = method.extractor->Extract(right);
    const Matches m = MatchAndRefine(method, f0, f1, left, right, options.refine);
    const MatchedPoints mp = GatherMatches(f0, f1, m);
    const std::vector<double> errors = StereoMatchErrors(mp, disparity);
    // After refinement: f1 holds the moved points, the positions the errors are taken at.
    const std::vector<double> partner = StereoPartnerDistances(f0.keypoints, f1.keypoints,
                                                               disparity);
    std::vector<bool> correct(size_t(f0.size()), false);
    MetricRow row;
    int judged = 0, within[3] = {0, 0, 0}, near_misses = 0, near_misses_no_partner = 0;
    double sum = 0;
    const double thr[3] = {1, 3, 5};
    size_t k = 0;
    for (size_t i = 0; i < m.matches0.size(); ++i) {
      if (m.matches0[i] < 0) continue;
      const double e = errors[k++];
      if (!std::isfinite(e)) continue;
      ++judged;
      sum += std::min(e, 100.0);
      for (int t = 0; t < 3; ++t) within[t] += e < thr[t];
      correct[i] = e < 3.0;
      if (e >= 1.0 && e < 3.0) {
        ++near_misses;
        near_misses_no_partner += !(partner[i] < 1.0);
      }
    }
    int with_disparity = 0, repeated[2] = {0, 0};
    for (double p : partner) {
      if (std::isnan(p)) continue;
      ++with_disparity;
      repeated[0] += p < 1.0;
      repeated[1] += p < 3.0;
    }
    row["repeat@1px"] = with_disparity ? 100.0 * repeated[0] / with_disparity : NAN;
    row["repeat@3px"] = with_disparity ? 100.0 * repeated[1] / with_disparity : NAN;
    row["near_miss_no_partner"] = near_misses ? 100.0 * near_misses_no_partner / near_misses : NAN;
    AddOracleMetrics(method, f0, f1, right, disparity, &row);
    for (int t = 0; t < 3; ++t)
      row["prec@" + std::to_string(int(thr[t])) + "px"] = judged ? 100.0 * within[t] / judged : NAN;
    row["correct@3px"] = within[1];
    row["mean_error"] = judged ? sum / judged : NAN;
    row["num_keypoints"] = 0.5 * (f0.size() + f1.size());
    row["num_matches"] = double(mp.pts0.size());
    row["judged"] = mp.pts0.empty() ? NAN : 100.0 * judged / mp.pts0.size();
    rows[name] = row;
    WriteImageAtomically(options.out / (name + ".png"),
                         DrawMatches(left, f0, right, f1, m, correct));
    LogInfo("stereo " + name + ": " + std::to_string(mp.pts0.size()) + " matches, " +
            std::to_string(within[1]) + " within 3 px");
  }
  return WriteSummary(options.out, "Stereo match precision", rows,
                      {"prec@1px", "prec@3px", "prec@5px", "correct@3px", "mean_error",
                       "num_keypoints", "num_matches", "judged", "repeat@1px", "repeat@3px",
                       "near_miss_no_partner", "oracle_prec@1px", "oracle_prec@3px",
                       "oracle_matches"});
}

}  // namespace traqpoint
