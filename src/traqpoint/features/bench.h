// Speed benchmarks of extraction and matching (`traqpoint bench extract` / `bench match`).
#pragma once

#include <string>
#include <vector>

#include "traqpoint/model/op_count.h"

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
  int ops = 0;              // > 0: one more pass over the images per method with OpCounter, N rows
  bool ops_by_shape = false;  // op rows per op and input shapes
  bool Check() const;
};

struct BenchLine {
  std::string name;
  double median_ms = 0;
  double keypoints = 0;  // mean over the images
  std::vector<OpStat> ops;  // the counted pass's ops per extraction, most time first (options.ops)
  double ops_ms = 0;        // that pass's wall time per extraction
};

// Times every method on the same procedural image, each with options.max_keypoints.
std::vector<BenchLine> BenchExtract(const BenchExtractOptions& options);

// "NAME  MEDIAN ms  RATIOx SIFT" lines (ratio to the "sift" entry, or "n/a").
std::string FormatBenchExtract(const std::vector<BenchLine>& lines);

// `traqpoint bench folder`: images per second over a folder, three ways, in one run: one
// `traqpoint extract IMAGE` process per image (what a shell loop does: start-up and model
// load every time), one process over the folder with decode, network and HDF5 writing one
// after another, and the same with them overlapped (pipeline.h). The two in-process outputs
// are read back and compared.
struct BenchFolderOptions {
  std::string folder;             // images (CollectImages: folder, list file or image)
  std::string model = "auto";
  int max_images = 16;            // the first N images (sorted)
  int max_keypoints = 4096;
  int resize = 640;               // long side, as `extract --resize` (0 = keep)
  int repeats = 2;                // in-process runs of each mode (best kept)
  bool processes = true;          // also time one process per image
  std::string self;               // the traqpoint binary for the process mode ("" = this one)
  int threads = 0;                // passed to the processes (0 = their default)
  bool Check() const;
};
struct BenchFolderResult {
  int images = 0;
  double keypoints = 0;            // mean per image
  double per_process_s = 0;        // total time of the per-image processes (0: not run)
  double serial_s = 0, overlapped_s = 0;  // best of `repeats` in-process runs
  bool outputs_equal = false;      // serial and overlapped features.h5 hold the same features
};
BenchFolderResult BenchFolder(const BenchFolderOptions& options);
std::string FormatBenchFolder(const BenchFolderOptions& options, const BenchFolderResult& r);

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
