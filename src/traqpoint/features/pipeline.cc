// Extraction and matching over files: image collection, features.h5 / matches.h5, drawings.
#include "traqpoint/features/pipeline.h"

#include <algorithm>
#include <condition_variable>
#include <deque>
#include <exception>
#include <fstream>
#include <map>
#include <mutex>
#include <optional>
#include <thread>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "traqpoint/features/h5io.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"
#include "traqpoint/util/limits.h"
#include "traqpoint/util/progress.h"

namespace traqpoint {
namespace fs = std::filesystem;

bool IsImageFile(const fs::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
  static const char* kExts[] = {".jpg", ".jpeg", ".png", ".ppm", ".pgm",
                                ".bmp", ".tif",  ".tiff", ".webp"};
  return std::any_of(std::begin(kExts), std::end(kExts), [&](const char* e) { return ext == e; });
}

namespace {

std::string Trim(const std::string& s) {
  const auto a = s.find_first_not_of(" \t\r\n");
  if (a == std::string::npos) return "";
  const auto b = s.find_last_not_of(" \t\r\n");
  return s.substr(a, b - a + 1);
}

}  // namespace

std::vector<ImageEntry> CollectImages(const fs::path& input, const fs::path& image_dir) {
  if (!fs::exists(input)) THROW_USER_ERROR("input not found: ", input.string());
  std::vector<ImageEntry> out;
  if (fs::is_directory(input)) {
    for (const auto& e : fs::recursive_directory_iterator(input)) {
      if (e.is_regular_file() && IsImageFile(e.path()))
        out.push_back({fs::relative(e.path(), input).generic_string(), e.path()});
    }
    std::sort(out.begin(), out.end(),
              [](const ImageEntry& a, const ImageEntry& b) { return a.name < b.name; });
    if (out.empty()) THROW_USER_ERROR("no image files in folder ", input.string());
    return out;
  }
  if (IsImageFile(input)) return {{input.filename().string(), input}};
  // Anything else is a list file.
  const fs::path base = image_dir.empty() ? input.parent_path() : image_dir;
  std::ifstream in(input);
  if (!in) THROW_USER_ERROR("cannot open image list ", input.string());
  std::string line;
  while (std::getline(in, line)) {
    line = Trim(line);
    if (line.empty() || line[0] == '#') continue;
    out.push_back({line, base / line});
  }
  if (out.empty()) THROW_USER_ERROR("image list ", input.string(), " names no image");
  return out;
}

std::optional<std::pair<int64_t, int64_t>> PeekImageSize(const fs::path& path) {
  std::ifstream f(path, std::ios::binary);
  auto bytes = [&](int n) {
    std::string b(size_t(n), '\0');
    return f.read(b.data(), n) ? b : std::string();
  };
  auto be = [](const std::string& b, size_t at, int n) {
    int64_t v = 0;
    for (int i = 0; i < n; ++i) v = (v << 8) | uint8_t(b[at + size_t(i)]);
    return v;
  };
  const std::string head = bytes(2);
  if (head.empty()) return std::nullopt;
  if (head == "\x89P") {  // PNG: the 8-byte signature, then the IHDR chunk
    const std::string rest = bytes(22);
    if (rest.size() == 22 && rest.compare(0, 6, "NG\r\n\x1a\n") == 0 &&
        rest.compare(10, 4, "IHDR") == 0)
      return std::make_pair(be(rest, 14, 4), be(rest, 18, 4));
    return std::nullopt;
  }
  if (uint8_t(head[0]) != 0xFF || uint8_t(head[1]) != 0xD8) return std::nullopt;
  // JPEG: walk the marker segments up to the first frame header (SOFn).
  for (int segment = 0; segment < 4096; ++segment) {
    std::string m = bytes(2);
    while (m.size() == 2 && uint8_t(m[1]) == 0xFF) m = std::string(1, m[1]) + bytes(1);  // fill
    if (m.size() != 2 || uint8_t(m[0]) != 0xFF) return std::nullopt;
    const int marker = uint8_t(m[1]);
    if (marker == 0xD8 || marker == 0x01 || (marker >= 0xD0 && marker <= 0xD7)) continue;
    if (marker == 0xD9 || marker == 0xDA) return std::nullopt;  // end, or scan data first
    const std::string len = bytes(2);
    if (len.size() != 2 || be(len, 0, 2) < 2) return std::nullopt;
    const bool sof = marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 && marker != 0xC8 &&
                     marker != 0xCC;
    if (sof) {
      const std::string frame = bytes(5);
      if (frame.size() != 5) return std::nullopt;
      return std::make_pair(be(frame, 3, 2), be(frame, 1, 2));
    }
    f.seekg(be(len, 0, 2) - 2, std::ios::cur);
  }
  return std::nullopt;
}

cv::Mat ReadImage(const fs::path& path) {
  if (!fs::exists(path)) THROW_USER_ERROR("image not found: ", path.string());
  if (fs::is_directory(path)) THROW_USER_ERROR("expected an image, got a folder: ", path.string());
  if (fs::file_size(path) == 0) THROW_USER_ERROR("empty image file: ", path.string());
  // The decoder allocates the size the header declares: bound it before decoding.
  if (const auto size = PeekImageSize(path))
    CheckImageLimits(size->first, size->second, path.string() + ": image header declares");
  const cv::Mat img = cv::imread(path.string(), cv::IMREAD_COLOR);
  if (img.empty()) THROW_USER_ERROR("cannot decode image (corrupt or unsupported): ", path.string());
  return img;
}

namespace {

// A bounded hand-over between two threads. Close() ends it: Pop() then drains what is left
// and returns false; Push() on a closed queue drops the item and returns false.
template <typename T>
class HandOver {
 public:
  explicit HandOver(size_t capacity) : capacity_(std::max<size_t>(capacity, 1)) {}
  bool Push(T item) {
    std::unique_lock<std::mutex> lock(mu_);
    space_.wait(lock, [&] { return closed_ || items_.size() < capacity_; });
    if (closed_) return false;
    items_.push_back(std::move(item));
    ready_.notify_one();
    return true;
  }
  bool Pop(T* item) {
    std::unique_lock<std::mutex> lock(mu_);
    ready_.wait(lock, [&] { return closed_ || !items_.empty(); });
    if (items_.empty()) return false;
    *item = std::move(items_.front());
    items_.pop_front();
    space_.notify_one();
    return true;
  }
  void Close() {
    std::lock_guard<std::mutex> lock(mu_);
    closed_ = true;
    ready_.notify_all();
    space_.notify_all();
  }

