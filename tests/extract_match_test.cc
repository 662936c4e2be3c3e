// End-to-end tests of `traqpoint extract` / `match` / `bench`: images written by the test,
// good runs produce hloc files, bad inputs fail with a clear message and leave no output.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

#include "cli_runner.h"
#include "traqpoint/features/h5io.h"
#include "traqpoint/features/test_images.h"

namespace {

namespace fs = std::filesystem;
using traqpoint::testing::FreshTempDir;
using traqpoint::testing::RunCli;

cv::Mat Textured(int w, int h, int seed) { return traqpoint::testing::ShapesImage(w, h, seed); }

// Writes a small image folder: a/one.png, a/b/two.jpg.
fs::path MakeImages(const std::string& name) {
  const fs::path dir = FreshTempDir(name);
  fs::create_directories(dir / "imgs" / "b");
  cv::imwrite((dir / "imgs" / "one.png").string(), Textured(160, 128, 1));
  cv::imwrite((dir / "imgs" / "b" / "two.jpg").string(), Textured(160, 128, 2));
  return dir;
}

bool Contains(const std::string& s, const std::string& what) {
  return s.find(what) != std::string::npos;
}

TEST(ExtractMatch, FolderToFeaturesThenPairsToMatches) {
  const fs::path dir = MakeImages("folder");
  const fs::path feats = dir / "features.h5";
  auto r = RunCli("extract " + (dir / "imgs").string() + " --model sift --max-keypoints 100 " +
                  "--output " + feats.string() + " --quiet");
  ASSERT_EQ(r.code, 0) << r.output;
  ASSERT_TRUE(fs::exists(feats));
  std::ofstream(dir / "pairs.txt") << "# pairs\none.png b/two.jpg\none.png one.png\n";
  const fs::path matches = dir / "matches.h5";
  r = RunCli("match --pairs " + (dir / "pairs.txt").string() + " --features " + feats.string() +
             " --matcher mnn --output " + matches.string() + " --quiet");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(fs::exists(matches));
  EXPECT_TRUE(Contains(r.output, "2 pair(s)")) << r.output;
}

TEST(ExtractMatch, ListFileAndTwoImageMatchPng) {
  const fs::path dir = MakeImages("list");
  std::ofstream(dir / "list.txt") << "imgs/one.png\nimgs/b/two.jpg\n";
  auto r = RunCli("extract " + (dir / "list.txt").string() + " --model orb --output " +
                  (dir / "f.h5").string() + " --quiet");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(fs::exists(dir / "f.h5"));
  const fs::path png = dir / "m.png";
  r = RunCli("match " + (dir / "imgs/one.png").string() + " " + (dir / "imgs/one.png").string() +
             " --model sift --output " + png.string() + " --quiet");
  ASSERT_EQ(r.code, 0) << r.output;
  const cv::Mat drawn = cv::imread(png.string());
  ASSERT_FALSE(drawn.empty());
  EXPECT_EQ(drawn.cols, 320);  // side by side
  EXPECT_TRUE(Contains(r.output, "matches")) << r.output;
}

TEST(ExtractMatch, TwoImageRefineNeedsADenseModelAndTheImages) {
  const fs::path dir = MakeImages("refine");
  const std::string two =
      "match " + (dir / "imgs/one.png").string() + " " + (dir / "imgs/b/two.jpg").string();
  auto r = RunCli(two + " --model auto --max-keypoints 256 --refine-radius 2 --output " +
                  (dir / "r.png").string() + " --quiet");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_FALSE(cv::imread((dir / "r.png").string()).empty());
  r = RunCli(two + " --model sift --refine-radius 2 --output " + (dir / "s.png").string());
  EXPECT_NE(r.code, 0);
  EXPECT_TRUE(Contains(r.output, "--refine-radius needs a TraqPoint model")) << r.output;
  EXPECT_FALSE(fs::exists(dir / "s.png"));
  r = RunCli("match --pairs " + (dir / "p.txt").string() + " --features " +
             (dir / "f.h5").string() + " --refine-radius 2");
  EXPECT_NE(r.code, 0);
  EXPECT_TRUE(Contains(r.output, "two-image mode")) << r.output;
}

// --subpixel parabola refines the same peaks (same count, each point within the soft-argmax
// window of one of the reference mode's) to other positions, each within half a pixel of an
// integer peak. A bad mode is a flag error, and match --pairs (features already extracted)
// refuses the flag.
TEST(ExtractMatch, SubpixelParabolaRefinesTheSamePeaksWithinHalfAPixel) {
  const fs::path dir = MakeImages("subpixel");
  const auto extract = [&](const std::string& flags, const std::string& out) {
    const auto r = RunCli("extract " + (dir / "imgs" / "one.png").string() +
                          " --model auto --max-keypoints 200 --quiet -o " + (dir / out).string() +
                          flags);
    EXPECT_EQ(r.code, 0) << r.output;
    return traqpoint::ReadFeatures(dir / out, "one.png");
  };
  const traqpoint::Features soft = extract("", "soft.h5");  // 160x128: no resize to 32
  const traqpoint::Features par = extract(" --subpixel parabola", "parabola.h5");
  ASSERT_GT(soft.size(), 50);
  ASSERT_EQ(par.size(), soft.size());
  double moved = 0;
  for (int i = 0; i < par.keypoints.rows; ++i) {
    const float x = par.keypoints.at<float>(i, 0), y = par.keypoints.at<float>(i, 1);
    EXPECT_LE(std::abs(x - std::round(x)), 0.5f + 1e-4f);
    EXPECT_LE(std::abs(y - std::round(y)), 0.5f + 1e-4f);
    double nearest = 1e9;
    for (int j = 0; j < soft.keypoints.rows; ++j) {
      nearest = std::min<double>(nearest, std::hypot(x - soft.keypoints.at<float>(j, 0),
                                                     y - soft.keypoints.at<float>(j, 1)));
    }
    EXPECT_LE(nearest, 2.5 * std::sqrt(2.0));
    moved = std::max(moved, nearest);
  }
  EXPECT_GT(moved, 0.05);  // not the reference positions
  auto r = RunCli("extract " + (dir / "imgs" / "one.png").string() + " --subpixel cubic -o " +
                  (dir / "bad.h5").string());
  EXPECT_NE(r.code, 0);
  EXPECT_TRUE(Contains(r.output, "--subpixel")) << r.output;
  EXPECT_FALSE(fs::exists(dir / "bad.h5"));
  std::ofstream(dir / "p.txt") << "one.png one.png\n";
  r = RunCli("match --pairs " + (dir / "p.txt").string() + " --features " +
             (dir / "soft.h5").string() + " --subpixel parabola -o " + (dir / "m.h5").string());
  EXPECT_NE(r.code, 0);
  EXPECT_TRUE(Contains(r.output, "traqpoint extract")) << r.output;
}

// --nms-radius R: with the parabola (offsets within half a pixel) no two keypoints lie
// within R - 1 px of each other in both x and y, which the default radius 2 breaks at R = 5;
// the wider window keeps fewer peaks. Out-of-range radii are flag errors that write nothing,
// and match --pairs refuses the flag.
TEST(ExtractMatch, NmsRadiusSpreadsTheKeypoints) {
  const fs::path dir = MakeImages("nms");
  const auto extract = [&](const std::string& flags, const std::string& out) {
    const auto r = RunCli("extract " + (dir / "imgs" / "one.png").string() +
                          " --model auto --max-keypoints 4096 --subpixel parabola --quiet -o " +
                          (dir / out).string() + flags);
    EXPECT_EQ(r.code, 0) << r.output;
    return traqpoint::ReadFeatures(dir / out, "one.png");
  };
  const auto min_gap = [](const traqpoint::Features& f) {
    float gap = 1e9f;  // smallest Chebyshev distance between two keypoints
    for (int i = 0; i < f.keypoints.rows; ++i)
      for (int j = i + 1; j < f.keypoints.rows; ++j)
        gap = std::min(gap, std::max(std::abs(f.keypoints.at<float>(i, 0) -
                                              f.keypoints.at<float>(j, 0)),
                                     std::abs(f.keypoints.at<float>(i, 1) -
                                              f.keypoints.at<float>(j, 1))));
    return gap;
  };
  const traqpoint::Features r2 = extract("", "r2.h5");
  const traqpoint::Features r5 = extract(" --nms-radius 5", "r5.h5");
  ASSERT_GT(r5.size(), 20);
  EXPECT_LT(r5.size(), r2.size() * 2 / 3);
  EXPECT_GT(min_gap(r5), 4.0f);
  EXPECT_LT(min_gap(r2), 4.0f);
  for (const char* bad : {"0", "17"}) {
    const auto r = RunCli("extract " + (dir / "imgs" / "one.png").string() + " --nms-radius " +
                          bad + " -o " + (dir / "bad.h5").string());
    EXPECT_NE(r.code, 0);
    EXPECT_TRUE(Contains(r.output, "--nms-radius must be in [1, 16]")) << r.output;
    EXPECT_FALSE(fs::exists(dir / "bad.h5"));
  }
  std::ofstream(dir / "p.txt") << "one.png one.png\n";
  const auto r = RunCli("match --pairs " + (dir / "p.txt").string() + " --features " +
                        (dir / "r2.h5").string() + " --nms-radius 4 -o " +
                        (dir / "m.h5").string());
  EXPECT_NE(r.code, 0);
  EXPECT_TRUE(Contains(r.output, "--nms-radius acts at extraction")) << r.output;
}

TEST(ExtractMatch, MissingFileFailsNamingItAndWritesNothing) {
  const fs::path dir = FreshTempDir("missing");
  const fs::path out = dir / "f.h5";
  const auto r = RunCli("extract " + (dir / "nope.png").string() + " --model sift --output " +
                        out.string());
  EXPECT_NE(r.code, 0);
  EXPECT_TRUE(Contains(r.output, "nope.png")) << r.output;
  EXPECT_FALSE(fs::exists(out));
}

TEST(ExtractMatch, CorruptAndEmptyImagesFailWithoutPartialOutput) {
  const fs::path dir = MakeImages("corrupt");
  std::ofstream(dir / "imgs" / "zcorrupt.png") << "this is not a png";
  const fs::path out = dir / "f.h5";
  auto r = RunCli("extract " + (dir / "imgs").string() + " --model sift --output " +
                  out.string());
  EXPECT_NE(r.code, 0);
  EXPECT_TRUE(Contains(r.output, "zcorrupt.png")) << r.output;
  EXPECT_FALSE(fs::exists(out));
  std::ofstream(dir / "empty.jpg").close();
  r = RunCli("extract " + (dir / "empty.jpg").string() + " --model sift --output " +
             out.string());
  EXPECT_NE(r.code, 0);
  EXPECT_TRUE(Contains(r.output, "empty.jpg")) << r.output;
  EXPECT_FALSE(fs::exists(out));
  for (const auto& e : fs::directory_iterator(dir))  // no temporary leftovers either
    EXPECT_FALSE(Contains(e.path().filename().string(), ".tmp")) << e.path();
}

TEST(ExtractMatch, ZeroMaxKeypointsIsAFlagError) {
  const fs::path dir = MakeImages("zero");
  const fs::path out = dir / "f.h5";
  const auto r = RunCli("extract " + (dir / "imgs/one.png").string() +
                        " --model sift --max-keypoints 0 --output " + out.string());
  EXPECT_NE(r.code, 0);
  EXPECT_TRUE(Contains(r.output, "--max-keypoints")) << r.output;
  EXPECT_FALSE(fs::exists(out));
}

TEST(ExtractMatch, UnknownModelAndOtherPresetCheckpointFail) {
  const fs::path dir = MakeImages("model");
  const fs::path out = dir / "f.h5";
  auto r = RunCli("extract " + (dir / "imgs/one.png").string() + " --model nosuchmodel " +
                  "--output " + out.string());
  EXPECT_NE(r.code, 0);
  EXPECT_TRUE(Contains(r.output, "nosuchmodel")) << r.output;
  // A junk "checkpoint" for a preset: the error names the file.
  std::ofstream(dir / "junk.pth") << "not a checkpoint";
  r = RunCli("extract " + (dir / "imgs/one.png").string() + " --model traqpoint-t:" +
             (dir / "junk.pth").string() + " --output " + out.string());
  EXPECT_NE(r.code, 0);
  EXPECT_TRUE(Contains(r.output, "junk.pth")) << r.output;
  EXPECT_FALSE(fs::exists(out));
}

// An absurd --resize is refused before any image is read (it used to upscale to 100000 px and
// run until killed), naming the limit and how to raise it.
TEST(ExtractMatch, AbsurdResizeAndKeypointCountAreRefusedAtOnce) {
  const auto dir = FreshTempDir("extract_limits");
  const auto img = dir / "a.png";
  cv::imwrite(img.string(), Textured(320, 240, 1));
  auto r = RunCli("extract " + img.string() + " --resize 100000 -o " + (dir / "f.h5").string());
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("--resize 100000 exceeds the limit of 16384"), std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("TRAQPOINT_MAX_IMAGE_SIDE"), std::string::npos) << r.output;
  r = RunCli("extract " + img.string() + " --max-keypoints 100000000 -o " +
             (dir / "f.h5").string());
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("TRAQPOINT_MAX_KEYPOINTS"), std::string::npos) << r.output;
  // Within the side limit but above the pixel limit, the image is named.
  r = RunCli("extract " + img.string() + " --model sift --resize 12000 -o " +
             (dir / "f.h5").string());
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("a.png"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("TRAQPOINT_MAX_IMAGE_PIXELS"), std::string::npos) << r.output;
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 1);
}

