// End-to-end tests of `traqpoint make-scenes` and `traqpoint make-homographies`.
#include <gtest/gtest.h>
#include <filesystem>
#include <cstdlib>
#include <cstdio>
#include <sys/wait.h>

#include "cli_runner.h"
#include "traqpoint/data/frames.h"
#include "traqpoint/util/files.h"
#include "traqpoint/util/json.h"

namespace traqpoint {
namespace {
using testing::FreshTempDir;
using testing::RunCli;
namespace fs = std::filesystem;

TEST(MakeScenes, WritesReadableDeterministicScenes) {
  const auto dir = FreshTempDir("make_scenes");
  const std::string common = " --scenes 2 --frames 3 --seed 5 --width 64 --height 48 --quiet";
  auto r = RunCli("make-scenes --out " + (dir / "a").string() + common + " --threads 1");
  ASSERT_EQ(r.code, 0) << r.output;
  r = RunCli("make-scenes --out " + (dir / "b").string() + common + " --threads 2");
  ASSERT_EQ(r.code, 0) << r.output;
  const auto scenes = FindSceneDirs(dir / "a");
  ASSERT_EQ(scenes.size(), 2u);
  const FrameList list = ReadFrameList(scenes[1]);
  ASSERT_EQ(list.frames.size(), 3u);
  EXPECT_EQ(LoadDepthMap(list.frames[2].depth).cols, 64);
  const Json manifest = ReadJsonFile(dir / "a" / "manifest.json");
  EXPECT_FALSE(manifest["photos"].empty());
  EXPECT_FALSE(manifest["photos"][0]["license"].get<std::string>().empty());
  for (const char* f : {"manifest.json", "scene_0001/frames.json", "scene_0001/images/000002.png",
                        "scene_0000/depth/000001.npy"}) {
    EXPECT_EQ(ReadFile(dir / "a" / f), ReadFile(dir / "b" / f)) << f;
  }
}

// SIGTERM in the middle: the scenes finished before it are complete, the one being rendered
// is gone (it was built under a temporary name), and nothing else is left.
TEST(MakeScenes, SigtermLeavesOnlyCompleteScenesAndNoTemporary) {
  const auto dir = FreshTempDir("make_scenes_sigterm");
  const std::string cmd = "timeout -s TERM 4 " + std::string(TRAQPOINT_BIN) +
                          " make-scenes --out " + (dir / "s").string() +
                          " --scenes 200 --frames 10 --width 160 --height 120 --threads 1"
                          " --quiet > /dev/null 2>&1";
  const int status = std::system(cmd.c_str());
  ASSERT_TRUE(WIFEXITED(status));
  ASSERT_EQ(WEXITSTATUS(status), 124) << "make-scenes finished before the signal";
  std::string debris;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.path().string().find(".tmp.") != std::string::npos) debris += e.path().string() + " ";
  EXPECT_TRUE(debris.empty()) << debris;
  EXPECT_FALSE(fs::exists(dir / "s" / "manifest.json"));  // written last
  int complete = 0;
  for (const auto& e : fs::directory_iterator(dir / "s")) {
    ASSERT_TRUE(e.is_directory()) << e.path();
    const FrameList list = ReadFrameList(e.path());  // every scene left reads back whole
    EXPECT_EQ(list.frames.size(), 10u) << e.path();
    for (const auto& f : list.frames) EXPECT_TRUE(fs::exists(f.image)) << f.image;
    ++complete;
  }
  std::printf("%d complete scenes before the signal\n", complete);
}

TEST(MakeScenes, BadFlagsNameTheFlag) {
  auto r = RunCli("make-scenes --out /tmp/x --scenes 0");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("--scenes"), std::string::npos) << r.output;
  r = RunCli("make-scenes --out /tmp/x --trajectories spiral");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("spiral"), std::string::npos) << r.output;
}

TEST(MakeHomographies, WritesHpatchesLayout) {
  const auto dir = FreshTempDir("make_homographies");
  auto r = RunCli("make-homographies --out " + dir.string() +
                  " --sequences 2 --seed 1 --width 64 --height 48 --quiet");
  ASSERT_EQ(r.code, 0) << r.output;
  for (const char* seq : {"v_synth_0000", "i_synth_0001"}) {
    for (int k = 1; k <= 6; ++k) {
      EXPECT_TRUE(std::filesystem::exists(dir / seq / (std::to_string(k) + ".png")));
      if (k > 1) {
        EXPECT_TRUE(std::filesystem::exists(dir / seq / ("H_1_" + std::to_string(k))));
      }
    }
  }
  EXPECT_TRUE(std::filesystem::exists(dir / "manifest.json"));
}

}  // namespace
}  // namespace traqpoint
