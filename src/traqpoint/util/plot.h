// Small line and bar charts drawn with OpenCV and written to PNG (training curves, benchmarks).
#pragma once

#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace traqpoint {

// One curve: ys[i] is plotted at xs[i]. Non-finite points are skipped (they break the line).
struct PlotSeries {
  std::string name;  // legend entry; empty = no legend entry
  std::vector<double> xs;
  std::vector<double> ys;
};

struct PlotOptions {
  int width = 900;  // image size in pixels
  int height = 560;
  bool equal_aspect = false;  // same scale on both axes (trajectories)
  bool markers = false;       // draw a dot at every point
  bool log_y = false;         // logarithmic y axis (non-positive values are skipped)
  bool Check() const;         // throws naming the bad field
};

// Renders the chart into a BGR image (exposed for tests and for composing figures).
cv::Mat RenderLines(const std::string& title, const std::string& xlabel, const std::string& ylabel,
                    const std::vector<PlotSeries>& series, const PlotOptions& options = {});

// Writes a line chart to `path` (PNG, atomically). Empty series are allowed (axes only).
void PlotLines(const std::filesystem::path& path, const std::string& title,
               const std::string& xlabel, const std::string& ylabel,
               const std::vector<PlotSeries>& series, const PlotOptions& options = {});

// One group of bars per category: values[s][c] is the bar of series s in category c.
struct BarSeries {
  std::string name;
  std::vector<double> values;  // one per category
};

cv::Mat RenderBars(const std::string& title, const std::string& ylabel,
                   const std::vector<std::string>& categories, const std::vector<BarSeries>& series,
                   const PlotOptions& options = {});

void PlotBars(const std::filesystem::path& path, const std::string& title,
              const std::string& ylabel, const std::vector<std::string>& categories,
              const std::vector<BarSeries>& series, const PlotOptions& options = {});

// The i-th colour of the fixed palette (BGR), shared so that a method keeps its colour.
cv::Scalar PlotColor(int i);

// "Nice" tick values (steps of 1, 2 or 5 x 10^k) covering [lo, hi], about `target` of them.
std::vector<double> NiceTicks(double lo, double hi, int target = 6);

}  // namespace traqpoint
