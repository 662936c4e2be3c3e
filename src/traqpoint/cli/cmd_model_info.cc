// `traqpoint model-info`: a model's config, parameter counts per branch and forward time;
// with --image, the detector's logit range and keypoint count on that image (a collapsed or
// over-smoothed policy shows as few keypoints).
#include <torch/torch.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "traqpoint/cli/command.h"
#include "traqpoint/features/traqpoint_extractor.h"
#include "traqpoint/model/bn_check.h"
#include "traqpoint/model/model_io.h"
#include "traqpoint/model/op_count.h"
#include "traqpoint/train/stage2.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/runtime.h"
#include "traqpoint/util/timer.h"

namespace traqpoint::cli {
namespace {

struct ModelInfoOptions {
  std::string model = "traqpoint-s";  // preset name, model file, or PRESET:FILE
  std::string size = "640x480";       // WxH of the timed input (rounded down to /32)
  int runs = 3;                       // timed runs after one warm-up (0 = no timing)
  bool sift = false;                  // also time OpenCV SIFT on a same-size image
  std::string image;                  // report the detector's map on this image
  std::vector<std::string> bn_frames; // a sequence: train- vs eval-mode BatchNorm correlation
  int max_keypoints = 4096;           // top-k for the --image keypoint count
  int ops = 10;                       // op table rows (0 = no FLOP count)
  int gemm = 2048;                    // n of the n x n x n reference product
  bool ops_by_shape = false;          // op table rows per op and input shapes
};

// Logit statistics and the number of keypoints the extractor keeps (top-k, threshold 0).
void ReportImage(TraqPoint model, const ModelInfoOptions& o) {
  const cv::Mat bgr = cv::imread(o.image, cv::IMREAD_COLOR);
  if (bgr.empty()) THROW_USER_ERROR("--image: cannot read '", o.image, "'");
  const int w = bgr.cols / 32 * 32, h = bgr.rows / 32 * 32;
  if (w == 0 || h == 0) THROW_USER_ERROR("--image: '", o.image, "' is smaller than 32x32");
  cv::Mat rgb;
  cv::cvtColor(bgr(cv::Rect(0, 0, w, h)), rgb, cv::COLOR_BGR2RGB);
  const auto x = torch::from_blob(rgb.data, {1, h, w, 3}, torch::kUInt8)
                     .permute({0, 3, 1, 2})
                     .to(torch::kFloat)
                     .div(255)
                     .to(model->parameters().front().device());
  torch::Tensor l;
  {
    torch::NoGradGuard no_grad;
    l = model->DetectorLogits(x).flatten().cpu();
  }
  std::printf("detector on %s (top-left %dx%d): logits min %.4g median %.4g max %.4g (range %.4g)\n",
              o.image.c_str(), w, h, l.min().item<double>(), l.median().item<double>(),
              l.max().item<double>(), (l.max() - l.min()).item<double>());
  ExtractorOptions eo;
  eo.max_keypoints = o.max_keypoints;
  TraqPointExtractor extractor(model, eo);
  const Features f = extractor.Extract(bgr);
  std::printf("keypoints on the whole image (top-k %d, threshold 0): %d\n", o.max_keypoints,
              f.size());
}

torch::Tensor ReadRgb(const std::string& path, int w, int h, const char* flag) {
  const cv::Mat bgr = cv::imread(path, cv::IMREAD_COLOR);
  if (bgr.empty()) THROW_USER_ERROR(flag, ": cannot read '", path, "'");
  cv::Mat rgb;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  if (w > 0) cv::resize(rgb, rgb, cv::Size(w, h), 0, 0, cv::INTER_AREA);
  return torch::from_blob(rgb.data, {1, rgb.rows, rgb.cols, 3}, torch::kUInt8)
      .permute({0, 3, 1, 2})
      .to(torch::kFloat)
      .div(255);
}

// The reference frame's logits with train-mode BatchNorm over the whole sequence (what stage 2
// with --bn sequence optimises) against eval mode (what extraction computes).
void ReportBatchNorm(TraqPoint model, const ModelInfoOptions& o) {
  if (o.bn_frames.size() < 2) THROW_USER_ERROR("--bn-frames needs at least 2 images");
  const cv::Mat first = cv::imread(o.bn_frames[0], cv::IMREAD_COLOR);
  if (first.empty()) THROW_USER_ERROR("--bn-frames: cannot read '", o.bn_frames[0], "'");
  const int w = first.cols / 32 * 32, h = first.rows / 32 * 32;
  if (w == 0 || h == 0) THROW_USER_ERROR("--bn-frames: '", o.bn_frames[0], "' is below 32x32");
  std::vector<torch::Tensor> frames;
  for (const auto& f : o.bn_frames) frames.push_back(ReadRgb(f, w, h, "--bn-frames"));
  const TrainEvalLogits l = DetectorLogitsTrainAndEval(
      model, torch::cat(frames).to(model->parameters().front().device()));
  std::printf("BatchNorm over %zu frames (%dx%d): Spearman rank correlation of the reference "
              "frame's train- and eval-mode logits %.4f\n",
              o.bn_frames.size(), w, h, RankCorrelation(l.train.cpu(), l.eval.cpu()));
}

// A textured grey image so that SIFT finds a realistic number of keypoints.
cv::Mat TexturedImage(int w, int h) {
  cv::Mat img(h, w, CV_8UC1);
  cv::RNG rng(7);
  rng.fill(img, cv::RNG::UNIFORM, 0, 255);
  cv::GaussianBlur(img, img, cv::Size(0, 0), 2.0);
  cv::normalize(img, img, 0, 255, cv::NORM_MINMAX);
  return img;
}

// Resident-set high-water mark of this process in MiB (/proc/self/status VmHWM); -1 when
// unknown. ResetPeakRss() starts a new high-water mark at the current RSS (Linux >= 4.0).
double PeakRssMib(const char* key = "VmHWM:") {
  std::ifstream in("/proc/self/status");
  std::string k;
  while (in >> k) {
    if (k == key) {
      double kb = 0;
      in >> kb;
      return kb / 1024.0;
    }
    std::getline(in, k);
  }
  return -1;
}
bool ResetPeakRss() { return bool(std::ofstream("/proc/self/clear_refs") << "5"); }

// One more forward with OpCounter: the counted GFLOP, the rate they were done at, the plain
// matrix product's rate in the same run, and the ops with the most time.
void ReportOps(TraqPoint model, const torch::Tensor& img, double forward_ms,
               const ModelInfoOptions& o) {
  std::vector<OpStat> rows;
  double flops = 0, counted_ms = 0;
  {
    OpCounter counter(o.ops_by_shape);
    model->Describe(img);
    model->DetectorLogits(img);
    rows = counter.Stats();
    flops = counter.TotalFlops();
  }
  for (const auto& r : rows) counted_ms += r.ms;
  const double gemm = MatmulGflops(o.gemm, 3);
  const double rate = flops / (forward_ms * 1e-3) / 1e9;
  std::printf("arithmetic: %.4g GFLOP per forward (convolutions, matrix products, deformable "
              "attention), %.1f GFLOP/s at the median forward time; torch::mm %dx%dx%d in this "
              "run: %.1f GFLOP/s, so the forward runs at %.0f%% of it\n",
              flops / 1e9, rate, o.gemm, o.gemm, o.gemm, gemm, 100.0 * rate / gemm);
  std::printf("ops with the most time (one counted forward, %.0f ms in its outermost ops):\n",
              counted_ms);
  const int width = o.ops_by_shape ? 72 : 34;
  std::printf("  %-*s %6s %9s %6s %9s %9s\n", width, "op", "calls", "ms", "share", "GFLOP", "GFLOP/s");
  for (size_t i = 0; i < rows.size() && int(i) < o.ops; ++i) {
    const OpStat& r = rows[i];
    std::printf("  %-*s %6lld %9.1f %5.1f%% %9.2f %9s\n", width, r.name.c_str(), (long long)r.calls,
                r.ms, 100.0 * r.ms / std::max(counted_ms, 1e-9), r.flops / 1e9,
                r.flops > 0 ? std::to_string(int(r.flops / (r.ms * 1e-3) / 1e9)).c_str() : "-");
  }
}

int Run(const ModelInfoOptions& o) {
  int w = 0, h = 0;
  if (std::sscanf(o.size.c_str(), "%dx%d", &w, &h) != 2 || w < 32 || h < 32)
    THROW_USER_ERROR("--size must be WxH with both >= 32, got '", o.size, "'");
  w = w / 32 * 32;
  h = h / 32 * 32;
  TraqPoint model = ResolveModel(o.model);
  const torch::Device device = ParseDevice(DefaultDevice());
  model->to(device);
  model->eval();
  std::printf("config: %s\n", model->config().ToJson().dump(2).c_str());
  auto desc = model->descriptor();
  std::printf("parameters: total %lld\n", (long long)CountParameters(*model));
  std::printf("  detector          %12lld\n", (long long)CountParameters(*model->detector()));
  std::printf("  descriptor        %12lld\n", (long long)CountParameters(*desc));
  std::printf("    backbone        %12lld\n", (long long)CountParameters(*desc->backbone));
  std::printf("    input_proj      %12lld\n", (long long)CountParameters(*desc->input_proj));
  std::printf("    transformer     %12lld\n", (long long)CountParameters(*desc->transformer));
  std::printf("    matchability    %12lld\n",
              (long long)CountParameters(*desc->matchibility_head));
  if (!o.image.empty()) ReportImage(model, o);
  if (!o.bn_frames.empty()) ReportBatchNorm(model, o);
  if (o.runs <= 0) return 0;
  torch::NoGradGuard no_grad;
  auto img = torch::rand({1, 3, h, w}).to(device);
  // A CUDA forward returns before it ends: reading one value back waits for it.
  const auto wait = [&](const torch::Tensor& t) {
    if (device.is_cuda()) t.flatten()[0].item<float>();
  };
  const bool reset = !device.is_cuda() && ResetPeakRss();
  const double rss_before = PeakRssMib("VmRSS:");
  std::vector<double> t_desc, t_det;
  for (int i = 0; i <= o.runs; ++i) {
    Timer t;
    auto d = model->Describe(img);
    wait(d.descriptors);
    const double a = t.Millis();
    t.Reset();
    auto l = model->DetectorLogits(img);
    wait(l);
    const double b = t.Millis();
    if (i > 0) {  // the first run warms up allocators and kernels
      t_desc.push_back(a);
      t_det.push_back(b);
    }
  }
  const double md = Median(t_desc), mk = Median(t_det);
  std::printf("forward on %s, %dx%d, %d threads, median of %d: descriptor %.1f ms, detector %.1f ms, "
              "total %.1f ms\n",
              device.str().c_str(), w, h, NumThreads(), o.runs, md, mk, md + mk);
  if (o.ops > 0 && !device.is_cuda()) ReportOps(model, img, md + mk, o);
  if (!device.is_cuda()) {
    const double peak = reset ? PeakRssMib() : -1;
    double param_mib = 0;
    for (const auto& p : model->parameters()) param_mib += p.numel() * p.element_size();
    param_mib /= 1024.0 * 1024.0;
    if (peak > 0) {
      std::printf("memory: peak RSS %.0f MiB during the forward passes (%.0f MiB before them; "
                  "parameters %.0f MiB)\n",
                  peak, rss_before, param_mib);
    }
  }
  if (o.sift) {
    cv::Mat gray = TexturedImage(w, h);
    auto sift = cv::SIFT::create();
    std::vector<double> ts;
    size_t n = 0;
    for (int i = 0; i <= o.runs; ++i) {
      std::vector<cv::KeyPoint> kps;
      cv::Mat d;
      Timer t;
      sift->detectAndCompute(gray, cv::noArray(), kps, d);
      if (i > 0) ts.push_back(t.Millis());
      n = kps.size();
    }
    std::printf("opencv SIFT %dx%d: %.1f ms (%zu keypoints)\n", w, h, Median(ts), n);
  }
  return 0;
}

TRAQPOINT_COMMAND("model-info", "Print a model's config, parameter counts and forward time",
                  [](CLI::App& app) {
                    auto o = std::make_shared<ModelInfoOptions>();
                    AddDeviceOption(app);
                    app.add_option("--model", o->model,
                                   "Preset name, model file, or PRESET:FILE (default "
                                   "traqpoint-s)");
                    app.add_option("--size", o->size, "Timed input size WxH (default 640x480)");
                    app.add_option("--runs", o->runs, "Timed runs, 0 = no timing (default 3)");
                    app.add_flag("--sift", o->sift, "Also time OpenCV SIFT at the same size");
                    app.add_option("--image", o->image,
                                   "Also print the detector's logit range and keypoint count "
                                   "on this image");
                    app.add_option("--bn-frames", o->bn_frames,
                                   "Frames of a sequence (reference first): rank correlation "
                                   "of the reference's logits with train-mode BatchNorm over "
                                   "them vs eval mode");
                    app.add_option("--ops", o->ops,
                                   "Count the forward's FLOPs and print the N ops with the "
                                   "most time (default 10, 0 = off)")
                        ->check(CLI::NonNegativeNumber);
                    app.add_flag("--ops-by-shape", o->ops_by_shape,
                                 "One op-table row per op and input shapes");
                    app.add_option("--gemm", o->gemm,
                                   "n of the n x n x n torch::mm whose GFLOP/s the forward is "
                                   "compared with (default 2048)")
                        ->check(CLI::Range(16, 16384));
                    app.add_option("--max-keypoints", o->max_keypoints,
                                   "Top-k for the --image keypoint count (default 4096)");
                    return [o]() { return Run(*o); };
                  });

}  // namespace
}  // namespace traqpoint::cli
