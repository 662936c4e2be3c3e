// OpenCV baselines: SIFT, RootSIFT (L1-normalise + sqrt), ORB, AKAZE, top-k by response.
#include "traqpoint/features/baselines.h"

#include <algorithm>
#include <numeric>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include "traqpoint/util/check.h"
#include "traqpoint/util/limits.h"

namespace traqpoint {

cv::Mat ToGray(const cv::Mat& image) {
  if (image.empty()) THROW_USER_ERROR("empty image given to the extractor");
  if (image.depth() != CV_8U) THROW_USER_ERROR("extractor needs an 8-bit image");
  cv::Mat gray;
  if (image.channels() == 1) {
    gray = image;
  } else if (image.channels() == 3) {
    cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  } else if (image.channels() == 4) {
    cv::cvtColor(image, gray, cv::COLOR_BGRA2GRAY);
  } else {
    THROW_USER_ERROR("extractor: unsupported channel count ", image.channels());
  }
  return gray;
}

cv::Mat ResizeLongSide(const cv::Mat& image, int long_side, float* scale_x, float* scale_y) {
  *scale_x = *scale_y = 1.0f;
  const int w = image.cols, h = image.rows;
  if (long_side <= 0 || std::max(w, h) == long_side) {
    CheckImageLimits(w, h, "image");
    return image;
  }
  const double f = double(long_side) / std::max(w, h);
  const int64_t nw64 = std::max<int64_t>(1, std::llround(w * f));
  const int64_t nh64 = std::max<int64_t>(1, std::llround(h * f));
  CheckImageLimits(nw64, nh64, "image resized to --resize " + std::to_string(long_side));
  const int nw = int(nw64), nh = int(nh64);
  cv::Mat out;
  cv::resize(image, out, cv::Size(nw, nh), 0, 0, f < 1 ? cv::INTER_AREA : cv::INTER_LINEAR);
  *scale_x = float(w) / nw;
  *scale_y = float(h) / nh;
  return out;
}

namespace {

class OpenCvExtractor : public Extractor {
 public:
  OpenCvExtractor(std::string name, const ExtractorOptions& options)
      : name_(std::move(name)), options_(options) {
    options_.Check();
    const int k = options_.max_keypoints;
    if (name_ == "sift" || name_ == "rootsift") {
      detector_ = cv::SIFT::create();  // all keypoints; the top-k is taken below
    } else if (name_ == "orb") {
      detector_ = cv::ORB::create(k);
    } else if (name_ == "akaze") {
      detector_ = cv::AKAZE::create();
    } else {
      THROW_USER_ERROR("unknown baseline '", name_, "' (known: sift, rootsift, orb, akaze)");
    }
  }

  Features Extract(const cv::Mat& image) override {
    const cv::Mat gray = ToGray(image);
    float sx = 1, sy = 1;
    const cv::Mat input = ResizeLongSide(gray, options_.resize, &sx, &sy);
    std::vector<cv::KeyPoint> kps;
    cv::Mat desc;
    detector_->detectAndCompute(input, cv::noArray(), kps, desc);
    // Strongest first; stable so equal responses keep OpenCV's order (deterministic).
    std::vector<int> order(kps.size());
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(),
                     [&](int a, int b) { return kps[a].response > kps[b].response; });
    const int n = std::min<int>(order.size(), options_.max_keypoints);
    Features f;
    f.image_size = image.size();
    f.keypoints.create(n, 2, CV_32F);
    f.scores.create(n, 1, CV_32F);
    f.descriptors.create(n, desc.empty() ? 0 : desc.cols, desc.empty() ? CV_32F : desc.type());
    for (int i = 0; i < n; ++i) {
      const cv::KeyPoint& kp = kps[order[i]];
      f.keypoints.at<float>(i, 0) = (kp.pt.x + 0.5f) * sx - 0.5f;
      f.keypoints.at<float>(i, 1) = (kp.pt.y + 0.5f) * sy - 0.5f;
      f.scores.at<float>(i, 0) = kp.response;
      desc.row(order[i]).copyTo(f.descriptors.row(i));
    }
    if (f.descriptors.type() == CV_32F) {
      for (int i = 0; i < n; ++i) {
        cv::Mat row = f.descriptors.row(i);
        if (name_ == "rootsift") {
          // RootSIFT (Arandjelovic & Zisserman 2012): L1-normalise, then square root, so the
          // dot product is the Hellinger kernel; the result is L2-normalised by construction.
          const double l1 = cv::norm(row, cv::NORM_L1);
          if (l1 > 0) row /= l1;
          cv::sqrt(row, row);
        } else {
          const double l2 = cv::norm(row, cv::NORM_L2);
          if (l2 > 0) row /= l2;
        }
      }
    }
    if (f.descriptors.cols == 0) f.descriptors.create(n, name_ == "orb" ? 32 : 128,
                                                      name_ == "orb" || name_ == "akaze"
                                                          ? CV_8U : CV_32F);
    return f;
  }

  std::string name() const override { return name_; }
  std::string default_matcher() const override {
    return (name_ == "orb" || name_ == "akaze") ? "hamming-ratio" : "ratio";
  }

 private:
  std::string name_;
  ExtractorOptions options_;
  cv::Ptr<cv::Feature2D> detector_;
};

}  // namespace

std::unique_ptr<Extractor> CreateBaselineExtractor(const std::string& name,
                                                   const ExtractorOptions& options) {
  return std::make_unique<OpenCvExtractor>(name, options);
}

}  // namespace traqpoint
