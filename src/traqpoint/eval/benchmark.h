// Shared plumbing of the benchmarks: methods, output folders keyed by config, summaries.
#pragma once

#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "traqpoint/features/extractor.h"
#include "traqpoint/features/matcher.h"
#include "traqpoint/features/refine.h"
#include "traqpoint/util/json.h"

namespace traqpoint {

// Metrics of one method, keys as printed in the table ("auc@5", "aktl", ...).
using MetricRow = std::map<std::string, double>;

// "sift,orb,traqpoint-s" -> {"sift", "orb", "traqpoint-s"}; throws on an empty list.
std::vector<std::string> SplitMethods(const std::string& list);

// Display name of a method spec: "NAME=SPEC" gives NAME; presets and baselines as given;
// model files by their stem, or by their folder for a run folder's `model.tqp`.
std::string MethodName(const std::string& spec);
// The extractor part of a spec (after "NAME=", if any).
std::string MethodSpec(const std::string& spec);

// An extractor plus the matcher it uses by default (ratio 0.8 + mutual for the float
// baselines, Hamming ratio for ORB/AKAZE, dual-softmax for TraqPoint) unless overridden.
struct Method {
  std::string name;
  std::unique_ptr<Extractor> extractor;
  MatcherOptions matcher;
};
// matcher_method: "" = the extractor's default_matcher().
Method CreateMethod(const std::string& spec, ExtractorOptions extractor_options,
                    const std::string& matcher_method = "");

// Creates `out` and writes out/config.json, or checks that an existing config.json equals
// `config`: results of different configurations are never mixed in one folder. Throws
// naming the folder and the first differing key otherwise.
void PrepareRunDir(const std::filesystem::path& out, const Json& config);

// Per-method cache of per-item predictions: out/<method>/results.json holds
// {"config": config, "items": [...]} and is reused only when its config matches.
bool LoadCachedResults(const std::filesystem::path& out, const std::string& method,
                       const Json& config, Json* items);
void SaveCachedResults(const std::filesystem::path& out, const std::string& method,
                       const Json& config, const Json& items);

// Merges rows into out/summary.json ({method: {metric: value}}), and rewrites
// out/summary.md (a Markdown table, columns in `keys` order). Non-finite values are stored as
// null and printed as "-".
Json WriteSummary(const std::filesystem::path& out, const std::string& title,
                  const std::map<std::string, MetricRow>& rows,
                  const std::vector<std::string>& keys);

// A Markdown table of a summary object: one row per method, one column per key.
std::string MarkdownTable(const Json& summary, const std::vector<std::string>& keys);

// Formats a metric for tables: 2 decimals ("-" for null / non-finite).
std::string FormatMetric(const Json& v);

// Matched pixel coordinates of two feature sets.
struct MatchedPoints {
  std::vector<cv::Point2d> pts0, pts1;
};
MatchedPoints GatherMatches(const Features& f0, const Features& f1, const Matches& m);

// Matches f0 -> f1 with the method's matcher. With refine.radius > 0 and a dense method
// (TraqPoint models), the matched keypoints of f1 then move to the most similar descriptor of
// image1 within the radius (features/refine.h); every later use of f1 sees the moved points.
// Baselines skip that step. With refine.flow_window > 0 the matched keypoints of f1 (every
// method's) then move to where Lucas-Kanade tracks their matches from image0.
Matches MatchAndRefine(Method& method, const Features& f0, Features& f1, const cv::Mat& image0,
                       const cv::Mat& image1, const RefineOptions& refine);
// Adds the --flow-* keys to a benchmark config when --flow-window is on (AddRefineConfig does
// this too; `eval sfm`, which takes only the flow options, calls it alone).
void AddFlowConfig(const RefineOptions& refine, Json* config);
// Adds the refinement keys to a benchmark config when it is on, and the keypoints' subpixel
// mode when it is not the reference's (configs without them keep their old keys, so earlier
// output folders stay valid).
void AddRefineConfig(const RefineOptions& refine, Json* config);

}  // namespace traqpoint
