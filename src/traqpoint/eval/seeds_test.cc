// Mean and standard deviation over seeds, by hand.
#include "traqpoint/eval/seeds.h"

#include <gtest/gtest.h>

#include <cmath>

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

}  // namespace
}  // namespace traqpoint
