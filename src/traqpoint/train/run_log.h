// Run-folder bookkeeping of a training run (torch-free): config.json, metrics.jsonl (one row
// per logging step) and the PNG curves redrawn from it.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "traqpoint/util/json.h"

namespace traqpoint {

class RunLog {
 public:
  // Writes OUT/config.json. When start_step > 0 (resume), keeps the metrics rows of steps
  // <= start_step and drops the rest (written after the last checkpoint by the killed run).
  // Only `writer` (rank 0) touches files.
  RunLog(const std::filesystem::path& out, const Json& config, int64_t start_step, bool writer);

  // Appends a row ({"step": steps completed, metric: value, ...}; NaN is stored as null)
  // and redraws the curves.
  void AddRow(const Json& row);
  // Redraws OUT/curves_*.png from all rows.
  void Plot() const;

  const std::vector<Json>& rows() const { return rows_; }

 private:
  std::filesystem::path out_;
  bool writer_;
  std::vector<Json> rows_;
};

// Reads OUT/metrics.jsonl (missing file = no rows).
std::vector<Json> ReadMetrics(const std::filesystem::path& file);

}  // namespace traqpoint
