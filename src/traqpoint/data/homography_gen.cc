// HPatches-like sequences: random perspective warps of a photo crop and lighting changes.
#include "traqpoint/data/homography_gen.h"

#include <Eigen/Dense>
#include <atomic>
#include <cmath>
#include <fstream>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <thread>

#include "traqpoint/data/scene_gen.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"
#include "traqpoint/util/json.h"
#include "traqpoint/util/progress.h"

namespace traqpoint {
namespace fs = std::filesystem;
using Eigen::Matrix3d;

bool HomographyGenOptions::Check() const {
  return width >= 32 && height >= 32 && images >= 2 && max_corner_shift >= 0 &&
         max_corner_shift < 0.45 && max_rotation_deg >= 0 && max_log_scale >= 0 &&
         exposure_min > 0 && exposure_min <= exposure_max && gamma_min > 0 &&
         gamma_min <= gamma_max && noise_sigma >= 0 && photos.Check();
}

namespace {

Matrix3d ToEigen(const cv::Mat& m) {
  Matrix3d e;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) e(r, c) = m.at<double>(r, c);
  return e;
}

cv::Mat ToCv(const Matrix3d& e) {
  cv::Mat m(3, 3, CV_64F);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m.at<double>(r, c) = e(r, c);
  return m;
}

// Random viewpoint change of difficulty `level` in (0, 1]: where the corners of image 1
// land in image k (rotation and scale about the centre, then independent corner shifts).
Matrix3d RandomHomography(const HomographyGenOptions& o, double level, SceneRng& rng) {
  const double w = o.width, h = o.height;
  const double cx = 0.5 * (w - 1), cy = 0.5 * (h - 1);
  const double angle = rng.Uniform(-1, 1) * o.max_rotation_deg * level * M_PI / 180.0;
  const double scale = std::exp(rng.Uniform(-1, 1) * o.max_log_scale * level);
  std::vector<cv::Point2f> src = {{0, 0}, {float(w - 1), 0}, {float(w - 1), float(h - 1)},
                                  {0, float(h - 1)}};
  std::vector<cv::Point2f> dst;
  for (const auto& p : src) {
    const double dx = p.x - cx, dy = p.y - cy;
    double x = cx + scale * (std::cos(angle) * dx - std::sin(angle) * dy);
    double y = cy + scale * (std::sin(angle) * dx + std::cos(angle) * dy);
    x += rng.Uniform(-1, 1) * o.max_corner_shift * level * w;
    y += rng.Uniform(-1, 1) * o.max_corner_shift * level * h;
    dst.emplace_back(float(x), float(y));
  }
  return ToEigen(cv::getPerspectiveTransform(src, dst));
}

// Global exposure/gamma/colour and a smooth light field (gradient + soft spot), as the
// HPatches i_ sequences change light between shots.
cv::Mat Relight(const cv::Mat& img8, const HomographyGenOptions& o, SceneRng& rng) {
  cv::Mat img;
  img8.convertTo(img, CV_32FC3, 1.0 / 255.0);
  const double exposure =
      std::exp(rng.Uniform(std::log(o.exposure_min), std::log(o.exposure_max)));
  const double gamma = rng.Uniform(o.gamma_min, o.gamma_max);
  cv::Scalar gain;
  for (int c = 0; c < 3; ++c) gain[c] = exposure * rng.Uniform(0.85, 1.15);
  cv::Mat field(img.size(), CV_32F);
  const double gx = rng.Uniform(-0.6, 0.6), gy = rng.Uniform(-0.6, 0.6);
  const double sx = rng.Uniform(0, img.cols), sy = rng.Uniform(0, img.rows);
  const double sr = rng.Uniform(0.2, 0.6) * img.cols, sa = rng.Uniform(-0.5, 0.8);
  for (int y = 0; y < img.rows; ++y) {
    float* f = field.ptr<float>(y);
    for (int x = 0; x < img.cols; ++x) {
      const double u = double(x) / img.cols - 0.5, v = double(y) / img.rows - 0.5;
      const double d2 = ((x - sx) * (x - sx) + (y - sy) * (y - sy)) / (sr * sr);
      f[x] = float(std::max(0.15, 1.0 + gx * u + gy * v + sa * std::exp(-d2)));
    }
  }
  cv::Mat field3;
  cv::merge(std::vector<cv::Mat>{field, field, field}, field3);
  cv::multiply(img, gain, img);
  img = img.mul(field3);
  img = cv::max(img, 0.0);
  cv::pow(img, 1.0 / gamma, img);
  cv::Mat out;
  img.convertTo(out, CV_8UC3, 255.0);
  return out;
}

void AddNoise(cv::Mat* img, double sigma, uint64_t seed) {
  if (sigma <= 0) return;
  cv::Mat n(img->size(), CV_16SC3);
  cv::RNG rng(seed);
  rng.fill(n, cv::RNG::NORMAL, 0.0, sigma);
  cv::Mat wide;
  img->convertTo(wide, CV_16SC3);
  wide += n;
  wide.convertTo(*img, CV_8UC3);
}

}  // namespace

