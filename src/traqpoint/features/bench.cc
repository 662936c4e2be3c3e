// Extraction and matching benchmarks, all methods timed in the same process and run.
#include "traqpoint/features/bench.h"

#include <torch/torch.h>

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgproc.hpp>

#include "traqpoint/features/demo.h"
#include "traqpoint/features/dense_match.h"
#include "traqpoint/features/extractor.h"
#include "traqpoint/features/h5io.h"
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
    BenchLine line{m, Median(ms), n, {}, 0};
    if (o.ops > 0) {  // OpCounter sees the libtorch ops only; OpenCV baselines show none
      OpCounter counter(o.ops_by_shape);
      Timer t;
      for (const cv::Mat& image : images) ex->Extract(image);
      const double n_images = double(images.size());
      line.ops_ms = t.Millis() / n_images;  // per extraction, averaged over the images
      line.ops = counter.Stats();
      for (OpStat& r : line.ops) {
        r.ms /= n_images;
        r.flops /= n_images;
      }
      if (int(line.ops.size()) > o.ops) line.ops.resize(o.ops);
    }
    out.push_back(line);
  }
  return out;
}

bool BenchFolderOptions::Check() const {
  if (folder.empty()) THROW_USER_ERROR("bench folder: give a folder of images");
  if (max_images < 2) THROW_USER_ERROR("--max-images must be >= 2, got ", max_images);
  if (max_keypoints <= 0) THROW_USER_ERROR("--max-keypoints must be > 0, got ", max_keypoints);
  if (resize < 0) THROW_USER_ERROR("--resize must be >= 0, got ", resize);
  if (repeats <= 0) THROW_USER_ERROR("--repeats must be > 0, got ", repeats);
  return true;
}

namespace {

namespace fs = std::filesystem;

// Runs argv[0] with argv, waits; throws naming the command when it fails.
void RunProcess(const std::vector<std::string>& args) {
  std::vector<char*> argv;
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  // The child's summary line would interleave with the benchmark's output.
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
  pid_t pid = 0;
  const int rc = posix_spawn(&pid, argv[0], &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) THROW_USER_ERROR("bench folder: cannot start ", args[0]);
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0)
    THROW_USER_ERROR("bench folder: '", args[0], " ", args[1], " ", args[2], "' failed");
}

bool SameFeatures(const fs::path& a, const fs::path& b, const std::vector<ImageEntry>& images) {
  for (const auto& e : images) {
    const Features fa = ReadFeatures(a, e.name), fb = ReadFeatures(b, e.name);
    if (fa.size() != fb.size()) return false;
    if (fa.size() == 0) continue;
    if (cv::norm(fa.keypoints, fb.keypoints, cv::NORM_INF) != 0 ||
        cv::norm(fa.scores, fb.scores, cv::NORM_INF) != 0 ||
        cv::norm(fa.descriptors, fb.descriptors, cv::NORM_INF) != 0)
      return false;
  }
  return true;
}

}  // namespace

