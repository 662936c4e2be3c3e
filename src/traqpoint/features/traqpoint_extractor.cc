// TraqPoint inference: image -> network input -> score map -> keypoints and descriptors.
#include "traqpoint/features/traqpoint_extractor.h"

#include <torch/torch.h>

#include <ATen/Parallel.h>

#include <opencv2/imgproc.hpp>

#include "traqpoint/features/baselines.h"
#include "traqpoint/features/refine.h"
#include "traqpoint/model/model_io.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/runtime.h"

namespace traqpoint {

namespace {

// Pixels of the original image [N,2] (CPU) -> pixels of the network input: the inverse of
// Extract's mapping (network -> resized by RoundedSize -> original by --resize's sx, sy),
// without the reference's coordinate quirk.
torch::Tensor OriginalToNetPixels(torch::Tensor p, float sx, float sy, int w, int h, int nw,
                                  int nh) {
  if (sx != 1.0f || sy != 1.0f) p = (p + 0.5f) / torch::tensor({sx, sy}) - 0.5f;
  return (p + 0.5f) * torch::tensor({float(nw) / float(w), float(nh) / float(h)}) - 0.5f;
}

}  // namespace

torch::Tensor ImageToTensor(const cv::Mat& image, torch::MemoryFormat format) {
  if (image.empty()) THROW_USER_ERROR("empty image given to the extractor");
  if (image.depth() != CV_8U) THROW_USER_ERROR("extractor needs an 8-bit image");
  const int channels = image.channels();
  if (channels != 1 && channels != 3 && channels != 4)
    THROW_USER_ERROR("extractor: unsupported channel count ", channels);
  THROW_CHECK(format == torch::MemoryFormat::Contiguous ||
                  format == torch::MemoryFormat::ChannelsLast,
              "ImageToTensor: NCHW or channels-last");
  // One pass from interleaved BGR(A)/gray bytes to RGB floats in [0,1]: the same value (byte
  // as float, divided by 255) as converting, permuting and dividing as tensors. Planar
  // (NCHW) or interleaved (channels-last, the layout the network's convolutions run in).
  const int h = image.rows, w = image.cols;
  auto t = torch::empty({1, 3, h, w}, torch::TensorOptions(torch::kFloat).memory_format(format));
  const bool planar = format == torch::MemoryFormat::Contiguous;
  const int64_t plane = planar ? int64_t(h) * w : 1, step = planar ? 1 : 3;
  float* r = t.data_ptr<float>();
  float* g = r + plane;
  float* b = g + plane;
  at::parallel_for(0, h, 16, [&](int64_t y0, int64_t y1) {
    for (int64_t y = y0; y < y1; ++y) {
      const uint8_t* src = image.ptr<uint8_t>(int(y));
      const int64_t o = y * w * step;
      for (int64_t x = 0; x < w; ++x) {
        const uint8_t* px = src + x * channels;
        const int64_t i = o + x * step;
        if (channels == 1) {
          r[i] = g[i] = b[i] = float(px[0]) / 255.0f;
        } else {
          r[i] = float(px[2]) / 255.0f;
          g[i] = float(px[1]) / 255.0f;
          b[i] = float(px[0]) / 255.0f;
        }
      }
    }
  });
  return t;
}

TraqPointExtractor::TraqPointExtractor(TraqPoint model, const ExtractorOptions& options,
                                       DetectOptions detect)
    : model_(std::move(model)), options_(options), detect_(detect) {
  options_.Check();
  detect_.top_k = options_.max_keypoints;
  detect_.score_threshold = options_.score_threshold;
  detect_.nms_radius = options_.nms_radius;
  detect_.subpixel = options_.subpixel == "parabola" ? DetectOptions::Subpixel::kParabola
                                                      : DetectOptions::Subpixel::kSoftArgmax;
  // The file's edge test unless the caller's DetectOptions ask for one.
  if (detect_.edge_ratio == 0.0f) {
    detect_.edge_ratio = model_->config().detector.edge_ratio;
    detect_.edge_step = model_->config().detector.edge_step;
  }
  detect_.Check();
  if (model_->config().detector.corner_window > 0 && options_.reference_coordinate_quirk)
    THROW_USER_ERROR("model '", options_.model, "' refines keypoints at image corners "
                     "(detector.corner_window), which the reference's coordinate quirk does "
                     "not define: use a file without it (traqpoint set-detector "
                     "--corner-window 0)");
  device_ = ParseDevice(options_.device.empty() ? DefaultDevice() : options_.device);
  model_->to(device_);
  model_->eval();
}

std::string TraqPointExtractor::name() const { return model_->config().name; }

Features TraqPointExtractor::Extract(const cv::Mat& image) {
  if (image.empty()) THROW_USER_ERROR("empty image given to the extractor");
  c10::InferenceMode inference;
  float sx = 1, sy = 1;  // --resize step (original -> resized)
  const cv::Mat resized = ResizeLongSide(image, options_.resize, &sx, &sy);
  // Channels-last on the CPU: the detector and the backbone convert to it anyway (two
  // copies of the image), and writing it directly costs the same as the planar layout.
  torch::Tensor x = ImageToTensor(resized, device_.is_cpu() ? torch::MemoryFormat::ChannelsLast
                                                            : torch::MemoryFormat::Contiguous)
                        .to(device_);
  const int w = resized.cols, h = resized.rows;
  int nw = 0, nh = 0;
  RoundedSize(w, h, 32, &nw, &nh);
  if (nw != w || nh != h) {
    x = torch::upsample_bilinear2d(x, {nh, nw}, /*align_corners=*/false);
  }
  const auto on_device = torch::TensorOptions().dtype(torch::kFloat).device(device_);
  const torch::Tensor scores = torch::sigmoid(model_->DetectorLogits(x));
  const Detections det = SoftDetect(scores, detect_);
  const DenseOutput dense = model_->Describe(x, /*with_matchability=*/false);

  const torch::Tensor valid = det.valid[0];
  const torch::Tensor kpts = det.keypoints[0].index({valid});  // [N,2] in net pixels
  const torch::Tensor kscores = det.scores[0].index({valid});
  torch::Tensor out_kpts =
      MapToOriginal(kpts, nw, nh, w, h, options_.reference_coordinate_quirk);
  if (sx != 1.0f || sy != 1.0f) {
    out_kpts = (out_kpts + 0.5f) * torch::tensor({sx, sy}, on_device) - 0.5f;
  }
  out_kpts = out_kpts.to(torch::kCPU).contiguous();
  // The reference samples descriptors at its (quirky) pixel coordinates; default mode
  // samples at the refined point itself.
  torch::Tensor sample_at = kpts;
  if (options_.reference_coordinate_quirk) {
    sample_at =
        kpts * torch::tensor({float(nw) / float(nw - 1), float(nh) / float(nh - 1)}, on_device);
  }
  const int corner_window = model_->config().detector.corner_window;
  if (corner_window > 0 && out_kpts.size(0) > 0) {
    // Ours (DetectorConfig::corner_window): the keypoints move on the image itself, and the
    // descriptors are sampled where they moved to (Extract's mapping, inverted).
    const cv::Mat moved = RefineKeypointsAtCorners(
        image, cv::Mat(int(out_kpts.size(0)), 2, CV_32F, out_kpts.data_ptr<float>()),
        corner_window);
    out_kpts = torch::from_blob(const_cast<float*>(moved.ptr<float>()), {moved.rows, 2},
                                torch::kFloat)
                   .clone();
    sample_at = OriginalToNetPixels(out_kpts, sx, sy, w, h, nw, nh).to(device_);
  }
  const torch::Tensor desc =
      SampleDescriptors(dense.descriptors, sample_at.unsqueeze(0), nw, nh)[0];  // [N,D]
  const torch::Tensor d = desc.to(torch::kCPU).contiguous();
  const torch::Tensor s = kscores.to(torch::kCPU).contiguous();
  const int n = int(out_kpts.size(0)), dim = int(d.size(1));
  Features f;
  f.image_size = image.size();
  f.keypoints = cv::Mat(n, 2, CV_32F, out_kpts.data_ptr<float>()).clone();
  f.scores = cv::Mat(n, 1, CV_32F, s.data_ptr<float>()).clone();
  f.descriptors = cv::Mat(n, dim, CV_32F, d.data_ptr<float>()).clone();
  return f;
}

cv::Mat TraqPointExtractor::DescribeAt(const cv::Mat& image, const cv::Mat& keypoints) {
  if (image.empty()) THROW_USER_ERROR("empty image given to the extractor");
  if (keypoints.empty()) return cv::Mat(0, descriptor_dim(), CV_32F);
  if (keypoints.type() != CV_32F || keypoints.cols != 2)
    THROW_USER_ERROR("keypoints must be [N,2] float32, got ", keypoints.rows, "x",
                     keypoints.cols, " of type ", keypoints.type());
  c10::InferenceMode inference;
  float sx = 1, sy = 1;
  const cv::Mat resized = ResizeLongSide(image, options_.resize, &sx, &sy);
  torch::Tensor x = ImageToTensor(resized).to(device_);
  const int w = resized.cols, h = resized.rows;
  int nw = 0, nh = 0;
  RoundedSize(w, h, 32, &nw, &nh);
  if (nw != w || nh != h) x = torch::upsample_bilinear2d(x, {nh, nw}, false);
  const DenseOutput dense = model_->Describe(x, /*with_matchability=*/false);
  // Inverse of Extract's mapping: original -> resized -> network pixels.
  torch::Tensor p =
      torch::from_blob(const_cast<float*>(keypoints.ptr<float>()), {keypoints.rows, 2},
                       torch::kFloat)
          .clone();  // on the CPU: the mapping below runs there, sampling on device_
  torch::Tensor sample_at;
  if (options_.reference_coordinate_quirk) {
    if (sx != 1.0f || sy != 1.0f) p = (p + 0.5f) / torch::tensor({sx, sy}) - 0.5f;
    const auto net = p / torch::tensor({float(nw) / float(nw - 1) * (float(w) / float(nw)),
                                        float(nh) / float(nh - 1) * (float(h) / float(nh))});
    sample_at = net * torch::tensor({float(nw) / float(nw - 1), float(nh) / float(nh - 1)});
  } else {
    sample_at = OriginalToNetPixels(p, sx, sy, w, h, nw, nh);
  }
  const torch::Tensor d =
      SampleDescriptors(dense.descriptors, sample_at.to(device_).unsqueeze(0), nw, nh)[0]
          .to(torch::kCPU)
          .contiguous();
  return cv::Mat(int(d.size(0)), int(d.size(1)), CV_32F, d.data_ptr<float>()).clone();
}

std::unique_ptr<Extractor> CreateTraqPointExtractor(const ExtractorOptions& options) {
  options.Check();
  return std::make_unique<TraqPointExtractor>(ResolveModel(options.model), options);
}

}  // namespace traqpoint