 private:
  const size_t capacity_;
  std::mutex mu_;
  std::condition_variable ready_, space_;
  std::deque<T> items_;
  bool closed_ = false;
};

Features ExtractNamed(Extractor& extractor, const ImageEntry& e, const cv::Mat& img) {
  try {
    return extractor.Extract(img);
  } catch (const Error& ex) {
    THROW_USER_ERROR(e.path.string(), ": ", ex.what());
  }
}

// Decode -> extract -> write with the decode and the write in their own threads. The first
// error (from any stage, in image order for decoding) is rethrown after every thread ended.
void ExtractOverlapped(const std::vector<ImageEntry>& images, Extractor& extractor,
                       FeatureFileWriter& writer, ProgressBar* bar, int queue) {
  struct Decoded {
    size_t index = 0;
    cv::Mat image;
    std::exception_ptr error;
  };
  struct Extracted {
    size_t index = 0;
    Features features;
  };
  HandOver<Decoded> decoded(queue);
  HandOver<Extracted> extracted(queue);
  std::exception_ptr write_error;
  std::thread decoder([&] {
    for (size_t i = 0; i < images.size(); ++i) {
      Decoded d{i, {}, nullptr};
      try {
        d.image = ReadImage(images[i].path);
      } catch (...) {
        d.error = std::current_exception();
      }
      const bool failed = d.error != nullptr;
      if (!decoded.Push(std::move(d)) || failed) break;
    }
    decoded.Close();
  });
  std::thread writer_thread([&] {
    Extracted x;
    try {
      while (extracted.Pop(&x)) {
        writer.Write(images[x.index].name, x.features);
        if (bar) bar->Tick();
      }
    } catch (...) {
      write_error = std::current_exception();
      extracted.Close();
    }
  });
  std::exception_ptr error;
  try {
    Decoded d;
    while (decoded.Pop(&d)) {
      if (d.error) std::rethrow_exception(d.error);
      Extracted x{d.index, ExtractNamed(extractor, images[d.index], d.image)};
      if (!extracted.Push(std::move(x))) break;  // the writer failed
    }
  } catch (...) {
    error = std::current_exception();
  }
  decoded.Close();
  extracted.Close();
  decoder.join();
  writer_thread.join();
  if (error) std::rethrow_exception(error);
  if (write_error) std::rethrow_exception(write_error);
}

}  // namespace

void ExtractToFile(const std::vector<ImageEntry>& images, Extractor& extractor,
                   const fs::path& output, const ExtractFileOptions& options) {
  THROW_CHECK(!images.empty());
  THROW_CHECK_GE(options.queue, 1, "queue");
  std::map<std::string, int> seen;
  for (const auto& e : images)
    if (seen[e.name]++) THROW_USER_ERROR("image name '", e.name, "' appears twice");
  WriteFileAtomically(output, [&](const fs::path& tmp) {
    FeatureFileWriter writer(tmp);
    std::unique_ptr<ProgressBar> bar;
    if (images.size() > 1 && options.progress)
      bar = std::make_unique<ProgressBar>("extract", images.size(), "img");
    if (options.overlap && images.size() > 1) {
      ExtractOverlapped(images, extractor, writer, bar.get(), options.queue);
    } else {
      for (const auto& e : images) {
        const cv::Mat img = ReadImage(e.path);
        writer.Write(e.name, ExtractNamed(extractor, e, img));
        if (bar) bar->Tick();
      }
    }
    if (bar) bar->Finish();
    writer.Close();
  });
}

std::vector<std::pair<std::string, std::string>> ReadPairs(const fs::path& path) {
  CheckFileExists(path, "pair list");
  std::ifstream in(path);
  if (!in) THROW_USER_ERROR("cannot open pair list ", path.string());
  std::vector<std::pair<std::string, std::string>> pairs;
  std::string line;
  int lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    line = Trim(line);
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ss(line);
    std::string a, b, extra;
    if (!(ss >> a >> b) || (ss >> extra))
      THROW_USER_ERROR(path.string(), ":", lineno, ": expected 'name0 name1', got '", line, "'");
    pairs.emplace_back(a, b);
  }
  if (pairs.empty()) THROW_USER_ERROR("pair list ", path.string(), " names no pair");
  return pairs;
}

