// Speed benchmarks of extraction and matching (`traqpoint bench extract` / `bench match`).
#pragma once

#include <string>
#include <vector>

namespace traqpoint {

struct BenchExtractOptions {
  std::vector<std::string> methods{"traqpoint-s", "traqpoint-t", "sift", "orb"};
  int width = 640, height = 480;  // benchmark image size
  int max_keypoints = 4096;
  int repeats = 5;                // timed runs per method (median reported)
  int warmup = 1;                 // untimed runs first
  // Photos resized to width x height; each method's figure is the median over all images
  // and repeats. Empty: the photographs installed from Debian packages (data/render_texture.h,
  // at most max_photos, sorted by path), or the procedural image when none is installed.
  std::vector<std::string> images;
  int max_photos = 8;
  bool procedural = false;  // force the demo's procedural image
  bool Check() const;
};

struct BenchLine {
  std::string name;
  double median_ms = 0;
  double keypoints = 0;  // mean over the images
};

// Times every method on the same procedural image, each with options.max_keypoints.
std::vector<BenchLine> BenchExtract(const BenchExtractOptions& options);

// "NAME  MEDIAN ms  RATIOx SIFT" lines (ratio to the "sift" entry, or "n/a").
std::string FormatBenchExtract(const std::vector<BenchLine>& lines);

struct BenchMatchOptions {
  int num0 = 4096, num1 = 4096, dim = 256;  // descriptor sets
  int repeats = 5, warmup = 1;
  bool Check() const;
};

struct BenchMatchResult {
  double dual_softmax_ms = 0, dual_softmax_gflops = 0;  // GFLOP = 2*N*M*D / time
  double matmul_ms = 0, matmul_gflops = 0;              // the plain product alone
};

BenchMatchResult BenchMatch(const BenchMatchOptions& options);
std::string FormatBenchMatch(const BenchMatchOptions& options, const BenchMatchResult& r);

}  // namespace traqpoint
