// Run folder: config, metrics rows and curves (see run_log.h).
#include "traqpoint/train/run_log.h"

#include <fstream>
#include <sstream>

#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"
#include "traqpoint/util/log.h"
#include "traqpoint/util/plot.h"

namespace traqpoint {

namespace fs = std::filesystem;

std::vector<Json> ReadMetrics(const fs::path& file) {
  std::vector<Json> rows;
  if (!fs::exists(file)) return rows;
  std::ifstream in(file);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    try {
      rows.push_back(Json::parse(line));
    } catch (const std::exception&) {
      break;  // a torn last line of a killed run
    }
  }
  return rows;
}

RunLog::RunLog(const fs::path& out, const Json& config, int64_t start_step, bool writer)
    : out_(out), writer_(writer) {
  if (start_step > 0) {
    for (auto& r : ReadMetrics(out / "metrics.jsonl")) {
      if (r.value("step", int64_t{0}) <= start_step) rows_.push_back(std::move(r));
    }
    if (writer_ && fs::exists(out / "config.json")) {
      const Json old = ReadJsonFile(out / "config.json");
      if (old != config) LogWarn("--resume with options that differ from " +
                                 (out / "config.json").string() + " (rewritten)");
    }
  }
  if (!writer_) return;
  fs::create_directories(out);
  WriteJsonFile(out / "config.json", config);
  std::string text;
  for (const auto& r : rows_) text += r.dump() + "\n";
  WriteTextAtomically(out / "metrics.jsonl", text);
}

void RunLog::AddRow(const Json& row) {
  rows_.push_back(row);
  if (!writer_) return;
  AppendJsonLine(out_ / "metrics.jsonl", row);
  Plot();
}

void RunLog::Plot() const {
  if (!writer_) return;
  struct Chart {
    const char* file;
    const char* title;
    std::vector<const char*> keys;
    bool log_y;
  };
  const std::vector<Chart> charts = {
      {"curves_loss.png", "losses", {"loss", "rl_loss", "warmup_loss", "consistency_loss",
                                     "dual_softmax", "matchability"}, false},
      {"curves_reward.png", "reward", {"mean_reward", "rank_part", "dist_part",
                                       "visible_fraction", "in_view_fraction", "positive_prob"},
       false},
      {"curves_entropy.png", "policy entropy", {"entropy"}, false},
      {"curves_detector.png", "detector map (reference frame, eval mode)",
       {"logit_range", "bn_train_eval_rank_corr"}, false},
      {"curves_keypoints.png", "keypoints kept (top-4096)", {"keypoints", "keypoints_score_0.5"},
       false},
      {"curves_lr.png", "learning rate", {"lr"}, true},
      {"curves_step_time.png", "step time (s)", {"step_time"}, false},
  };
  for (const auto& chart : charts) {
    std::vector<PlotSeries> series;
    for (const char* key : chart.keys) {
      PlotSeries s;
      s.name = key;
      for (const auto& r : rows_) {
        if (!r.contains(key) || !r[key].is_number()) continue;
        s.xs.push_back(r.value("step", 0.0));
        s.ys.push_back(r[key].get<double>());
      }
      if (!s.xs.empty()) series.push_back(std::move(s));
    }
    if (series.empty()) continue;
    PlotOptions po;
    po.markers = rows_.size() < 40;
    po.log_y = chart.log_y;
    PlotLines(out_ / chart.file, chart.title, "step", chart.title, series, po);
  }
}

}  // namespace traqpoint