int64_t MatchPairsToFile(const std::vector<std::pair<std::string, std::string>>& pairs,
                         const fs::path& features_h5, const MatcherOptions& options,
                         const fs::path& output) {
  options.Check();
  CheckFileExists(features_h5, "features file");
  int64_t total = 0;
  WriteFileAtomically(output, [&](const fs::path& tmp) {
    MatchFileWriter writer(tmp);
    std::map<std::string, Features> cache;  // images recur across pairs
    const auto get = [&](const std::string& name) -> const Features& {
      auto it = cache.find(name);
      if (it == cache.end()) it = cache.emplace(name, ReadFeatures(features_h5, name)).first;
      return it->second;
    };
    ProgressBar bar("match", pairs.size(), "pair");
    for (const auto& [a, b] : pairs) {
      const Matches m = MatchDescriptors(get(a).descriptors, get(b).descriptors, options);
      total += m.num_matches();
      writer.Write(a, b, m);
      bar.Tick();
    }
    bar.Finish();
    writer.Close();
  });
  return total;
}

cv::Mat DrawMatches(const cv::Mat& image0, const Features& f0, const cv::Mat& image1,
                    const Features& f1, const Matches& matches,
                    const std::vector<bool>& inliers) {
  const auto to_bgr = [](const cv::Mat& m) {
    cv::Mat out;
    if (m.channels() == 1) cv::cvtColor(m, out, cv::COLOR_GRAY2BGR);
    else out = m.clone();
    return out;
  };
  const cv::Mat a = to_bgr(image0), b = to_bgr(image1);
  cv::Mat canvas(std::max(a.rows, b.rows), a.cols + b.cols, CV_8UC3, cv::Scalar::all(0));
  a.copyTo(canvas(cv::Rect(0, 0, a.cols, a.rows)));
  b.copyTo(canvas(cv::Rect(a.cols, 0, b.cols, b.rows)));
  for (size_t i = 0; i < matches.matches0.size(); ++i) {
    const int j = matches.matches0[i];
    if (j < 0) continue;
    const cv::Point2f p(f0.keypoints.at<float>(int(i), 0), f0.keypoints.at<float>(int(i), 1));
    const cv::Point2f q(f1.keypoints.at<float>(j, 0) + a.cols, f1.keypoints.at<float>(j, 1));
    cv::Scalar color(255, 200, 0);
    if (!inliers.empty()) color = inliers[i] ? cv::Scalar(0, 220, 0) : cv::Scalar(0, 0, 255);
    cv::line(canvas, p, q, color, 1, cv::LINE_AA);
    cv::circle(canvas, p, 2, color, -1, cv::LINE_AA);
    cv::circle(canvas, q, 2, color, -1, cv::LINE_AA);
  }
  return canvas;
}

void WriteImageAtomically(const fs::path& path, const cv::Mat& image) {
  WriteFileAtomically(path, [&](const fs::path& tmp) {
    // imwrite picks the codec from the extension, so keep it on the temporary name.
    const fs::path with_ext = tmp.string() + path.extension().string();
    if (!cv::imwrite(with_ext.string(), image))
      THROW_USER_ERROR("cannot write image ", path.string());
    fs::rename(with_ext, tmp);
  });
}

}  // namespace traqpoint
