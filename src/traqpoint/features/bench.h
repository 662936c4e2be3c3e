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
  std::string image;              // photo resized to width x height; empty = the demo's
                                  // procedural image
  bool Check() const;
};

struct BenchLine {
  std::string name;
  double median_ms = 0;
  int keypoints = 0;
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