// Ctrl-C in the middle of a folder: the process ends, and neither features.h5 nor a
// temporary file is left.
TEST(ExtractMatch, SigintDuringAFolderLeavesNoOutputAndNoTemporary) {
  const auto dir = FreshTempDir("extract_sigint");
  fs::create_directories(dir / "images");
  for (int i = 0; i < 150; ++i)
    cv::imwrite((dir / "images" / (std::to_string(1000 + i) + ".png")).string(),
                Textured(480, 360, i));
  fs::create_directories(dir / "out");
  // timeout signals extract and then its whole process group: two SIGINTs, as Ctrl-C in a
  // terminal sends one to every thread's process group. 124: timed out and killed.
  const std::string cmd = "timeout -s INT 3 " + std::string(TRAQPOINT_BIN) + " extract " +
                          (dir / "images").string() + " --threads 1 -o " +
                          (dir / "out" / "features.h5").string() + " > /dev/null 2>&1";
  const int status = std::system(cmd.c_str());
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 124) << "extract finished before the signal: make it longer";
  std::string left;
  for (const auto& e : fs::directory_iterator(dir / "out")) left += e.path().string() + " ";
  EXPECT_TRUE(left.empty()) << left;
  EXPECT_TRUE(fs::is_empty(dir / "out"));
}

