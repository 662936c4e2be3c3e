// Training data loader: resizing with K/depth, photometric augmentation, deterministic
// batch order and background prefetching.
#include "traqpoint/data/loader.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <opencv2/imgproc.hpp>
#include <random>

#include "traqpoint/util/check.h"

namespace traqpoint {
namespace {

// SplitMix64: decorrelates seeds built from small integers (step, sample, frame).
uint64_t Mix(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}
uint64_t Mix(uint64_t a, uint64_t b) { return Mix(a ^ Mix(b)); }

int RoundToMultiple(double v, int m) {
  return std::max(m, static_cast<int>(std::lround(v / m)) * m);
}

cv::Mat ResizeDepth(const cv::Mat& depth, cv::Size size, bool bilinear) {
  cv::Mat out;
  if (!bilinear) {
    cv::resize(depth, out, size, 0, 0, cv::INTER_NEAREST);
    return out;
  }
  // Validity-weighted bilinear: interpolate depth*valid and valid, divide; pixels with less
  // than half valid support become invalid.
  cv::Mat valid = depth > 0;
  valid.convertTo(valid, CV_32F, 1.0 / 255);
  cv::Mat num, den;
  cv::resize(depth.mul(valid), num, size, 0, 0, cv::INTER_LINEAR);
  cv::resize(valid, den, size, 0, 0, cv::INTER_LINEAR);
  out = cv::Mat::zeros(size, CV_32F);
  for (int y = 0; y < size.height; ++y) {
    const float* n = num.ptr<float>(y);
    const float* d = den.ptr<float>(y);
    float* o = out.ptr<float>(y);
    for (int x = 0; x < size.width; ++x) o[x] = d[x] >= 0.5f ? n[x] / d[x] : 0.f;
  }
  return out;
}

}  // namespace

bool ResizeOptions::Check() const {
  if (size < 0) THROW_USER_ERROR("resize size must be >= 0, got ", size);
  if (mode == Mode::kSquare && size == 0) THROW_USER_ERROR("square resize needs a size > 0");
  THROW_CHECK_GE(multiple, 1);
  return true;
}

cv::Size ResizedSize(int w, int h, const ResizeOptions& o) {
  if (o.mode == ResizeOptions::Mode::kSquare) return {o.size, o.size};
  const double s = o.size > 0 ? static_cast<double>(o.size) / std::max(w, h) : 1.0;
  return {RoundToMultiple(w * s, o.multiple), RoundToMultiple(h * s, o.multiple)};
}

void ResizeFrame(FrameData* f, const ResizeOptions& o) {
  const cv::Size in = f->rgb.size();
  const cv::Size out = ResizedSize(in.width, in.height, o);
  if (!f->depth.empty() && f->depth.size() != in) {
    // Depth recorded at another resolution (ScanNet): bring it to the image first.
    f->depth = ResizeDepth(f->depth, in, false);
  }
  if (out == in) return;
  const bool shrink = out.width < in.width && out.height < in.height;
  cv::resize(f->rgb, f->rgb, out, 0, 0, shrink ? cv::INTER_AREA : cv::INTER_LINEAR);
  if (!f->depth.empty()) f->depth = ResizeDepth(f->depth, out, o.depth_bilinear);
  f->K = Camera::FromK(f->K, in.width, in.height).Resized(out.width, out.height, o.k_convention).K();
}

bool AugmentOptions::Check() const {
  THROW_CHECK(brightness >= 0 && contrast >= 0 && contrast < 1 && gamma >= 0 &&
                  hue_degrees >= 0 && noise_sigma >= 0 && blur_probability >= 0 &&
                  blur_probability <= 1 && blur_sigma_max >= 0.3,
              "bad augmentation options");
  return true;
}

void AugmentImage(cv::Mat* rgb, const AugmentOptions& o, uint64_t seed) {
  if (!o.enabled) return;
  THROW_CHECK(rgb->type() == CV_8UC3, "AugmentImage wants CV_8UC3");
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0), u01(0.0, 1.0);
  const double shift = o.brightness * u(rng);
  const double gain = 1.0 + o.contrast * u(rng);
  const double gamma = std::exp(o.gamma * u(rng));
  const double hue = o.hue_degrees * u(rng);
  const double sigma = o.noise_sigma * u01(rng);
  const bool blur = u01(rng) < o.blur_probability;
  const double blur_sigma = 0.3 + (o.blur_sigma_max - 0.3) * u01(rng);
  const uint64_t noise_seed = rng();

