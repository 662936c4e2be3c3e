// Report over evaluation runs: one Markdown file with every table, and bar/line charts.
#include "traqpoint/eval/report.h"

#include <map>

#include "traqpoint/eval/benchmark.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"
#include "traqpoint/util/json.h"
#include "traqpoint/util/plot.h"

namespace traqpoint {
namespace fs = std::filesystem;

namespace {

// Columns of each benchmark's table and the metrics of its bar chart.
struct Layout {
  std::vector<std::string> columns, headline;
};

Layout LayoutOf(const std::string& benchmark, const Json& summary) {
  if (benchmark == "pose")
    return {{"auc@5", "auc@10", "auc@20", "num_keypoints", "num_matches", "inlier_ratio",
             "failures", "num_pairs"},
            {"auc@5", "auc@10", "auc@20"}};
  if (benchmark == "homography")
    return {{"mean_corner_error", "acc@1px", "acc@3px", "acc@5px", "auc@3px", "auc@5px", "auc@10px",
             "mma@1", "mma@3", "mma@5", "mma@10", "num_matches", "num_pairs"},
            {"acc@1px", "acc@3px", "acc@5px", "mma@3"}};
  if (benchmark == "vo")
    return {{"ate", "mte", "rot_err", "rel_rot_err", "aktl", "mean_track_len", "max_track_len",
             "num_keypoints", "num_matches", "failed_steps", "num_frames"},
            {"ate", "mte", "aktl", "mean_track_len"}};
  if (benchmark == "sfm")
    return {{"registered_images", "num_images", "num_points", "mean_track_length",
             "mean_reproj_error", "num_observations", "num_keypoints", "num_matches"},
            {"registered_images", "mean_track_length", "mean_reproj_error"}};
  if (benchmark == "localize")
    return {{"localized", "acc@0.25m,2deg", "acc@0.5m,5deg", "acc@1m,10deg", "median_t_err",
             "median_r_err", "mean_inliers", "num_queries"},
            {"acc@0.25m,2deg", "acc@0.5m,5deg", "acc@1m,10deg"}};
  // Unknown benchmark: every key found.
  Layout l;
  for (auto it = summary.begin(); it != summary.end(); ++it)
    for (auto k = it.value().begin(); k != it.value().end(); ++k)
      if (std::find(l.columns.begin(), l.columns.end(), k.key()) == l.columns.end())
        l.columns.push_back(k.key());
  l.headline = l.columns;
  return l;
}

double Value(const Json& row, const std::string& key) {
  return row.contains(key) && row[key].is_number() ? row[key].get<double>() : NAN;
}

}  // namespace

std::string WriteReport(const std::vector<fs::path>& runs, const fs::path& out) {
  if (runs.empty()) THROW_USER_ERROR("report: give at least one run folder");
  fs::create_directories(out);
  std::string md = "# Evaluation report\n\n";
  int k = 0;
  for (const auto& run : runs) {
    const fs::path cfg_path = run / "config.json", sum_path = run / "summary.json";
    if (!fs::exists(cfg_path) || !fs::exists(sum_path))
      THROW_USER_ERROR("report: ", run.string(),
                       " is not an evaluation run (needs config.json and summary.json)");
    const Json config = ReadJsonFile(cfg_path), summary = ReadJsonFile(sum_path);
    const std::string bench = config.value("benchmark", "unknown");
    const Layout layout = LayoutOf(bench, summary);
    ++k;
    const std::string stem = std::to_string(k) + "_" + bench;
    md += "## " + std::to_string(k) + ". " + bench + ": " + run.string() + "\n\n";
    // Settings that identify the run (paths and scalar options).
    md += "Settings:";
    for (auto it = config.begin(); it != config.end(); ++it) {
      if (it.key() == "benchmark" || it.value().is_object()) continue;
      const std::string v =
          it.value().is_string() ? it.value().get<std::string>() : it.value().dump();
      if (!v.empty()) md += " `" + it.key() + "=" + v + "`";
    }
    md += "\n\n" + MarkdownTable(summary, layout.columns) + "\n";
    std::vector<std::string> methods;
    for (auto it = summary.begin(); it != summary.end(); ++it) methods.push_back(it.key());
    std::vector<BarSeries> bars;
    for (const auto& metric : layout.headline) {
      BarSeries s{metric, {}};
      for (const auto& m : methods) s.values.push_back(Value(summary[m], metric));
      bars.push_back(s);
    }
    PlotBars(out / (stem + ".png"), bench + ": " + run.filename().string(), "", methods, bars);
    md += "![" + bench + "](" + stem + ".png)\n\n";
    if (bench == "homography") {
      std::vector<PlotSeries> curves;
      for (const auto& m : methods) {
        PlotSeries s{m, {}, {}};
        for (int t = 1; t <= 10; ++t) {
          s.xs.push_back(t);
          s.ys.push_back(Value(summary[m], "mma@" + std::to_string(t)));
        }
        curves.push_back(s);
      }
      PlotOptions po;
      po.markers = true;
      PlotLines(out / (stem + "_mma.png"), "Mean matching accuracy", "threshold [px]", "MMA [%]",
                curves, po);
      md += "![mma](" + stem + "_mma.png)\n\n";
    }
    if (bench == "vo" && fs::exists(run / "trajectories.png")) {
      fs::copy_file(run / "trajectories.png", out / (stem + "_trajectories.png"),
                    fs::copy_options::overwrite_existing);
      md += "![trajectories](" + stem + "_trajectories.png)\n\n";
    }
  }
  WriteTextAtomically(out / "report.md", md);
  return md;
}

}  // namespace traqpoint
