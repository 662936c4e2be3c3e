// Extraction and matching benchmarks, all methods timed in the same process and run.
#include "traqpoint/features/bench.h"

#include <torch/torch.h>

#include <cstdio>
#include <opencv2/imgproc.hpp>

#include "traqpoint/features/demo.h"
#include "traqpoint/features/dense_match.h"
#include "traqpoint/features/extractor.h"
#include "traqpoint/data/render_texture.h"
#include "traqpoint/features/pipeline.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/log.h"
#include "traqpoint/util/timer.h"

namespace traqpoint {

bool BenchExtractOptions::Check() const {
  if (methods.empty()) THROW_USER_ERROR("bench extract: no method given");
  if (width < 32 || height < 32) THROW_USER_ERROR("bench extract: image must be >= 32x32");
  if (max_keypoints <= 0) THROW_USER_ERROR("--max-keypoints must be > 0, got ", max_keypoints);
  if (repeats <= 0) THROW_USER_ERROR("--repeats must be > 0, got ", repeats);
  if (warmup < 0) THROW_USER_ERROR("--warmup must be >= 0, got ", warmup);
  if (max_photos <= 0) THROW_USER_ERROR("--max-photos must be > 0, got ", max_photos);
  return true;
}

bool BenchMatchOptions::Check() const {
  if (num0 <= 0 || num1 <= 0 || dim <= 0) THROW_USER_ERROR("bench match: sizes must be > 0");
  if (repeats <= 0) THROW_USER_ERROR("--repeats must be > 0, got ", repeats);
  if (warmup < 0) THROW_USER_ERROR("--warmup must be >= 0, got ", warmup);
  return true;
}

std::vector<BenchLine> BenchExtract(const BenchExtractOptions& o) {
  o.Check();
  std::vector<std::string> paths = o.images;
  if (paths.empty() && !o.procedural) {
    try {
      for (const auto& p : FindPhotos()) {
        if (int(paths.size()) >= o.max_photos) break;
        paths.push_back(p.path.string());
      }
    } catch (const std::exception&) {
      LogWarn("bench extract: no photographs installed; timing the procedural image");
    }
  }
  std::vector<cv::Mat> images;
  for (const auto& p : paths) {
    cv::Mat m;
    cv::resize(ReadImage(p), m, cv::Size(o.width, o.height), 0, 0, cv::INTER_AREA);
    images.push_back(m);
  }
  if (images.empty()) images.push_back(ProceduralImage(o.width, o.height, 1));
  LogInfo("bench extract: " + std::to_string(images.size()) +
          (paths.empty() ? " procedural image" : " photo(s), first " + paths.front()));
  std::vector<BenchLine> out;
  for (const auto& m : o.methods) {
    ExtractorOptions eo;
    eo.model = m;
    eo.max_keypoints = o.max_keypoints;
    const auto ex = CreateExtractor(eo);
    for (int i = 0; i < o.warmup; ++i) ex->Extract(images[0]);
    std::vector<double> ms;
    double n = 0;
    for (const cv::Mat& image : images) {
      for (int i = 0; i < o.repeats; ++i) {
        Timer t;
        const int k = ex->Extract(image).size();
        ms.push_back(t.Millis());
        if (i == 0) n += double(k) / images.size();
      }
    }
    out.push_back({m, Median(ms), n});
  }
  return out;
}

std::string FormatBenchExtract(const std::vector<BenchLine>& lines) {
  double sift = 0;
  for (const auto& l : lines)
    if (l.name == "sift") sift = l.median_ms;
  std::string s;
  char buf[256];
  for (const auto& l : lines) {
    if (sift > 0) {
      std::snprintf(buf, sizeof(buf), "%s  %.1f ms  %.2fx SIFT  (%.0f keypoints)\n",
                    l.name.c_str(), l.median_ms, l.median_ms / sift, l.keypoints);
    } else {
      std::snprintf(buf, sizeof(buf), "%s  %.1f ms  n/a SIFT  (%.0f keypoints)\n", l.name.c_str(),
                    l.median_ms, l.keypoints);
    }
    s += buf;
  }
  return s;
}

BenchMatchResult BenchMatch(const BenchMatchOptions& o) {
  o.Check();
  torch::NoGradGuard no_grad;
  torch::manual_seed(0);
  const auto unit = [](torch::Tensor t) { return t / t.norm(2, 1, true); };
  const torch::Tensor d0 = unit(torch::randn({o.num0, o.dim}));
  const torch::Tensor d1 = unit(torch::randn({o.num1, o.dim}));
  const double gflop = 2.0 * o.num0 * o.num1 * o.dim * 1e-9;
  std::vector<double> ds, mm;
  int64_t sink = 0;  // keeps results alive so nothing is optimised away
  for (int i = 0; i < o.warmup + o.repeats; ++i) {
    Timer t;
    const torch::Tensor p = torch::mm(d0, d1.t());
    sink += p.size(0);
    const double mm_ms = t.Millis();
    t.Reset();
    const DenseMatches m = DualSoftmaxMatch(d0, d1, 20.0f, 0.01f);
    sink += m.matches0.size(0);
    const double ds_ms = t.Millis();
    if (i >= o.warmup) {
      mm.push_back(mm_ms);
      ds.push_back(ds_ms);
    }
  }
  THROW_CHECK_GT(sink, 0);
  BenchMatchResult r;
  r.dual_softmax_ms = Median(ds);
  r.matmul_ms = Median(mm);
  r.dual_softmax_gflops = gflop / (r.dual_softmax_ms * 1e-3);
  r.matmul_gflops = gflop / (r.matmul_ms * 1e-3);
  return r;
}

std::string FormatBenchMatch(const BenchMatchOptions& o, const BenchMatchResult& r) {
  char buf[512];
  std::snprintf(buf, sizeof(buf),
                "dual-softmax %dx%dx%d  %.1f ms  %.1f GFLOP/s\n"
                "matmul       %dx%dx%d  %.1f ms  %.1f GFLOP/s\n"
                "dual-softmax / matmul: %.0f%% of the matrix-multiply GFLOP/s\n",
                o.num0, o.num1, o.dim, r.dual_softmax_ms, r.dual_softmax_gflops, o.num0, o.num1,
                o.dim, r.matmul_ms, r.matmul_gflops,
                100.0 * r.dual_softmax_gflops / r.matmul_gflops);
  return buf;
}

}  // namespace traqpoint
