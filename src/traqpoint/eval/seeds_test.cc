// Mean and standard deviation over seeds, by hand.
#include "traqpoint/eval/seeds.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace traqpoint {
namespace {

TEST(Seeds, GroupNameStripsTheSeedSuffixOnly) {
  EXPECT_EQ(SeedGroupName("full_s0"), "full");
  EXPECT_EQ(SeedGroupName("no_rl_s12"), "no_rl");
  EXPECT_EQ(SeedGroupName("sift"), "sift");
  EXPECT_EQ(SeedGroupName("run_s"), "run_s");
  EXPECT_EQ(SeedGroupName("seq_s3x"), "seq_s3x");
}

TEST(Seeds, MeanAndSampleStdByHand) {
  const Json vo = {{"full_s0", {{"aktl", 2.0}, {"label", "5 frames"}}},
                   {"full_s1", {{"aktl", 4.0}}},
                   {"full_s2", {{"aktl", 3.0}}},
                   {"sift", {{"aktl", 3.5}}}};
  const Json pose = {{"full_s0", {{"auc@10", 10.0}}}, {"full_s1", {{"auc@10", 20.0}}},
                     {"full_s2", {{"auc@10", nullptr}}}, {"sift", {{"auc@10", 5.0}}}};
  const Json agg = AggregateSeeds({vo, pose});
  ASSERT_TRUE(agg.contains("full"));
  EXPECT_EQ(agg["full"]["n"], 3);
  EXPECT_EQ(agg["full"]["label"], "5 frames");
  EXPECT_DOUBLE_EQ(agg["full"]["aktl"]["mean"].get<double>(), 3.0);
  EXPECT_DOUBLE_EQ(agg["full"]["aktl"]["std"].get<double>(), 1.0);
  // A missing value (null) leaves that seed out of the metric.
  EXPECT_EQ(agg["full"]["auc@10"]["values"].size(), 2u);
  EXPECT_DOUBLE_EQ(agg["full"]["auc@10"]["std"].get<double>(), std::sqrt(50.0));
  EXPECT_EQ(agg["sift"]["n"], 1);
  EXPECT_DOUBLE_EQ(agg["sift"]["aktl"]["std"].get<double>(), 0.0);
  // Pooled over full (n 3, s 1) and sift (n 1): sqrt(2 * 1 / 2) = 1.
  EXPECT_DOUBLE_EQ(PooledStd(agg, "full", "sift", "aktl"), 1.0);
  EXPECT_THROW(PooledStd(agg, "full", "orb", "aktl"), std::exception);
  const std::string table = SeedTable(agg, {"aktl", "auc@10"});
  EXPECT_NE(table.find("| full | 3 | 3.00 ± 1.00 | 15.0 ± 7.1 |"), std::string::npos) << table;
  EXPECT_NE(table.find("| sift | 1 | 3.50 | 5.0 |"), std::string::npos) << table;
}

TEST(Seeds, CompareTwoGroupsByHand) {
  // full: aktl 3, 4, 5 (mean 4, std 1); pairwise: 2, 3, 4 (mean 3, std 1); sift: 2.5 alone.
  const Json vo = {{"full_s0", {{"aktl", 3.0}}},     {"full_s1", {{"aktl", 4.0}}},
                   {"full_s2", {{"aktl", 5.0}}},     {"pairwise_s0", {{"aktl", 2.0}}},
                   {"pairwise_s1", {{"aktl", 3.0}}}, {"pairwise_s2", {{"aktl", 4.0}}},
                   {"sift", {{"aktl", 2.5}, {"ate", 0.0}}}};
  const Json agg = AggregateSeeds({vo});
  const SeedComparison c = CompareSeeds(agg, "full", "pairwise", "aktl");
  EXPECT_EQ(c.n_a, 3);
  EXPECT_EQ(c.n_b, 3);
  EXPECT_DOUBLE_EQ(c.difference, 1.0);
  EXPECT_DOUBLE_EQ(c.pooled_std, 1.0);     // sqrt((2 * 1 + 2 * 1) / 4)
  EXPECT_DOUBLE_EQ(c.in_pooled_std, 1.0);  // 1 pooled std apart: the > 2 target is missed
  EXPECT_DOUBLE_EQ(c.ratio, 4.0 / 3.0);
  // A group of one against a group of one: no spread to pool, so no difference in std.
  const Json one = AggregateSeeds({{{"a_s0", {{"x", 2.0}}}, {"b_s0", {{"x", 0.0}}}}});
  const SeedComparison d = CompareSeeds(one, "a", "b", "x");
  EXPECT_DOUBLE_EQ(d.pooled_std, 0.0);
  EXPECT_TRUE(std::isnan(d.in_pooled_std));
  EXPECT_TRUE(std::isnan(d.ratio));  // b's mean is 0
  EXPECT_THROW(CompareSeeds(agg, "full", "sift", "ate"), std::exception);  // full has no ate
  const std::string table = ComparisonTable({c, d});
  EXPECT_NE(table.find("| full − pairwise | aktl | 4.00 (3) | 3.00 (3) | +1.00 | 1.00 | 1.00 | "
                       "1.333x |"),
            std::string::npos)
      << table;
  EXPECT_NE(table.find("| a − b | x | 2.00 (1) | 0.00 (1) | +2.00 | 0.00 | - | - |"),
            std::string::npos)
      << table;
  const Json j = ComparisonsJson({d});
  ASSERT_EQ(j.size(), 1u);
  EXPECT_TRUE(j[0]["ratio"].is_null());
  EXPECT_DOUBLE_EQ(j[0]["difference"].get<double>(), 2.0);
}

TEST(Seeds, RunSeedsWritesTheComparisonsAndRefusesBadPairs) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / "traqpoint_seeds_compare";
  fs::remove_all(dir);
  fs::create_directories(dir);
  {
    std::ofstream f(dir / "summary.json");
    f << R"({"full_s0": {"aktl": 3.0, "auc@10": 10.0}, "full_s1": {"aktl": 5.0, "auc@10": 30.0},
             "no_rl_s0": {"aktl": 2.0, "auc@10": 20.0}, "no_rl_s1": {"aktl": 2.0, "auc@10": 20.0},
             "sift": {"aktl": 2.5}})";
  }
  SeedsOptions o;
  o.summaries = {dir / "summary.json"};
  o.metrics = {"aktl", "auc@10"};
  o.compare = {"full:no_rl", "full:sift"};
  o.out = dir / "out";
  RunSeeds(o);
  const Json cs = ReadJsonFile(dir / "out" / "comparisons.json");
  // full:no_rl on both metrics; full:sift on aktl only (sift has no auc@10).
  ASSERT_EQ(cs.size(), 3u);
  EXPECT_EQ(cs[0]["metric"], "aktl");
  EXPECT_DOUBLE_EQ(cs[0]["ratio"].get<double>(), 2.0);      // 4 / 2
  EXPECT_DOUBLE_EQ(cs[0]["pooled_std"].get<double>(), 1.0);  // sqrt((2 + 0) / 2)
  EXPECT_EQ(cs[1]["metric"], "auc@10");
  EXPECT_DOUBLE_EQ(cs[1]["difference"].get<double>(), 0.0);
  EXPECT_EQ(cs[2]["b"], "sift");
  std::ifstream md(dir / "out" / "summary.md");
  std::stringstream text;
  text << md.rdbuf();
  EXPECT_NE(text.str().find("## Comparisons"), std::string::npos) << text.str();
  EXPECT_NE(text.str().find("| full − no_rl | aktl | 4.00 (2) | 2.00 (2) | +2.00 | 1.00 | 2.00 | "
                            "2.000x |"),
            std::string::npos)
      << text.str();
  for (const std::string bad : {"full", "full:", ":no_rl", "a:b:c"}) {
    o.compare = {bad};
    EXPECT_THROW(o.Check(), std::exception) << bad;
  }
  o.compare = {"full:orb"};
  try {
    RunSeeds(o);
    ADD_FAILURE() << "an unknown group must be refused";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("no group 'orb'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("full, no_rl, sift"), std::string::npos) << e.what();
  }
  // A later run without --compare into the same folder leaves no stale comparisons behind.
  o.compare.clear();
  RunSeeds(o);
  EXPECT_TRUE(fs::exists(dir / "out" / "summary.json"));
  EXPECT_FALSE(fs::exists(dir / "out" / "comparisons.json"));
  fs::remove_all(dir);
}

}  // namespace
}  // namespace traqpoint
