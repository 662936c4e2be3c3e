// ExtractToFile over a folder: the overlapped pipeline (decode and HDF5 writing in their own
// threads) writes the same features as the serial loop, and a bad image or a failing
// extractor in the middle of a folder leaves no output in either mode.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <fstream>
#include <random>

#include "traqpoint/features/h5io.h"
#include "traqpoint/features/pipeline.h"
#include "traqpoint/util/check.h"

namespace traqpoint {
namespace {
namespace fs = std::filesystem;

fs::path FreshDir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("traqpoint_pipeline_test_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

// Random blobs: ORB finds a few hundred corners on each.
void WriteImages(const fs::path& dir, int n) {
  fs::create_directories(dir);
  std::mt19937 gen(7);
  for (int i = 0; i < n; ++i) {
    cv::Mat img(96, 128, CV_8UC3, cv::Scalar::all(40));
    for (int k = 0; k < 30; ++k) {
      const cv::Point c(int(gen() % 128), int(gen() % 96));
      cv::circle(img, c, 3 + int(gen() % 8), cv::Scalar::all(double(gen() % 256)), -1);
    }
    char name[32];
    std::snprintf(name, sizeof(name), "img_%02d.png", i);
    ASSERT_TRUE(cv::imwrite((dir / name).string(), img));
  }
}

std::unique_ptr<Extractor> Orb() {
  ExtractorOptions o;
  o.model = "orb";
  o.max_keypoints = 500;
  return CreateExtractor(o);
}

// Fails on the image whose width is odd (the test makes one such image).
class PickyExtractor : public Extractor {
 public:
  Features Extract(const cv::Mat& image) override {
    if (image.cols % 2) THROW_USER_ERROR("odd width");
    return inner_->Extract(image);
  }
  std::string name() const override { return "picky"; }
  std::string default_matcher() const override { return "mnn"; }

 private:
  std::unique_ptr<Extractor> inner_ = Orb();
};

bool NoTemporaryLeft(const fs::path& dir) {
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().filename().string().find(".tmp.") != std::string::npos) return false;
  return true;
}

TEST(ReadImage, HeaderSizesArePeekedAndAbsurdOnesRefusedBeforeDecoding) {
  const fs::path dir = FreshDir("peek");
  const cv::Mat img(37, 53, CV_8UC3, cv::Scalar(10, 20, 30));
  ASSERT_TRUE(cv::imwrite((dir / "a.png").string(), img));
  ASSERT_TRUE(cv::imwrite((dir / "a.jpg").string(), img));
  ASSERT_TRUE(cv::imwrite((dir / "a.bmp").string(), img));
  EXPECT_EQ(PeekImageSize(dir / "a.png"), std::make_pair(int64_t(53), int64_t(37)));
  EXPECT_EQ(PeekImageSize(dir / "a.jpg"), std::make_pair(int64_t(53), int64_t(37)));
  EXPECT_EQ(PeekImageSize(dir / "a.bmp"), std::nullopt);  // left to OpenCV's own bound
  EXPECT_EQ(ReadImage(dir / "a.jpg").size(), img.size());

  // Headers that declare 60000 x 50000 (3 G pixels), followed by nothing a decoder could use:
  // without the check the decoder would first allocate for them.
  auto write = [&](const std::string& name, const std::string& bytes) {
    std::ofstream(dir / name, std::ios::binary) << bytes;
    return dir / name;
  };
  static const char kPng[] =
      "\x89PNG\r\n\x1a\n\0\0\0\x0dIHDR\0\0\xea\x60\0\0\xc3\x50\x08\x02\0\0\0";
  static const char kJpg[] = "\xff\xd8\xff\xe0\0\x04JF\xff\xc0\0\x11\x08\xc3\x50\xea\x60\x03";
  const std::string png(kPng, sizeof(kPng) - 1), jpg(kJpg, sizeof(kJpg) - 1);
  ASSERT_EQ(png.size(), 29u);
  ASSERT_EQ(jpg.size(), 18u);
  for (const auto& p : {write("huge.png", png), write("huge.jpg", jpg)}) {
    EXPECT_EQ(PeekImageSize(p), std::make_pair(int64_t(60000), int64_t(50000)));
    try {
      ReadImage(p);
      FAIL() << p;
    } catch (const Error& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find(p.string() + ": image header declares: 60000x50000"), std::string::npos)
          << m;
      EXPECT_NE(m.find("TRAQPOINT_MAX_IMAGE_SIDE"), std::string::npos) << m;
    }
  }
  // Truncated or foreign headers are left to the decoder, which names the file.
  EXPECT_EQ(PeekImageSize(write("short.png", png.substr(0, 20))), std::nullopt);
  EXPECT_EQ(PeekImageSize(write("text.jpg", "not an image")), std::nullopt);
  EXPECT_THROW(ReadImage(dir / "text.jpg"), Error);
}

TEST(ExtractToFile, OverlappedWritesTheSameFeaturesAsSerial) {
  const fs::path dir = FreshDir("same");
  WriteImages(dir / "images", 9);
  const auto images = CollectImages(dir / "images");
  ASSERT_EQ(images.size(), 9u);
  auto orb = Orb();
  ExtractFileOptions serial, overlapped;
  serial.overlap = false;
  overlapped.queue = 1;  // the tightest hand-over
  ExtractToFile(images, *orb, dir / "serial.h5", serial);
  ExtractToFile(images, *orb, dir / "overlapped.h5", overlapped);
  for (const auto& e : images) {
    const Features a = ReadFeatures(dir / "serial.h5", e.name);
    const Features b = ReadFeatures(dir / "overlapped.h5", e.name);
    ASSERT_GT(a.size(), 0) << e.name;
    ASSERT_EQ(a.size(), b.size()) << e.name;
    EXPECT_EQ(cv::norm(a.keypoints, b.keypoints, cv::NORM_INF), 0) << e.name;
    EXPECT_EQ(cv::norm(a.descriptors, b.descriptors, cv::NORM_INF), 0) << e.name;
  }
}

TEST(ExtractToFile, ACorruptImageInTheMiddleLeavesNoOutputInEitherMode) {
  const fs::path dir = FreshDir("corrupt");
  WriteImages(dir / "images", 6);
  std::ofstream(dir / "images" / "img_03.png", std::ios::trunc) << "not a png";
  const auto images = CollectImages(dir / "images");
  auto orb = Orb();
  for (const bool overlap : {false, true}) {
    ExtractFileOptions o;
    o.overlap = overlap;
    try {
      ExtractToFile(images, *orb, dir / "out.h5", o);
      FAIL() << "no error, overlap " << overlap;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("img_03.png"), std::string::npos) << e.what();
    }
    EXPECT_FALSE(fs::exists(dir / "out.h5")) << overlap;
    EXPECT_TRUE(NoTemporaryLeft(dir)) << overlap;
  }
}

TEST(ExtractToFile, AnExtractorErrorNamesTheImageAndLeavesNoOutput) {
  const fs::path dir = FreshDir("extractor");
  WriteImages(dir / "images", 5);
  cv::imwrite((dir / "images" / "img_02.png").string(), cv::Mat(96, 127, CV_8UC3, cv::Scalar::all(9)));
  const auto images = CollectImages(dir / "images");
  PickyExtractor picky;
  for (const bool overlap : {false, true}) {
    ExtractFileOptions o;
    o.overlap = overlap;
    try {
      ExtractToFile(images, picky, dir / "out.h5", o);
      FAIL() << "no error, overlap " << overlap;
    } catch (const Error& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find("img_02.png"), std::string::npos) << msg;
      EXPECT_NE(msg.find("odd width"), std::string::npos) << msg;
    }
    EXPECT_FALSE(fs::exists(dir / "out.h5")) << overlap;
    EXPECT_TRUE(NoTemporaryLeft(dir)) << overlap;
  }
}

}  // namespace
}  // namespace traqpoint
