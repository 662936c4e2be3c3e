// Tests of overlap matrices, star-shaped sequences, pairs and the reusable JSON index on a
// generated plane scene with exact depth.
#include "traqpoint/data/sequences.h"

#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include "traqpoint/data/npy.h"
#include "traqpoint/data/readers.h"
#include "traqpoint/geometry/projection.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"

namespace traqpoint {
namespace {
namespace fs = std::filesystem;

// A fronto-parallel plane at z = 10 seen by `n` cameras translated along x by `step` m
// (footprint 16 m wide, so overlap(i, j) = 1 - step * |i - j| / 16).
fs::path WritePlaneScene(const fs::path& dir, int n, double step) {
  fs::remove_all(dir);
  fs::create_directories(dir / "images");
  fs::create_directories(dir / "depth");
  FrameList scene;
  scene.root = dir;
  const int w = 160, h = 120;
  const cv::Mat depth(h, w, CV_32F, cv::Scalar(10.f));
  for (int i = 0; i < n; ++i) {
    FrameRecord r;
    r.name = std::to_string(i);
    r.image = dir / "images" / (r.name + ".png");
    r.depth = dir / "depth" / (r.name + ".npy");
    cv::imwrite(r.image.string(), cv::Mat(h, w, CV_8UC3, cv::Scalar(i, i, i)));
    SaveDepthNpy(r.depth, depth);
    r.width = w;
    r.height = h;
    r.K << 100, 0, 79.5, 0, 100, 59.5, 0, 0, 1;
    r.cam_from_world(0, 3) = -step * i;  // centre at x = step * i
    scene.frames.push_back(r);
  }
  WriteFrameList(scene);
  return dir;
}

TEST(Sequences, StarShapedWithinOverlapRange) {
  const fs::path root = fs::temp_directory_path() / "traqpoint_seq_test";
  WritePlaneScene(root / "scene_a", 10, 2.0);
  DatasetOptions ds;
  ds.root = root;
  SequenceOptions opt;
  opt.overlap_width = 160;
  const TrainingIndex index = BuildTrainingIndex(ds, opt);
  ASSERT_EQ(index.scenes.size(), 1u);
  ASSERT_FALSE(index.sequences.empty());
  const FrameList& scene = index.scenes[0];
  for (const auto& s : index.sequences) {
    ASSERT_EQ(s.frames.size(), 5u);
    for (size_t k = 1; k < s.frames.size(); ++k) {
      const double o = s.overlaps[k - 1];
      EXPECT_GE(o, 0.1);
      EXPECT_LE(o, 0.7);
      const double expected = 1.0 - 2.0 * std::abs(s.frames[k] - s.frames[0]) / 16.0;
      EXPECT_NEAR(o, expected, 0.04);
    }
    EXPECT_NE(s.bin, "unknown");
  }
  // Every frame has 5 partners at distance 3..7 except none: all 10 references qualify.
  EXPECT_EQ(index.sequences.size(), 10u);
  for (const auto& p : index.pairs) {
    EXPECT_GE(p.overlap, 0.1);
    EXPECT_LE(p.overlap, 0.7);
  }
  EXPECT_EQ(scene.frames.size(), 10u);
  // Bins follow the mean overlap.
  size_t binned = index.SequencesInBin("low").size() + index.SequencesInBin("medium").size() +
                  index.SequencesInBin("high").size();
  EXPECT_EQ(binned, index.sequences.size());
}

TEST(Sequences, TooFewPartnersGivesNoSequence) {
  const fs::path root = fs::temp_directory_path() / "traqpoint_seq_test_few";
  WritePlaneScene(root, 5, 2.0);  // at most 2 partners in range per reference
  DatasetOptions ds;
  ds.root = root;
  const TrainingIndex index = BuildTrainingIndex(ds, SequenceOptions{});
  EXPECT_TRUE(index.sequences.empty());
  EXPECT_FALSE(index.pairs.empty());
  SequenceOptions three;
  three.seq_len = 3;
  EXPECT_FALSE(BuildTrainingIndex(ds, three).sequences.empty());
}

TEST(Sequences, IndexIsWrittenAndReused) {
  const fs::path root = fs::temp_directory_path() / "traqpoint_seq_test_reuse";
  WritePlaneScene(root / "s", 10, 2.0);
  const fs::path file = root / "index.json";
  fs::remove(file);
  DatasetOptions ds;
  ds.root = root;
  SequenceOptions opt;
  bool reused = true;
  const TrainingIndex a = LoadOrBuildTrainingIndex(file, ds, opt, false, &reused);
  EXPECT_FALSE(reused);
  ASSERT_TRUE(fs::exists(file));
  const TrainingIndex b = LoadOrBuildTrainingIndex(file, ds, opt, false, &reused);
  EXPECT_TRUE(reused);
  ASSERT_EQ(a.sequences.size(), b.sequences.size());
  for (size_t i = 0; i < a.sequences.size(); ++i) EXPECT_EQ(a.sequences[i].frames, b.sequences[i].frames);
  EXPECT_EQ(b.scenes[0].frames[3].cam_from_world, a.scenes[0].frames[3].cam_from_world);
  EXPECT_EQ(b.scenes[0].frames[3].depth, a.scenes[0].frames[3].depth);
  opt.seq_len = 3;
  LoadOrBuildTrainingIndex(file, ds, opt, false, &reused);
  EXPECT_FALSE(reused);  // other options: rebuilt
  WriteTextAtomically(root / "bad.json", "{\"format\": \"traqpoint-index\"}");
  EXPECT_THROW(ReadTrainingIndex(root / "bad.json"), Error);
}

TEST(Sequences, DepthlessDatasetUsesConsecutiveFrames) {
  FrameList s;
  s.root = "/nonexistent";
  for (int i = 0; i < 8; ++i) {
    FrameRecord r;
    r.name = std::to_string(i);
    r.image = "x.png";
    s.frames.push_back(r);
  }
  SequenceOptions opt;
  opt.frame_gap = 2;
  const std::vector<std::vector<double>> unknown(8, std::vector<double>(8, -1.0));
  const TrainingIndex index = BuildTrainingIndex({s}, {unknown}, opt);
  ASSERT_EQ(index.sequences.size(), 0u);  // span 8 > 7
  opt.seq_len = 3;
  const TrainingIndex i3 = BuildTrainingIndex({s}, {unknown}, opt);
  ASSERT_EQ(i3.sequences.size(), 4u);
  EXPECT_EQ(i3.sequences[1].frames, (std::vector<int>{1, 3, 5}));
  EXPECT_EQ(i3.sequences[1].bin, "unknown");
}

TEST(Sequences, MegaDepthUsesPairInfoOverlaps) {
  const fs::path root = fs::temp_directory_path() / "traqpoint_seq_test_md";
  fs::remove_all(root);
  fs::create_directories(root / "scene_info");
  std::vector<std::string> names;
  std::vector<double> Ks, poses;
  for (int i = 0; i < 5; ++i) {
    names.push_back("img/" + std::to_string(i) + ".jpg");
    for (double v : {500., 0., 320., 0., 500., 240., 0., 0., 1.}) Ks.push_back(v);
    for (int k = 0; k < 16; ++k) poses.push_back(k % 5 == 0 ? 1.0 : 0.0);
  }
  std::map<std::string, NpyArray> npz;
  npz["image_paths"] = NpyArray::FromStrings(names);
  npz["depth_paths"] = NpyArray::FromStrings(std::vector<std::string>(5, ""));
  npz["intrinsics"] = NpyArray::FromDoubles(Ks, {5, 3, 3});
  npz["poses"] = NpyArray::FromDoubles(poses, {5, 4, 4});
  // Reference 0 overlaps 1..4 by 0.2..0.5; 1-2 by 0.9 (out of range).
  npz["pair_infos"] = NpyArray::FromDoubles(
      {0, 1, 0.2, 0, 2, 0.3, 0, 3, 0.4, 0, 4, 0.5, 1, 2, 0.9}, {5, 3});
  WriteNpz(root / "scene_info" / "0001.npz", npz);
  DatasetOptions ds;
  ds.type = "megadepth";
  ds.root = root;
  const TrainingIndex index = BuildTrainingIndex(ds, SequenceOptions{});
  ASSERT_EQ(index.sequences.size(), 1u);
  EXPECT_EQ(index.sequences[0].frames, (std::vector<int>{0, 1, 2, 3, 4}));
  EXPECT_EQ(index.sequences[0].bin, "medium");  // mean 0.35
  EXPECT_EQ(index.pairs.size(), 4u);            // 1-2 (0.9) is out of range
}

TEST(Sequences, ScanNetSceneFolders) {
  const fs::path root = fs::temp_directory_path() / "traqpoint_seq_test_scannet";
  fs::remove_all(root);
  const fs::path scene = root / "scene0000_00";
  for (const char* sub : {"color", "depth", "pose", "intrinsic"}) fs::create_directories(scene / sub);
  WriteTextAtomically(scene / "intrinsic" / "intrinsic_color.txt",
                      "100 0 31.5 0\n0 100 23.5 0\n0 0 1 0\n0 0 0 1\n");
  for (int i = 0; i < 3; ++i) {
    const std::string id = std::to_string(i * 10);
    cv::imwrite((scene / "color" / (id + ".jpg")).string(), cv::Mat(48, 64, CV_8UC3, cv::Scalar(9)));
    cv::imwrite((scene / "depth" / (id + ".png")).string(), cv::Mat(24, 32, CV_16U, cv::Scalar(2000)));
    WriteTextAtomically(scene / "pose" / (id + ".txt"),
                        i == 2 ? "-inf -inf -inf -inf\n-inf -inf -inf -inf\n-inf -inf -inf -inf\n"
                                 "-inf -inf -inf -inf\n"
                               : "1 0 0 " + std::to_string(0.1 * i) + "\n0 1 0 0\n0 0 1 0\n0 0 0 1\n");
  }
  DatasetOptions ds;
  ds.type = "scannet";
  ds.root = root;
  const auto scenes = LoadDatasetScenes(ds);
  ASSERT_EQ(scenes.size(), 1u);
  ASSERT_EQ(scenes[0].frames.size(), 2u);  // the -inf pose is skipped
  EXPECT_EQ(scenes[0].frames[1].width, 64);
  EXPECT_NEAR(scenes[0].frames[1].cam_from_world(0, 3), -0.1, 1e-12);
  // Depth at another resolution than the image still gives an overlap.
  const auto ov = SceneOverlaps(scenes[0], SequenceOptions{});
  EXPECT_GT(ov[0][1], 0.8);
}

TEST(Sequences, OptionsAreChecked) {
  SequenceOptions o;
  o.seq_len = 1;
  EXPECT_THROW(o.Check(), Error);
  DatasetOptions d;
  d.type = "nope";
  d.root = "/";
  EXPECT_THROW(d.Check(), Error);
}

}  // namespace
}  // namespace traqpoint