  cv::Mat f;
  rgb->convertTo(f, CV_32FC3, 1.0 / 255);
  if (hue != 0.0) {
    cv::Mat hsv;
    cv::cvtColor(f, hsv, cv::COLOR_RGB2HSV);  // H in degrees for float images
    for (int y = 0; y < hsv.rows; ++y) {
      auto* p = hsv.ptr<cv::Vec3f>(y);
      for (int x = 0; x < hsv.cols; ++x) {
        float h = p[x][0] + static_cast<float>(hue);
        p[x][0] = h < 0 ? h + 360.f : (h >= 360.f ? h - 360.f : h);
      }
    }
    cv::cvtColor(hsv, f, cv::COLOR_HSV2RGB);
  }
  // Contrast around mid-grey, brightness, then gamma on [0, 1]: (f - 0.5) * gain + 0.5 + shift
  // on every channel (a MatExpr with a plain double warns that multi-channel semantics may
  // change; convertTo says what is meant).
  f.convertTo(f, CV_32F, gain, 0.5 - 0.5 * gain + shift);
  cv::max(f, 0.0, f);
  cv::min(f, 1.0, f);
  if (gamma != 1.0) cv::pow(f, gamma, f);
  if (blur) cv::GaussianBlur(f, f, cv::Size(0, 0), blur_sigma);
  if (sigma > 0) {
    cv::Mat noise(f.size(), CV_32FC3);
    cv::RNG cvrng(noise_seed);
    cvrng.fill(noise, cv::RNG::NORMAL, 0.0, sigma / 255.0);
    f += noise;
  }
  f.convertTo(*rgb, CV_8UC3, 255.0);  // saturating
}

bool LoaderOptions::Check() const {
  if (batch_size < 1) THROW_USER_ERROR("batch size must be >= 1, got ", batch_size);
  THROW_CHECK_GE(num_workers, 0);
  THROW_CHECK_GE(prefetch, 1);
  resize.Check();
  augment.Check();
  return true;
}

DataLoader::DataLoader(TrainingIndex index, LoaderOptions options)
    : index_(std::move(index)), options_(std::move(options)) {
  options_.Check();
  if (options_.kind == LoaderOptions::Kind::kPairs) {
    entries_.resize(index_.pairs.size());
    std::iota(entries_.begin(), entries_.end(), 0);
  } else {
    for (size_t i = 0; i < index_.sequences.size(); ++i) {
      const auto& b = index_.sequences[i].bin;
      if (options_.bins.empty() ||
          std::find(options_.bins.begin(), options_.bins.end(), b) != options_.bins.end())
        entries_.push_back(static_cast<int>(i));
    }
  }
  if (entries_.empty())
    THROW_USER_ERROR("training index has no ",
                     options_.kind == LoaderOptions::Kind::kPairs ? "pairs" : "sequences",
                     options_.bins.empty() ? "" : " in the requested overlap bins");
  for (int i = 0; i < options_.num_workers; ++i) workers_.emplace_back([this] { Worker(); });
}

DataLoader::~DataLoader() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  for (auto& t : workers_) t.join();
}

int64_t DataLoader::StepsPerEpoch() const {
  return std::max<int64_t>(1, NumSamples() / options_.batch_size);
}

