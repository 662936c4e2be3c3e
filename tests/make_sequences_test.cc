// End-to-end test of `traqpoint make-sequences` on a small generated plane scene, and of the
// clear errors of `make-sequences` / `check-geometry` on bad input.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include "cli_runner.h"
#include "traqpoint/data/frames.h"
#include "traqpoint/data/sequences.h"

namespace {

using traqpoint::testing::FreshTempDir;
using traqpoint::testing::RunCli;
namespace fs = std::filesystem;

// Ten cameras along x above a plane at z = 10 (overlap(i, j) = 1 - |i - j| / 8).
void WriteScene(const fs::path& dir) {
  fs::create_directories(dir);
  traqpoint::FrameList scene;
  scene.root = dir;
  const cv::Mat depth(120, 160, CV_32F, cv::Scalar(10.f));
  for (int i = 0; i < 10; ++i) {
    traqpoint::FrameRecord r;
    r.name = std::to_string(i);
    r.image = dir / (r.name + ".png");
    r.depth = dir / (r.name + ".npy");
    cv::imwrite(r.image.string(), cv::Mat(120, 160, CV_8UC3, cv::Scalar(i, 0, 0)));
    traqpoint::SaveDepthNpy(r.depth, depth);
    r.width = 160;
    r.height = 120;
    r.K << 100, 0, 79.5, 0, 100, 59.5, 0, 0, 1;
    r.cam_from_world(0, 3) = -2.0 * i;
    scene.frames.push_back(r);
  }
  traqpoint::WriteFrameList(scene);
}

TEST(MakeSequences, BuildsAndReusesTheIndex) {
  const fs::path dir = FreshTempDir("make_sequences");
  WriteScene(dir / "scenes" / "a");
  const std::string args = "make-sequences --dataset-type scenes --root " +
                           (dir / "scenes").string() + " --out " + (dir / "index.json").string();
  auto r = RunCli(args);
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("wrote"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("10 sequences"), std::string::npos) << r.output;
  const auto index = traqpoint::ReadTrainingIndex(dir / "index.json");
  ASSERT_EQ(index.sequences.size(), 10u);
  for (const auto& s : index.sequences)
    for (double o : s.overlaps) {
      EXPECT_GE(o, 0.1);
      EXPECT_LE(o, 0.7);
    }
  r = RunCli(args);
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("reused"), std::string::npos) << r.output;
}

TEST(MakeSequences, BadInputGivesClearErrors) {
  const fs::path dir = FreshTempDir("make_sequences_bad");
  auto r = RunCli("make-sequences --dataset-type nope --root " + dir.string() + " --out x.json");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("nope"), std::string::npos) << r.output;
  r = RunCli("make-sequences --root " + (dir / "missing").string() + " --out x.json");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("missing"), std::string::npos) << r.output;
  r = RunCli("check-geometry --rgbd-dir " + (dir / "nothere").string());
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("nothere"), std::string::npos) << r.output;
}

}  // namespace