namespace traqpoint {
namespace {

// A scene root given relative to the working directory (`make-scenes --out out/scenes`)
// is written with paths relative to the scene folder, which read back to the same files.
TEST(FrameList, RelativeRootWritesResolvablePaths) {
  namespace fs = std::filesystem;
  const fs::path base = fs::temp_directory_path() / "traqpoint_framelist_relative";
  fs::remove_all(base);
  fs::create_directories(base / "scene" / "images");
  const fs::path cwd = fs::current_path();
  fs::current_path(base);
  FrameList scene;
  scene.root = "scene";
  FrameRecord r;
  r.name = "000000";
  r.image = fs::path("scene") / "images" / "000000.png";
  r.width = 4;
  r.height = 3;
  cv::imwrite(r.image.string(), cv::Mat(3, 4, CV_8UC3, cv::Scalar(1, 2, 3)));
  scene.frames.push_back(r);
  WriteFrameList(scene);
  const std::string json = ReadFile(fs::path("scene") / kFramesJson);
  fs::current_path(cwd);
  EXPECT_NE(json.find("\"images/000000.png\""), std::string::npos) << json;
  const FrameList back = ReadFrameList(base / "scene");
  ASSERT_EQ(back.frames.size(), 1u);
  EXPECT_TRUE(fs::exists(back.frames[0].image)) << back.frames[0].image;
  fs::remove_all(base);
}

}  // namespace
}  // namespace traqpoint
