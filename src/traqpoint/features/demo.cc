// The demo: warped image pairs with a known homography, TraqPoint vs SIFT, drawings + summary.
#include "traqpoint/features/demo.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/imgproc.hpp>
#include <random>

#include "traqpoint/features/extractor.h"
#include "traqpoint/features/matcher.h"
#include "traqpoint/features/pipeline.h"
#include "traqpoint/model/model_file.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"
#include "traqpoint/util/json.h"
#include "traqpoint/util/log.h"
#include "traqpoint/util/timer.h"

namespace traqpoint {
namespace fs = std::filesystem;

bool DemoOptions::Check() const {
  if (out.empty()) THROW_USER_ERROR("--out is required");
  if (max_keypoints <= 0) THROW_USER_ERROR("--max-keypoints must be > 0, got ", max_keypoints);
  if (num_pairs <= 0) THROW_USER_ERROR("--pairs must be > 0, got ", num_pairs);
  if (width < 64 || height < 64) THROW_USER_ERROR("demo image size must be >= 64x64");
  if (!(inlier_threshold > 0)) THROW_USER_ERROR("--inlier-threshold must be > 0");
  if (!(score_threshold >= 0 && score_threshold < 1))
    THROW_USER_ERROR("--score-threshold must be in [0, 1), got ", score_threshold);
  refine.Check();
  return true;
}

cv::Mat ProceduralImage(int width, int height, uint64_t seed) {
  cv::RNG rng(seed * 7919 + 17);
  cv::Mat img(height, width, CV_8UC3);
  // Smooth colour field, then shapes of many sizes so every detector finds structure.
  cv::Mat small(4, 4, CV_8UC3);
  rng.fill(small, cv::RNG::UNIFORM, 40, 200);
  cv::resize(small, img, img.size(), 0, 0, cv::INTER_CUBIC);
  for (int i = 0; i < 260; ++i) {
    const cv::Point p(rng.uniform(0, width), rng.uniform(0, height));
    const cv::Scalar c(rng.uniform(0, 256), rng.uniform(0, 256), rng.uniform(0, 256));
    const int s = rng.uniform(3, std::max(4, width / 12));
    switch (i % 4) {
      case 0: cv::circle(img, p, s, c, -1, cv::LINE_AA); break;
      case 1: cv::rectangle(img, p, p + cv::Point(s, rng.uniform(3, s + 4)), c, -1); break;
      case 2: cv::line(img, p, p + cv::Point(rng.uniform(-s, s), rng.uniform(-s, s)), c, 2,
                       cv::LINE_AA); break;
      default: {
        std::vector<cv::Point> tri{p, p + cv::Point(s, rng.uniform(-s, s)),
                                   p + cv::Point(rng.uniform(-s, s), s)};
        cv::fillConvexPoly(img, tri, c, cv::LINE_AA);
      }
    }
  }
  cv::Mat noise(img.size(), CV_8UC3);
  rng.fill(noise, cv::RNG::NORMAL, 0, 6);
  img += noise;
  return img;
}

cv::Matx33d RandomHomography(int width, int height, uint64_t seed) {
  std::mt19937_64 gen(seed * 104729 + 3);
  std::uniform_real_distribution<double> u(-1, 1);
  const double w = width, h = height;
  const double angle = 15.0 * u(gen) * CV_PI / 180, scale = 1.0 + 0.15 * u(gen);
  std::vector<cv::Point2f> src{{0, 0}, {float(w), 0}, {float(w), float(h)}, {0, float(h)}};
  std::vector<cv::Point2f> dst;
  const cv::Point2d c(w / 2, h / 2);
  for (const auto& p : src) {
    // Rotation and scale about the centre, then a corner jitter for perspective.
    const double x = p.x - c.x, y = p.y - c.y;
    const double rx = scale * (std::cos(angle) * x - std::sin(angle) * y);
    const double ry = scale * (std::sin(angle) * x + std::cos(angle) * y);
    dst.emplace_back(float(c.x + rx + 0.08 * w * u(gen)), float(c.y + ry + 0.08 * h * u(gen)));
  }
  const cv::Mat H = cv::getPerspectiveTransform(src, dst);
  return cv::Matx33d(H);
}

namespace {

// Resize keeping the aspect, then centre-crop to exactly width x height.
cv::Mat FitImage(const cv::Mat& img, int width, int height) {
  const double f = std::max(double(width) / img.cols, double(height) / img.rows);
  cv::Mat r;
  cv::resize(img, r, cv::Size(std::max(width, int(std::ceil(img.cols * f))),
                              std::max(height, int(std::ceil(img.rows * f)))),
             0, 0, f < 1 ? cv::INTER_AREA : cv::INTER_LINEAR);
  const int x = (r.cols - width) / 2, y = (r.rows - height) / 2;
  return r(cv::Rect(x, y, width, height)).clone();
}

struct DemoPair {
  std::string name;
  cv::Mat image0, image1;
  cv::Matx33d H;  // image0 -> image1
};

std::vector<DemoPair> MakePairs(const DemoOptions& o) {
  std::vector<fs::path> photos;
  std::error_code ec;
  if (fs::is_directory(o.image_dir, ec))
    for (const auto& e : fs::directory_iterator(o.image_dir, ec))
      if (e.is_regular_file() && IsImageFile(e.path())) photos.push_back(e.path());
  std::sort(photos.begin(), photos.end());
  std::vector<DemoPair> pairs;
  for (const auto& p : photos) {
    if (int(pairs.size()) >= o.num_pairs) break;
    cv::Mat img;
    try {
      img = ReadImage(p);
    } catch (const std::exception& e) {
      LogWarn(std::string("demo: skipping ") + e.what());
      continue;
    }
    DemoPair d;
    d.name = p.stem().string();
    d.image0 = FitImage(img, o.width, o.height);
    pairs.push_back(d);
  }
  if (pairs.empty()) LogInfo("demo: no photos in " + o.image_dir.string() +
                             ", using procedural images");
  for (int i = int(pairs.size()); i < o.num_pairs; ++i) {
    DemoPair d;
    d.name = "procedural_" + std::to_string(i);
    d.image0 = ProceduralImage(o.width, o.height, o.seed + i);
    pairs.push_back(d);
  }
  for (size_t i = 0; i < pairs.size(); ++i) {
    auto& d = pairs[i];
    d.H = RandomHomography(o.width, o.height, o.seed + i);
    cv::warpPerspective(d.image0, d.image1, cv::Mat(d.H), d.image0.size(), cv::INTER_LINEAR,
                        cv::BORDER_CONSTANT, cv::Scalar::all(0));
  }
  return pairs;
}

std::string SafeName(std::string s) {
  for (char& c : s)
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '-' && c != '_') c = '_';
  return s;
}

}  // namespace

