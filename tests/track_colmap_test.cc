// End-to-end tests of `traqpoint track` and `traqpoint colmap` on a generated scene (12 frames
// at 480x360 on an orbit, with poses and intrinsics): the tracks file, PNGs and video, AKTL equal to
// `eval vo`'s on the same frames, and a COLMAP reconstruction of the scene.
#include <gtest/gtest.h>

#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <regex>

#include "cli_runner.h"
#include "traqpoint/features/h5io.h"
#include "traqpoint/util/json.h"

namespace traqpoint {
namespace {
using testing::FreshTempDir;
using testing::RunCli;
namespace fs = std::filesystem;

const fs::path& Scene() {
  static const fs::path dir = [] {
    const auto d = FreshTempDir("track_colmap");
    auto r = RunCli("make-scenes --out " + (d / "scenes").string() +
                    " --scenes 1 --frames 12 --width 480 --height 360 --seed 5"
                    " --trajectories orbit --quiet");
    EXPECT_EQ(r.code, 0) << r.output;
    return d / "scenes" / "scene_0000";
  }();
  return dir;
}

double ParseAktl(const std::string& output) {
  std::smatch m;
  const std::regex re(R"(AKTL ([0-9.]+))");
  if (!std::regex_search(output, m, re)) return -1;
  return std::stod(m[1]);
}

TEST(Track, FolderOfFramesWritesTracksStripHistogramAndVideo) {
  const fs::path out = Scene().parent_path().parent_path() / "track_auto";
  const auto r = RunCli("track " + (Scene() / "images").string() + " --output " +
                        (out / "tracks.h5").string() + " --video " + (out / "tracks.avi").string() +
                        " --max-keypoints 512 --threads 2");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("track length histogram"), std::string::npos) << r.output;
  const double aktl = ParseAktl(r.output);
  EXPECT_GT(aktl, 1.5) << r.output;  // tracks survive more than one frame on average
  for (const char* f : {"tracks.h5", "tracks.png", "tracks_lengths.png", "tracks.avi"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
  for (const auto& e : fs::directory_iterator(out))
    EXPECT_EQ(e.path().string().find(".tmp."), std::string::npos) << e.path();
  const TrackSet t = ReadTracksFile(out / "tracks.h5");
  ASSERT_EQ(t.frame_names.size(), 12u);
  EXPECT_EQ(t.frame_names[0], "000000.png");
  EXPECT_NEAR(t.aktl, aktl, 1e-4);
  ASSERT_GT(t.num_tracks(), 100);
  EXPECT_EQ(t.descriptors.rows, t.num_tracks());
  for (int i = 0; i < t.descriptors.rows; ++i)  // the extractor's unit-norm descriptors
    EXPECT_NEAR(cv::norm(t.descriptors.row(i)), 1.0, 1e-4);
  // Observations of a track are in increasing frame order; keypoints lie in the image.
  int longest = 0;
  for (int i = 0; i < t.num_tracks(); ++i) {
    longest = std::max<int>(longest, int(t.offsets[i + 1] - t.offsets[i]));
    for (int64_t k = t.offsets[i] + 1; k < t.offsets[i + 1]; ++k)
      EXPECT_GT(t.frames[k], t.frames[k - 1]);
  }
  EXPECT_GE(longest, 4);
  for (int k = 0; k < t.keypoints.rows; ++k) {
    EXPECT_GE(t.keypoints.at<float>(k, 0), -0.5f);
    EXPECT_LE(t.keypoints.at<float>(k, 0), 479.5f);
  }
  const cv::Mat strip = cv::imread((out / "tracks.png").string());
  EXPECT_EQ(strip.cols, 480);
  EXPECT_EQ(strip.rows, 4 * 360);  // four frames stacked
  cv::VideoCapture video((out / "tracks.avi").string());
  ASSERT_TRUE(video.isOpened());
  EXPECT_EQ(int(video.get(cv::CAP_PROP_FRAME_COUNT)), 12);
}

TEST(Track, AktlEqualsEvalVoOnTheSameFrames) {
  const fs::path work = Scene().parent_path().parent_path();
  const auto vo = RunCli("eval vo --layout frames --frames " + Scene().string() +
                         " --methods sift --out " + (work / "vo").string() + " --quiet");
  ASSERT_EQ(vo.code, 0) << vo.output;
  const double expected =
      ReadJsonFile(work / "vo" / "sift" / "results.json")["items"]["metrics"]["aktl"].get<double>();
  const auto tr = RunCli("track " + (Scene() / "images").string() + " --model sift --output " +
                         (work / "track_sift" / "tracks.h5").string());
  ASSERT_EQ(tr.code, 0) << tr.output;
  EXPECT_GT(expected, 1.0);
  EXPECT_NEAR(ParseAktl(tr.output), expected, 1e-4) << tr.output;
}

TEST(EvalVo, RefineRadiusMovesTraqPointPointsOnlyAndKeysItsOwnFolder) {
  // The shipped model and SIFT, without and with match refinement: the config records the
  // radius only when it is on, SIFT's trajectory is the same, TraqPoint's moves.
  const fs::path work = Scene().parent_path().parent_path();
  Json res[2][2];
  for (int k = 0; k < 2; ++k) {
    const fs::path out = work / (k ? "vo_refine3" : "vo_refine0");
    const auto r = RunCli("eval vo --layout frames --frames " + Scene().string() +
                          " --methods tp=auto,sift --max-keypoints 512 --score-threshold 0"
                          " --threads 2 --quiet --out " + out.string() +
                          " --refine-radius " + (k ? "3" : "0"));
    ASSERT_EQ(r.code, 0) << r.output;
    const Json config = ReadJsonFile(out / "config.json");
    EXPECT_EQ(config.contains("refine_radius"), k == 1) << config.dump();
    res[k][0] = ReadJsonFile(out / "tp" / "results.json")["items"]["metrics"];
    res[k][1] = ReadJsonFile(out / "sift" / "results.json")["items"]["metrics"];
  }
  EXPECT_EQ(res[0][1].dump(), res[1][1].dump());
  EXPECT_EQ(res[0][0]["num_matches"], res[1][0]["num_matches"]);  // refinement follows matching
  EXPECT_NE(res[0][0]["ate"].get<double>(), res[1][0]["ate"].get<double>());
}

TEST(Track, BadInputsAreNamed) {
  const fs::path work = Scene().parent_path().parent_path();
  auto r = RunCli("track /nonexistent/frames");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("/nonexistent/frames"), std::string::npos) << r.output;
  const fs::path one = work / "one_frame";
  fs::create_directories(one);
  fs::copy_file(Scene() / "images" / "000000.png", one / "a.png",
                fs::copy_options::overwrite_existing);
  r = RunCli("track " + one.string() + " --model sift --output " + (work / "one.h5").string());
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("at least 2"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(work / "one.h5"));
  r = RunCli("track " + one.string() + " --video " + (work / "x.gif").string());
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("--video"), std::string::npos) << r.output;
  std::FILE* f = std::fopen((work / "broken.mp4").c_str(), "wb");
  std::fputs("not a video", f);
  std::fclose(f);
  r = RunCli("track " + (work / "broken.mp4").string() + " --model sift --output " +
             (work / "b.h5").string());
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("broken.mp4"), std::string::npos) << r.output;
}