TEST(ExtractMatch, MatchPairsErrors) {
  const fs::path dir = MakeImages("pairs_err");
  const fs::path feats = dir / "features.h5";
  ASSERT_EQ(RunCli("extract " + (dir / "imgs").string() + " --model sift --output " +
                   feats.string() + " --quiet").code, 0);
  std::ofstream(dir / "pairs.txt") << "one.png missing.png\n";
  const fs::path out = dir / "m.h5";
  const auto r = RunCli("match --pairs " + (dir / "pairs.txt").string() + " --features " +
                        feats.string() + " --output " + out.string());
  EXPECT_NE(r.code, 0);
  EXPECT_TRUE(Contains(r.output, "missing.png")) << r.output;
  EXPECT_FALSE(fs::exists(out));
}

TEST(Bench, MatchPrintsGflops) {
  const auto r = RunCli("bench match --num 256 --dim 64 --repeats 1");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "GFLOP/s")) << r.output;
}

}  // namespace

namespace {

TEST(ModelInfo, ImageReportsTheLogitRangeAndKeypointCount) {
  const fs::path dir = MakeImages("model_info_image");
  const auto r = RunCli("model-info --model traqpoint-t --runs 0 --max-keypoints 50 --image " +
                        (dir / "imgs" / "one.png").string());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "(top-left 160x128): logits min")) << r.output;
  const auto at = r.output.find("threshold 0): ");
  ASSERT_NE(at, std::string::npos) << r.output;
  const int n = std::stoi(r.output.substr(at + 14));
  EXPECT_GT(n, 0);
  EXPECT_LE(n, 50);
  const auto bad = RunCli("model-info --model traqpoint-t --runs 0 --image " +
                          (dir / "nope.png").string());
  EXPECT_NE(bad.code, 0);
  EXPECT_TRUE(Contains(bad.output, "nope.png")) << bad.output;
}