std::vector<DemoResult> RunDemo(const DemoOptions& options) {
  options.Check();
  fs::create_directories(options.out);
  const std::vector<DemoPair> pairs = MakePairs(options);
  std::vector<std::string> methods{ResolveAutoModel(options.model)};
  for (const auto& b : options.baselines)
    if (std::find(methods.begin(), methods.end(), b) == methods.end()) methods.push_back(b);

  if (options.save_pairs)
    for (const auto& p : pairs) {
      const fs::path stem = options.out / SafeName(p.name);
      WriteImageAtomically(stem.string() + "_0.png", p.image0);
      WriteImageAtomically(stem.string() + "_1.png", p.image1);
      std::string h;
      char v[64];
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) {
          std::snprintf(v, sizeof(v), "%.17g%c", p.H(r, c), c == 2 ? '\n' : ' ');
          h += v;
        }
      WriteTextAtomically(stem.string() + "_H.txt", h);
    }

  std::vector<DemoResult> results;
  std::vector<std::string> labels;
  for (const auto& method : methods) {
    ExtractorOptions eo;
    eo.model = method;
    eo.max_keypoints = options.max_keypoints;
    eo.score_threshold = options.score_threshold;
    options.refine.CopyDetectionOptionsTo(&eo);
    const auto extractor = CreateExtractor(eo);
    MatcherOptions mo;
    mo.method = extractor->default_matcher();
    const std::string label = SafeName(IsBaselineName(method) ? method : extractor->name());
    labels.push_back(IsBaselineName(method) ? method : extractor->name() + " (" + method + ")");
    for (const auto& p : pairs) {
      Timer t;
      const Features f0 = extractor->Extract(p.image0);
      Features f1 = extractor->Extract(p.image1);
      DemoResult r;
      r.extract_ms = t.Millis() / 2;
      const Matches m = MatchDescriptors(f0.descriptors, f1.descriptors, mo);
      if ((extractor->dense() && options.refine.radius > 0) || options.refine.flow_window > 0)
        f1.keypoints = RefineMatches(*extractor, p.image0, p.image1, f0, f1, m, options.refine);
      r.pair = p.name;
      r.method = label;
      r.keypoints0 = f0.size();
      r.keypoints1 = f1.size();
      std::vector<bool> inlier(m.matches0.size(), false);
      double err_sum = 0;
      for (size_t i = 0; i < m.matches0.size(); ++i) {
        const int j = m.matches0[i];
        if (j < 0) continue;
        ++r.matches;
        const cv::Vec3d q = p.H * cv::Vec3d(f0.keypoints.at<float>(int(i), 0),
                                            f0.keypoints.at<float>(int(i), 1), 1.0);
        const double dx = q[0] / q[2] - f1.keypoints.at<float>(j, 0);
        const double dy = q[1] / q[2] - f1.keypoints.at<float>(j, 1);
        const double e = std::sqrt(dx * dx + dy * dy);
        err_sum += std::min(e, 100.0);
        inlier[i] = e < options.inlier_threshold;
        r.inliers += inlier[i];
      }
      r.inlier_ratio = r.matches ? double(r.inliers) / r.matches : 0.0;
      r.mean_error_px = r.matches ? err_sum / r.matches : 0.0;
      results.push_back(r);
      WriteImageAtomically(options.out / (SafeName(p.name) + "_" + label + ".png"),
                           DrawMatches(p.image0, f0, p.image1, f1, m, inlier));
      LogInfo("demo: " + p.name + " " + label + ": " + std::to_string(r.matches) +
              " matches, " + std::to_string(r.inliers) + " inliers");
    }
  }

  std::string text =
      "TraqPoint demo: image pairs related by a known homography (image 1 = image 0 warped).\n"
      "Inlier = match whose reprojection error under the true homography is < " +
      std::to_string(options.inlier_threshold).substr(0, 4) +
      " px. TraqPoint matcher: dual-softmax, P >= " +
      std::to_string(DefaultMinProbability()).substr(0, 5) +
      (options.refine.radius > 0
           ? ", matches refined within " + std::to_string(options.refine.radius).substr(0, 4) +
                 " px"
           : std::string()) +
      (options.refine.flow_window > 0
           ? ", every method's matches refined by Lucas-Kanade (" +
                 std::to_string(options.refine.flow_window) + " px window)"
           : std::string()) +
      (options.score_threshold > 0
           ? ", keypoints scoring > " + std::to_string(options.score_threshold).substr(0, 4)
           : std::string()) +
      ".\nMethods:";
  for (const auto& l : labels) text += " " + l + ";";
  text += "\n\n";
  char line[512];
  std::snprintf(line, sizeof(line), "%-24s %-16s %7s %7s %8s %8s %8s %9s %10s\n", "pair",
                "method", "kpts0", "kpts1", "matches", "inliers", "ratio", "err_px", "ms/image");
  text += line;
  Json j = Json::array();
  for (const auto& r : results) {
    std::snprintf(line, sizeof(line), "%-24s %-16s %7d %7d %8d %8d %8.3f %9.2f %10.1f\n",
                  r.pair.substr(0, 24).c_str(), r.method.substr(0, 16).c_str(), r.keypoints0,
                  r.keypoints1, r.matches, r.inliers, r.inlier_ratio, r.mean_error_px,
                  r.extract_ms);
    text += line;
    j.push_back({{"pair", r.pair}, {"method", r.method}, {"keypoints0", r.keypoints0},
                 {"keypoints1", r.keypoints1}, {"matches", r.matches}, {"inliers", r.inliers},
                 {"inlier_ratio", r.inlier_ratio}, {"mean_error_px", r.mean_error_px},
                 {"extract_ms", r.extract_ms}});
  }
  if (methods.front().rfind("traqpoint-", 0) == 0)
    text += "\nNote: no trained model file was found under models/, so the TraqPoint rows use a "
            "randomly initialised " + methods.front() + " (expect few correct matches).\n";
  WriteTextAtomically(options.out / "summary.txt", text);
  WriteJsonFile(options.out / "summary.json",
                Json{{"results", j},
                     {"min_probability", DefaultMinProbability()},
                     {"refine_radius", options.refine.radius},
                     {"score_threshold", options.score_threshold},
                     {"refine_step", options.refine.step},
                     {"subpixel", options.refine.subpixel},
                     {"nms_radius", options.refine.nms_radius},
                     {"flow_window", options.refine.flow_window},
                     {"flow_levels", options.refine.flow_levels},
                     {"flow_max_shift", options.refine.flow_max_shift},
                     {"flow_fb_max", options.refine.flow_fb_max},
                     {"flow_normalize", options.refine.flow_normalize}});
  std::fputs(text.c_str(), stdout);
  return results;
}

}  // namespace traqpoint