TEST(Colmap, DatabaseAndMapperReconstructTheGeneratedScene) {
  const fs::path work = Scene().parent_path().parent_path() / "colmap";
  const auto r = RunCli("colmap --images " + (Scene() / "images").string() + " --out " +
                        work.string() + " --mapper --max-keypoints 1024 --init-min-inliers 30");
  if (r.output.find("colmap not found") != std::string::npos)
    GTEST_SKIP() << "colmap is not installed";
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(fs::exists(work / "database.db"));
  const Json s = ReadJsonFile(work / "colmap.json");
  EXPECT_EQ(s["images"].get<int>(), 12);
  EXPECT_EQ(s["pairs_matched"].get<int>(), 66);
  EXPECT_GE(s["pairs_verified"].get<int>(), 30) << r.output;
  EXPECT_GE(s["registered_images"].get<int>(), 9) << r.output;
  EXPECT_LT(s["mean_reproj_error"].get<double>(), 2.0) << r.output;
  EXPECT_TRUE(fs::exists(work / "sparse" / "0" / "images.bin"));
  EXPECT_NE(r.output.find("colmap gui"), std::string::npos) << r.output;
}

TEST(Colmap, SequentialPairsAndBadFlags) {
  const fs::path work = Scene().parent_path().parent_path() / "colmap_seq";
  auto r = RunCli("colmap --images " + (Scene() / "images").string() + " --out " +
                  work.string() + " --sequential 2 --model sift --max-keypoints 500");
  if (r.output.find("colmap not found") != std::string::npos)
    GTEST_SKIP() << "colmap is not installed";
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(ReadJsonFile(work / "colmap.json")["pairs_matched"].get<int>(), 11 + 10);
  EXPECT_FALSE(fs::exists(work / "sparse"));
  r = RunCli("colmap --images " + (Scene() / "images").string() + " --out " + work.string() +
             " --sequential 2 --pairs " + (work / "pairs.txt").string());
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("--sequential"), std::string::npos) << r.output;
}

}  // namespace
}  // namespace traqpoint
