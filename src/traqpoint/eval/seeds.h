// `traqpoint eval seeds`: mean and standard deviation over training seeds. The summaries of
// any benchmark ({method: {metric: value}}: eval ablation, vo, pose, homography, sfm) are
// merged; methods named NAME_sK (K digits: the seed) form the group NAME, any other method is
// a group of one (a baseline).
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "traqpoint/util/json.h"

namespace traqpoint {

// "full_s2" -> "full"; "sift" -> "sift"; "run_s" -> "run_s".
std::string SeedGroupName(const std::string& method);

// {group: {"n": seeds, "members": [...], "label": (first member's, if any),
//          METRIC: {"mean", "std" (sample, n - 1; 0 for n = 1), "values": [...]}}}
// over the numeric metrics of the summaries, in the order groups first appear. A method
// present in two summaries takes the metrics of both (a later value of the same metric wins).
Json AggregateSeeds(const std::vector<Json>& summaries);

// Markdown table "mean ± std (n)" of the given metrics.
std::string SeedTable(const Json& aggregated, const std::vector<std::string>& metrics);

// Pooled standard deviation of two groups' metric: sqrt(((n1-1)s1^2 + (n2-1)s2^2)/(n1+n2-2)).
double PooledStd(const Json& aggregated, const std::string& a, const std::string& b,
                 const std::string& metric);

// Two groups compared on one metric, the form of the stage-2 targets ("AKTL(full) >= 1.2 x
// AKTL(no_rl)", "AKTL(full) - AKTL(pairwise) > 2 pooled std"): the means, their difference
// a - b, the pooled standard deviation, the difference in pooled std (NaN when that is 0) and
// the ratio a / b (NaN when b's mean is 0).
struct SeedComparison {
  std::string a, b, metric;
  int n_a = 0, n_b = 0;
  double mean_a = 0, mean_b = 0, difference = 0, pooled_std = 0, in_pooled_std = 0, ratio = 0;
};
SeedComparison CompareSeeds(const Json& aggregated, const std::string& a, const std::string& b,
                            const std::string& metric);
// Markdown table of comparisons; Json list of them.
std::string ComparisonTable(const std::vector<SeedComparison>& comparisons);
Json ComparisonsJson(const std::vector<SeedComparison>& comparisons);

struct SeedsOptions {
  std::vector<std::filesystem::path> summaries;  // summary.json files (or their folders)
  std::vector<std::string> metrics;              // table columns (empty: all, sorted)
  // Group pairs "A:B" to compare on every table metric both groups have (--compare).
  std::vector<std::string> compare;
  std::filesystem::path out;
  bool Check() const;
};
// Writes out/summary.json and out/summary.md (and out/comparisons.json with --compare);
// returns the aggregate.
Json RunSeeds(const SeedsOptions& options);

}  // namespace traqpoint