namespace {

// A crop of `photo` the size of the images, resized so the crop maps 1:1 onto image 1 (no
// aliasing) and covering `frac` of it, so warped views still see real content around it.
// Returns the resized photo and A, its pixels -> the crop's pixels.
cv::Mat CropOfPhoto(const HomographyGenOptions& o, const PhotoInfo& info, SceneRng& rng,
                    Matrix3d* A) {
  const double frac = rng.Uniform(0.5, 0.7);
  const cv::Mat photo = LoadPhoto(info.path, 2 * std::max(o.width, o.height));
  const double s = std::min(o.width / (frac * photo.cols), o.height / (frac * photo.rows));
  cv::Mat scaled;
  cv::resize(photo, scaled, cv::Size(), s, s, s < 1 ? cv::INTER_AREA : cv::INTER_CUBIC);
  const double x0 = rng.Uniform(0, std::max(0.0, scaled.cols - double(o.width)));
  const double y0 = rng.Uniform(0, std::max(0.0, scaled.rows - double(o.height)));
  *A = Matrix3d::Identity();
  (*A)(0, 2) = -x0;
  (*A)(1, 2) = -y0;
  return scaled;
}

}  // namespace

HomographySequence MakeHomographySequence(const HomographyGenOptions& o,
                                          const std::vector<PhotoInfo>& photos, int index) {
  THROW_CHECK(o.Check(), "invalid HomographyGenOptions");
  THROW_CHECK(!photos.empty());
  SceneRng rng(MixSeed(o.seed, uint64_t(index), 77));
  HomographySequence seq;
  seq.illumination = index % 2 == 1;
  char name[32];
  std::snprintf(name, sizeof(name), "%s_synth_%04d", seq.illumination ? "i" : "v", index);
  seq.name = name;
  seq.photo = photos[rng.Next() % photos.size()];
  Matrix3d A;
  const cv::Mat scaled = CropOfPhoto(o, seq.photo, rng, &A);
  for (int k = 0; k < o.images; ++k) {
    Matrix3d H = Matrix3d::Identity();
    if (!seq.illumination && k > 0) H = RandomHomography(o, double(k) / (o.images - 1), rng);
    cv::Mat img;
    cv::warpPerspective(scaled, img, ToCv(H * A), cv::Size(o.width, o.height), cv::INTER_LINEAR,
                        cv::BORDER_CONSTANT, cv::Scalar(0, 0, 0));
    if (seq.illumination && k > 0) img = Relight(img, o, rng);
    AddNoise(&img, o.noise_sigma, MixSeed(o.seed, uint64_t(index), 100 + k));
    seq.images.push_back(img);
    seq.H.push_back(H);
  }
  return seq;
}

