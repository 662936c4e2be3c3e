// Tests of the training loader: resize rules with K/depth, augmentation, deterministic
// order and prefetching.
#include "traqpoint/data/loader.h"

#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <random>

#include "traqpoint/geometry/pose.h"
#include "traqpoint/util/check.h"

namespace traqpoint {
namespace {
namespace fs = std::filesystem;

TrainingIndex MakeIndex(const fs::path& dir, int n) {
  fs::remove_all(dir);
  fs::create_directories(dir);
  FrameList scene;
  scene.root = dir;
  scene.name = "s";
  std::mt19937 rng(1);
  for (int i = 0; i < n; ++i) {
    FrameRecord r;
    r.name = std::to_string(i);
    r.image = dir / (r.name + ".png");
    r.depth = dir / (r.name + ".npy");
    cv::Mat img(96, 128, CV_8UC3);
    cv::randu(img, 0, 255);
    cv::imwrite(r.image.string(), img);
    cv::Mat depth(96, 128, CV_32F, cv::Scalar(2.f + i));
    depth(cv::Rect(0, 0, 64, 96)).setTo(0);  // left half invalid
    SaveDepthNpy(r.depth, depth);
    r.width = 128;
    r.height = 96;
    r.K << 100, 0, 63.5, 0, 100, 47.5, 0, 0, 1;
    r.cam_from_world(0, 3) = i;
    scene.frames.push_back(r);
  }
  TrainingIndex index;
  index.scenes.push_back(scene);
  for (int i = 0; i + 2 < n; ++i) {
    index.sequences.push_back({0, {i, i + 1, i + 2}, {0.5, 0.4}, i % 2 ? "high" : "low"});
    index.pairs.push_back({0, i, i + 1, 0.5});
  }
  return index;
}

bool SameBatch(const Batch& a, const Batch& b) {
  if (a.samples.size() != b.samples.size()) return false;
  for (size_t i = 0; i < a.samples.size(); ++i) {
    if (a.samples[i].index != b.samples[i].index) return false;
    for (size_t k = 0; k < a.samples[i].frames.size(); ++k)
      if (cv::norm(a.samples[i].frames[k].rgb, b.samples[i].frames[k].rgb, cv::NORM_INF) != 0)
        return false;
  }
  return true;
}

TEST(Resize, SizesFollowTheRules) {
  ResizeOptions o;
  EXPECT_EQ(ResizedSize(640, 480, o), cv::Size(640, 480));
  EXPECT_EQ(ResizedSize(1241, 376, o), cv::Size(640, 192));
  o.size = 0;
  EXPECT_EQ(ResizedSize(1241, 376, o), cv::Size(1248, 384));
  o.mode = ResizeOptions::Mode::kSquare;
  o.size = 480;
  EXPECT_EQ(ResizedSize(1241, 376, o), cv::Size(480, 480));
}

TEST(Resize, KAndDepthFollowTheImage) {
  FrameData f;
  f.rgb = cv::Mat(96, 128, CV_8UC3, cv::Scalar(0));
  f.depth = cv::Mat(96, 128, CV_32F, cv::Scalar(4.f));
  f.depth(cv::Rect(0, 0, 64, 96)).setTo(0);
  f.K << 100, 0, 63.5, 0, 100, 47.5, 0, 0, 1;
  const Eigen::Vector3d p(0.3, -0.1, 2);
  const Camera before = Camera::FromK(f.K, 128, 96);
  const Eigen::Vector2d u = before.Project(p);
  ResizeOptions o;
  o.size = 64;
  o.multiple = 16;
  o.depth_bilinear = true;
  ResizeFrame(&f, o);
  ASSERT_EQ(f.rgb.size(), cv::Size(64, 48));
  ASSERT_EQ(f.depth.size(), cv::Size(64, 48));
  const Eigen::Vector2d v = Camera::FromK(f.K, 64, 48).Project(p);
  EXPECT_NEAR(v.x(), (u.x() + 0.5) * 0.5 - 0.5, 1e-9);
  // Validity-weighted bilinear: no depth between 0 and 4 at the hole border.
  for (int y = 0; y < 48; ++y)
    for (int x = 0; x < 64; ++x) {
      const float d = f.depth.at<float>(y, x);
      EXPECT_TRUE(d == 0.f || std::abs(d - 4.f) < 1e-5) << d;
    }
  EXPECT_EQ(f.depth.at<float>(10, 50), 4.f);
  EXPECT_EQ(f.depth.at<float>(10, 10), 0.f);
}

TEST(Augment, SeededAndEffective) {
  cv::Mat img(32, 32, CV_8UC3);
  cv::randu(img, 0, 255);
  cv::Mat a = img.clone(), b = img.clone(), c = img.clone();
  AugmentOptions o;
  AugmentImage(&a, o, 7);
  AugmentImage(&b, o, 7);
  AugmentImage(&c, o, 8);
  EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0);
  EXPECT_GT(cv::norm(a, img, cv::NORM_L1), 0);
  EXPECT_GT(cv::norm(a, c, cv::NORM_L1), 0);
  o.enabled = false;
  cv::Mat d = img.clone();
  AugmentImage(&d, o, 7);
  EXPECT_EQ(cv::norm(d, img, cv::NORM_INF), 0);
}

TEST(Loader, DeterministicOrderPrefetchAndSeek) {
  const TrainingIndex index = MakeIndex(fs::temp_directory_path() / "traqpoint_loader_test", 9);
  LoaderOptions o;
  o.batch_size = 2;
  o.resize.size = 64;
  o.resize.multiple = 16;
  o.seed = 3;
  o.num_workers = 2;
  DataLoader loader(index, o);
  EXPECT_EQ(loader.NumSamples(), 7);
  EXPECT_EQ(loader.StepsPerEpoch(), 3);
  const Batch b0 = loader.At(4);
  ASSERT_EQ(b0.samples.size(), 2u);
  ASSERT_EQ(b0.samples[0].frames.size(), 3u);
  EXPECT_EQ(b0.epoch, 1);
  EXPECT_EQ(b0.samples[0].frames[0].rgb.size(), cv::Size(64, 48));
  EXPECT_EQ(b0.samples[0].frames[0].depth.size(), cv::Size(64, 48));
  // Same step -> same data; a second loader (a resumed run) agrees.
  DataLoader again(index, o);
  EXPECT_TRUE(SameBatch(b0, again.At(4)));
  // Prefetched sequential access equals At(step).
  for (int s = 0; s < 5; ++s) EXPECT_TRUE(SameBatch(loader.Next(), loader.At(s))) << s;
  loader.Seek(2);
  EXPECT_TRUE(SameBatch(loader.Next(), loader.At(2)));
  // Each epoch visits every sample at most once per batch slot (a permutation).
  std::vector<int64_t> seen;
  for (int s = 0; s < 3; ++s)
    for (const auto& smp : loader.At(s).samples) seen.push_back(smp.index);
  std::sort(seen.begin(), seen.end());
  EXPECT_EQ(std::unique(seen.begin(), seen.end()), seen.end());
  // Another seed gives another order.
  o.seed = 4;
  DataLoader other(index, o);
  bool differs = false;
  for (int s = 0; s < 3; ++s) differs |= !SameBatch(other.At(s), loader.At(s));
  EXPECT_TRUE(differs);
}

TEST(Loader, PairsBinsAndErrors) {
  const fs::path dir = fs::temp_directory_path() / "traqpoint_loader_test2";
  TrainingIndex index = MakeIndex(dir, 5);
  LoaderOptions o;
  o.kind = LoaderOptions::Kind::kPairs;
  o.num_workers = 0;
  o.batch_size = 1;
  DataLoader pairs(index, o);
  EXPECT_EQ(pairs.Next().samples[0].frames.size(), 2u);
  o.kind = LoaderOptions::Kind::kSequences;
  o.bins = {"high"};
  EXPECT_EQ(DataLoader(index, o).NumSamples(), 1);
  o.bins = {"medium"};
  EXPECT_THROW(DataLoader(index, o), Error);
  // A missing depth file surfaces as an error naming it, also through the prefetch thread.
  fs::remove(dir / "1.npy");
  o.bins = {};
  o.num_workers = 1;
  o.shuffle = false;
  DataLoader broken(index, o);
  try {
    broken.Next();
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("1.npy"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace traqpoint