BenchFolderResult BenchFolder(const BenchFolderOptions& o) {
  o.Check();
  std::vector<ImageEntry> images = CollectImages(o.folder);
  if (int(images.size()) > o.max_images) images.resize(o.max_images);
  if (images.size() < 2) THROW_USER_ERROR("bench folder: ", o.folder, " holds fewer than 2 images");
  ExtractorOptions eo;
  eo.model = o.model;
  eo.max_keypoints = o.max_keypoints;
  eo.resize = o.resize;
  const auto ex = CreateExtractor(eo);
  BenchFolderResult r;
  r.images = int(images.size());
  for (const auto& e : images) r.keypoints += double(ex->Extract(ReadImage(e.path)).size());
  r.keypoints /= r.images;  // (this pass also warms the network up)
  const fs::path tmp = fs::temp_directory_path() /
                       ("traqpoint_bench_folder_" + std::to_string(::getpid()));
  fs::create_directories(tmp);
  struct Cleanup {
    fs::path dir;
    ~Cleanup() {
      std::error_code ec;
      fs::remove_all(dir, ec);
    }
  } cleanup{tmp};
  r.serial_s = r.overlapped_s = 1e30;
  for (int k = 0; k < o.repeats; ++k) {  // interleaved, so drift hits both modes alike
    for (const bool overlap : {false, true}) {
      ExtractFileOptions fo;
      fo.overlap = overlap;
      fo.progress = false;
      Timer t;
      ExtractToFile(images, *ex, tmp / (overlap ? "overlapped.h5" : "serial.h5"), fo);
      double& best = overlap ? r.overlapped_s : r.serial_s;
      best = std::min(best, t.Seconds());
    }
  }
  r.outputs_equal = SameFeatures(tmp / "serial.h5", tmp / "overlapped.h5", images);
  if (o.processes) {
    const std::string self = o.self.empty() ? fs::read_symlink("/proc/self/exe").string() : o.self;
    Timer t;
    for (size_t i = 0; i < images.size(); ++i) {
      std::vector<std::string> args{self, "extract", images[i].path.string(), "--model", o.model,
                                    "--max-keypoints", std::to_string(o.max_keypoints),
                                    "--resize", std::to_string(o.resize), "-o",
                                    (tmp / ("one_" + std::to_string(i) + ".h5")).string(),
                                    "--quiet"};
      if (o.threads > 0) args.insert(args.end(), {"--threads", std::to_string(o.threads)});
      RunProcess(args);
    }
    r.per_process_s = t.Seconds();
  }
  return r;
}

std::string FormatBenchFolder(const BenchFolderOptions& o, const BenchFolderResult& r) {
  char buf[512];
  std::string s;
  std::snprintf(buf, sizeof(buf), "bench folder: %d images of %s, model %s, long side %d, %.0f keypoints/image\n",
                r.images, o.folder.c_str(), o.model.c_str(), o.resize, r.keypoints);
  s += buf;
  const double base = r.per_process_s > 0 ? r.images / r.per_process_s : 0;
  auto line = [&](const char* name, double seconds) {
    const double ips = r.images / seconds;
    if (base > 0) {
      std::snprintf(buf, sizeof(buf), "%-32s %7.2f img/s  %5.2fx one process per image\n", name,
                    ips, ips / base);
    } else {
      std::snprintf(buf, sizeof(buf), "%-32s %7.2f img/s\n", name, ips);
    }
    s += buf;
  };
  if (r.per_process_s > 0) line("one process per image", r.per_process_s);
  line("one process, serial", r.serial_s);
  line("one process, overlapped", r.overlapped_s);
  std::snprintf(buf, sizeof(buf), "overlapped vs serial: %.2fx; outputs %s\n",
                r.serial_s / r.overlapped_s, r.outputs_equal ? "identical" : "DIFFER");
  s += buf;
  return s;
}

std::string FormatBenchExtract(const std::vector<BenchLine>& lines) {
  double sift = 0;
  for (const auto& l : lines)
    if (l.name == "sift") sift = l.median_ms;
  std::string s;
  char buf[512];
  for (const auto& l : lines) {
    if (sift > 0) {
      std::snprintf(buf, sizeof(buf), "%s  %.1f ms  %.2fx SIFT  (%.0f keypoints)\n",
                    l.name.c_str(), l.median_ms, l.median_ms / sift, l.keypoints);
    } else {
      std::snprintf(buf, sizeof(buf), "%s  %.1f ms  n/a SIFT  (%.0f keypoints)\n", l.name.c_str(),
                    l.median_ms, l.keypoints);
    }
    s += buf;
    if (l.ops.empty()) continue;
    std::snprintf(buf, sizeof(buf),
                  "  one more pass over the images, %.1f ms per extraction; libtorch ops with the "
                  "most time per extraction (calls: in all):\n",
                  l.ops_ms);
    s += buf;
    for (const OpStat& r : l.ops) {
      std::snprintf(buf, sizeof(buf), "    %-40s %5lld calls %8.1f ms %5.1f%%\n", r.name.c_str(),
                    (long long)r.calls, r.ms, 100.0 * r.ms / std::max(l.ops_ms, 1e-9));
      s += buf;
    }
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