WarpedPhotoPair MakeWarpedPhotoPair(const HomographyGenOptions& o,
                                    const std::vector<PhotoInfo>& photos, uint64_t seed,
                                    double level, bool relight) {
  THROW_CHECK(o.Check(), "invalid HomographyGenOptions");
  THROW_CHECK(!photos.empty(), "no photos for warped pairs");
  THROW_CHECK(level > 0 && level <= 1, "level must be in (0, 1]");
  SceneRng rng(MixSeed(o.seed, seed, 79));
  WarpedPhotoPair pair;
  pair.photo = photos[rng.Next() % photos.size()];
  Matrix3d A;
  const cv::Mat scaled = CropOfPhoto(o, pair.photo, rng, &A);
  pair.H = RandomHomography(o, level, rng);
  const cv::Size size(o.width, o.height);
  cv::warpPerspective(scaled, pair.image0, ToCv(A), size, cv::INTER_LINEAR,
                      cv::BORDER_CONSTANT, cv::Scalar(0, 0, 0));
  cv::warpPerspective(scaled, pair.image1, ToCv(pair.H * A), size, cv::INTER_LINEAR,
                      cv::BORDER_CONSTANT, cv::Scalar(0, 0, 0));
  if (relight) {
    // Either image may be the brighter one; image 0 keeps its light half of the time.
    if (rng.Bernoulli(0.5)) pair.image0 = Relight(pair.image0, o, rng);
    pair.image1 = Relight(pair.image1, o, rng);
  }
  AddNoise(&pair.image0, o.noise_sigma, MixSeed(o.seed, seed, 200));
  AddNoise(&pair.image1, o.noise_sigma, MixSeed(o.seed, seed, 201));
  return pair;
}

void WriteHomographySequence(const fs::path& dir, const HomographySequence& seq) {
  for (size_t k = 0; k < seq.images.size(); ++k) {
    const fs::path path = dir / (std::to_string(k + 1) + ".png");
    std::vector<uchar> buf;
    if (!cv::imencode(".png", seq.images[k], buf, {cv::IMWRITE_PNG_COMPRESSION, 3}))
      THROW_USER_ERROR("cannot encode PNG for ", path.string());
    WriteTextAtomically(path, std::string(buf.begin(), buf.end()));
    if (k == 0) continue;
    std::ostringstream ss;
    ss.precision(17);
    for (int r = 0; r < 3; ++r) {
      ss << seq.H[k](r, 0) << " " << seq.H[k](r, 1) << " " << seq.H[k](r, 2) << "\n";
    }
    WriteTextAtomically(dir / ("H_1_" + std::to_string(k + 1)), ss.str());
  }
}

Matrix3d ReadHomographyFile(const fs::path& path) {
  const std::string text = ReadFile(path);
  std::istringstream ss(text);
  std::vector<double> v;
  double x;
  while (ss >> x) v.push_back(x);
  if (!ss.eof() || v.size() != 9) {
    THROW_USER_ERROR(path.string(), ": expected a 3x3 homography (9 numbers), got ", v.size(),
                     ss.eof() ? "" : " and unparsable text");
  }
  Matrix3d H;
  for (int i = 0; i < 9; ++i) H(i / 3, i % 3) = v[i];
  return H;
}

void MakeHomographySequences(const fs::path& out, const HomographyGenOptions& o,
                             int num_sequences, int threads) {
  if (!o.Check()) THROW_USER_ERROR("invalid homography generator options");
  const std::vector<PhotoInfo> photos = FindPhotos(o.photos);
  std::vector<Json> entries(num_sequences);
  ProgressBar bar("make-homographies", num_sequences, "seq");
  std::mutex mutex;
  std::atomic<int> next{0};
  std::exception_ptr error;
  std::vector<std::thread> pool;
  for (int t = 0; t < std::max(1, std::min(threads, num_sequences)); ++t) {
    pool.emplace_back([&]() {
      for (int i; (i = next++) < num_sequences;) {
        try {
          const HomographySequence seq = MakeHomographySequence(o, photos, i);
          WriteHomographySequence(out / seq.name, seq);
          std::lock_guard<std::mutex> lock(mutex);
          entries[i] = {{"name", seq.name},
                        {"kind", seq.illumination ? "illumination" : "viewpoint"},
                        {"photo", seq.photo.path.string()},
                        {"package", seq.photo.package},
                        {"license", seq.photo.license},
                        {"copyright", seq.photo.copyright}};
          bar.Tick();
        } catch (...) {
          std::lock_guard<std::mutex> lock(mutex);
          if (!error) error = std::current_exception();
          next = num_sequences;
        }
      }
    });
  }
  for (auto& th : pool) th.join();
  if (error) std::rethrow_exception(error);
  bar.Finish();
  WriteJsonFile(out / "manifest.json",
                {{"generator", "traqpoint make-homographies"},
                 {"seed", o.seed},
                 {"width", o.width},
                 {"height", o.height},
                 {"convention", "H_1_k maps pixel (x, y, 1) of 1.png to k.png (HPatches)"},
                 {"sequences", entries}});
}

}  // namespace traqpoint