TEST(ModelInfo, CountsTheForwardsFlopsAgainstTheMatrixProduct) {
  const auto r = RunCli("model-info --model traqpoint-t --size 96x64 --runs 1 --ops 500 "
                        "--gemm 64 --ops-by-shape");
  ASSERT_EQ(r.code, 0) << r.output;
  const auto at = r.output.find("arithmetic: ");
  ASSERT_NE(at, std::string::npos) << r.output;
  EXPECT_GT(std::stod(r.output.substr(at + 12)), 0.0) << r.output;  // GFLOP per forward
  EXPECT_TRUE(Contains(r.output, "torch::mm 64x64x64 in this run: ")) << r.output;
  // By shape: the stem's convolution of the 96x64 input has its own row, and so does the
  // deformable attention; tensor lists (cat) show as {...}.
  const auto table = r.output.find("ops with the most time");
  ASSERT_NE(table, std::string::npos) << r.output;
  EXPECT_NE(r.output.find("aten::conv2d [1,3,64,96]", table), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("traqpoint::ms_deform_attn [", table), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("aten::cat {[", table), std::string::npos) << r.output;
  // --ops N limits the rows.
  const auto few = RunCli("model-info --model traqpoint-t --size 96x64 --runs 1 --ops 2");
  ASSERT_EQ(few.code, 0) << few.output;
  const auto t2 = few.output.find("GFLOP/s\n", few.output.find("ops with the most time"));
  ASSERT_NE(t2, std::string::npos) << few.output;
  const auto end = few.output.find("memory:", t2);
  int rows = 0;
  for (size_t p = few.output.find("\n  ", t2); p != std::string::npos && p < end;
       p = few.output.find("\n  ", p + 1))
    ++rows;
  EXPECT_EQ(rows, 2) << few.output;
  EXPECT_NE(RunCli("model-info --model traqpoint-t --runs 1 --ops -1").code, 0);
}

TEST(ModelInfo, BnFramesReportTheTrainEvalRankCorrelation) {
  const fs::path dir = MakeImages("model_info_bn");
  const std::string one = (dir / "imgs" / "one.png").string();
  const std::string two = (dir / "imgs" / "b" / "two.jpg").string();
  const auto r = RunCli("model-info --model traqpoint-t --runs 0 --bn-frames " + one + " " + two);
  ASSERT_EQ(r.code, 0) << r.output;
  const auto at = r.output.find("eval-mode logits ");
  ASSERT_NE(at, std::string::npos) << r.output;
  const double corr = std::stod(r.output.substr(at + 17));
  EXPECT_GE(corr, -1.0);
  EXPECT_LE(corr, 1.0);
  const auto single = RunCli("model-info --model traqpoint-t --runs 0 --bn-frames " + one);
  EXPECT_NE(single.code, 0);
  EXPECT_TRUE(Contains(single.output, "--bn-frames")) << single.output;
}

}  // namespace
