// `traqpoint report`: Markdown tables and PNG plots of a set of evaluation run folders.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace traqpoint {

// Reads each run's config.json and summary.json (a folder written by `traqpoint eval ...`),
// writes out/report.md (one section per run: its benchmark, key settings and table) and per
// run a bar chart of its headline metrics (out/<k>_<benchmark>.png), plus the MMA curve
// (homography) and a copy of the trajectory plot (vo). Returns the Markdown text.
std::string WriteReport(const std::vector<std::filesystem::path>& runs,
                        const std::filesystem::path& out);

}  // namespace traqpoint
