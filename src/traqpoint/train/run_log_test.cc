// Tests of the run-folder log: rows, curves, and the resume cut of rows after the checkpoint.
#include "traqpoint/train/run_log.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

namespace traqpoint {
namespace {
namespace fs = std::filesystem;

TEST(RunLog, WritesRowsCurvesAndCutsRowsAfterTheResumeStep) {
  const fs::path dir = fs::temp_directory_path() / "traqpoint_run_log_test";
  fs::remove_all(dir);
  const Json config = {{"stage", "policy"}};
  {
    RunLog log(dir, config, 0, true);
    for (int s = 1; s <= 5; ++s) {
      log.AddRow({{"step", s}, {"loss", 1.0 / s}, {"mean_reward", 0.1 * s}, {"lr", 1e-4},
                  {"entropy", s == 2 ? NAN : 3.0}});
    }
  }
  EXPECT_EQ(ReadJsonFile(dir / "config.json"), config);
  EXPECT_EQ(ReadMetrics(dir / "metrics.jsonl").size(), 5u);
  for (const char* f : {"curves_loss.png", "curves_reward.png", "curves_lr.png",
                        "curves_entropy.png"}) {
    EXPECT_TRUE(fs::exists(dir / f)) << f;
  }
  EXPECT_TRUE(ReadMetrics(dir / "metrics.jsonl")[1]["entropy"].is_null());  // NaN -> null
  // A run killed after step 5 whose last checkpoint is step 3 resumes at 3.
  RunLog resumed(dir, config, 3, true);
  EXPECT_EQ(resumed.rows().size(), 3u);
  EXPECT_EQ(ReadMetrics(dir / "metrics.jsonl").size(), 3u);
  resumed.AddRow({{"step", 4}, {"loss", 0.2}});
  const auto rows = ReadMetrics(dir / "metrics.jsonl");
  ASSERT_EQ(rows.size(), 4u);
  EXPECT_EQ(rows.back()["step"], 4);
  // Rank > 0 never writes.
  RunLog reader(dir, {{"other", 1}}, 4, false);
  EXPECT_EQ(reader.rows().size(), 4u);
  EXPECT_EQ(ReadJsonFile(dir / "config.json"), config);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace traqpoint