Sample DataLoader::LoadSample(int64_t entry, uint64_t aug_seed) const {
  Sample s;
  s.index = entry;
  int scene = 0;
  std::vector<int> frames;
  if (options_.kind == LoaderOptions::Kind::kPairs) {
    const PairEntry& p = index_.pairs.at(entry);
    scene = p.scene;
    frames = {p.frame0, p.frame1};
  } else {
    const SequenceEntry& e = index_.sequences.at(entry);
    scene = e.scene;
    frames = e.frames;
  }
  const FrameList& list = index_.scenes.at(scene);
  for (size_t k = 0; k < frames.size(); ++k) {
    const FrameRecord& r = list.frames.at(frames[k]);
    FrameData f;
    f.name = list.name + "/" + r.name;
    f.rgb = LoadImageRgb(r.image);
    if (options_.load_depth && !r.depth.empty()) f.depth = LoadDepthMap(r.depth, list.png_depth_scale);
    f.K = r.K;
    // K belongs to the stored image; when the record's size is known and differs from the
    // decoded image, follow the image.
    if (r.width > 0 && r.height > 0 && (r.width != f.rgb.cols || r.height != f.rgb.rows))
      f.K = Camera::FromK(r.K, r.width, r.height)
                .Resized(f.rgb.cols, f.rgb.rows, options_.resize.k_convention)
                .K();
    f.cam_from_world = r.cam_from_world;
    ResizeFrame(&f, options_.resize);
    AugmentImage(&f.rgb, options_.augment, Mix(aug_seed, k));
    s.frames.push_back(std::move(f));
  }
  return s;
}

Batch DataLoader::At(int64_t step) const {
  THROW_CHECK_GE(step, 0);
  const int64_t spe = StepsPerEpoch();
  Batch b;
  b.step = step;
  b.epoch = step / spe;
  const int64_t n = NumSamples();
  std::vector<int64_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  if (options_.shuffle) {
    std::mt19937_64 rng(Mix(options_.seed, static_cast<uint64_t>(b.epoch)));
    std::shuffle(order.begin(), order.end(), rng);
  }
  const int64_t first = (step % spe) * options_.batch_size;
  for (int i = 0; i < options_.batch_size; ++i) {
    const int64_t entry = entries_[order[(first + i) % n]];
    b.samples.push_back(LoadSample(entry, Mix(Mix(options_.seed, step), i)));
  }
  return b;
}

void DataLoader::Schedule() {
  while (scheduled_until_ < next_ + options_.prefetch) todo_.push_back(scheduled_until_++);
}

void DataLoader::Worker() {
  std::unique_lock<std::mutex> lock(mu_);
  while (true) {
    cv_.wait(lock, [&] { return stop_ || !todo_.empty(); });
    if (stop_) return;
    const int64_t step = todo_.front();
    todo_.pop_front();
    const int64_t gen = generation_;
    lock.unlock();
    Batch b;
    std::string err;
    try {
      b = At(step);
    } catch (const std::exception& e) {
      err = e.what();
    }
    lock.lock();
    if (gen != generation_) continue;  // a Seek() made this step stale
    if (err.empty()) done_[step] = std::move(b);
    else failed_[step] = err;
    cv_.notify_all();
  }
}

void DataLoader::Seek(int64_t step) {
  std::lock_guard<std::mutex> lock(mu_);
  ++generation_;
  todo_.clear();
  done_.clear();
  failed_.clear();
  next_ = scheduled_until_ = step;
}

Batch DataLoader::Next() {
  if (workers_.empty()) return At(next_++);
  std::unique_lock<std::mutex> lock(mu_);
  Schedule();
  cv_.notify_all();
  const int64_t want = next_;
  cv_.wait(lock, [&] { return done_.count(want) || failed_.count(want); });
  if (failed_.count(want)) {
    const std::string err = failed_[want];
    failed_.erase(want);
    ++next_;
    throw Error(err);
  }
  Batch b = std::move(done_[want]);
  done_.erase(want);
  ++next_;
  Schedule();
  cv_.notify_all();
  return b;
}

}  // namespace traqpoint
