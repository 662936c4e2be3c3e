// Line and bar charts drawn with OpenCV: axes, nice ticks, labels and a legend.
#include "traqpoint/util/plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"

namespace traqpoint {
namespace {

constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;
const cv::Scalar kBlack(0, 0, 0), kGrid(225, 225, 225), kWhite(255, 255, 255);

struct Frame {
  int left, top, right, bottom;  // plot area in pixels
  double x0, x1, y0, y1;         // data range
  bool log_y;
  double Ty(double y) const { return log_y ? std::log10(y) : y; }
  cv::Point ToPixel(double x, double y) const {
    const double u = left + (x - x0) / (x1 - x0) * (right - left);
    const double v = bottom - (Ty(y) - y0) / (y1 - y0) * (bottom - top);
    return {int(std::lround(u)), int(std::lround(v))};
  }
};

std::string FormatTick(double v, double step) {
  char buf[32];
  const double a = std::abs(v);
  if (a != 0 && (a >= 1e5 || a < 1e-3)) {
    std::snprintf(buf, sizeof(buf), "%.1e", v);
  } else {
    const int decimals = step >= 1 ? 0 : std::min(6, int(std::ceil(-std::log10(step) - 1e-9)));
    std::snprintf(buf, sizeof(buf), "%.*f", decimals, v);
  }
  return buf;
}

void PutText(cv::Mat& img, const std::string& s, cv::Point at, double scale, int align_h,
             int align_v, const cv::Scalar& color = kBlack) {
  int base = 0;
  const cv::Size sz = cv::getTextSize(s, kFont, scale, 1, &base);
  // align_h: 0 left, 1 centre, 2 right; align_v: 0 top, 1 centre, 2 baseline.
  at.x -= align_h == 1 ? sz.width / 2 : align_h == 2 ? sz.width : 0;
  at.y += align_v == 0 ? sz.height : align_v == 1 ? sz.height / 2 : 0;
  cv::putText(img, s, at, kFont, scale, color, 1, cv::LINE_AA);
}

// Writes the y label rotated by 90 degrees along the left edge.
void PutVerticalText(cv::Mat& img, const std::string& s, int x_centre, int y_centre) {
  if (s.empty()) return;
  int base = 0;
  const cv::Size sz = cv::getTextSize(s, kFont, 0.5, 1, &base);
  cv::Mat tmp(sz.height + base + 4, sz.width + 4, CV_8UC3, kWhite);
  cv::putText(tmp, s, {2, sz.height + 2}, kFont, 0.5, kBlack, 1, cv::LINE_AA);
  cv::Mat rot;
  cv::rotate(tmp, rot, cv::ROTATE_90_COUNTERCLOCKWISE);
  const int x = std::clamp(x_centre - rot.cols / 2, 0, img.cols - rot.cols);
  const int y = std::clamp(y_centre - rot.rows / 2, 0, std::max(0, img.rows - rot.rows));
  if (rot.rows <= img.rows) rot.copyTo(img(cv::Rect(x, y, rot.cols, rot.rows)));
}

void Expand(double& lo, double& hi) {
  if (!std::isfinite(lo) || !std::isfinite(hi)) {
    lo = 0;
    hi = 1;
  } else if (hi - lo < 1e-12 * std::max(1.0, std::abs(hi))) {
    const double pad = std::max(0.5, 0.05 * std::abs(hi));
    lo -= pad;
    hi += pad;
  }
}

void DrawLegend(cv::Mat& img, const Frame& f, const std::vector<std::string>& names) {
  int width = 0, n = 0;
  for (const auto& s : names) {
    if (s.empty()) continue;
    int base = 0;
    width = std::max(width, cv::getTextSize(s, kFont, 0.45, 1, &base).width);
    ++n;
  }
  if (n == 0) return;
  const int row = 18, w = width + 40, h = n * row + 8;
  const cv::Rect box(f.right - w - 8, f.top + 8, w, h);
  cv::rectangle(img, box, kWhite, cv::FILLED);
  cv::rectangle(img, box, cv::Scalar(160, 160, 160), 1);
  int k = 0;
  for (size_t i = 0; i < names.size(); ++i) {
    if (names[i].empty()) continue;
    const int y = box.y + 4 + k * row + row / 2;
    cv::line(img, {box.x + 6, y}, {box.x + 26, y}, PlotColor(int(i)), 2, cv::LINE_AA);
    PutText(img, names[i], {box.x + 32, y}, 0.45, 0, 1);
    ++k;
  }
}

// Draws the white canvas, title, labels, grid and ticks; returns the mapping.
Frame DrawAxes(cv::Mat& img, const std::string& title, const std::string& xlabel,
               const std::string& ylabel, double x0, double x1, double y0, double y1, bool log_y,
               bool equal_aspect, const std::vector<std::string>* x_categories) {
  Frame f{80, 40, img.cols - 25, img.rows - 60, x0, x1, y0, y1, log_y};
  if (equal_aspect) {
    // Grow the smaller range so one data unit has the same length on both axes.
    const double sx = (x1 - x0) / (f.right - f.left), sy = (y1 - y0) / (f.bottom - f.top);
    if (sx > sy) {
      const double c = 0.5 * (y0 + y1), half = 0.5 * sx * (f.bottom - f.top);
      f.y0 = c - half;
      f.y1 = c + half;
    } else {
      const double c = 0.5 * (x0 + x1), half = 0.5 * sy * (f.right - f.left);
      f.x0 = c - half;
      f.x1 = c + half;
    }
  }
  PutText(img, title, {img.cols / 2, 10}, 0.6, 1, 0);
  PutText(img, xlabel, {(f.left + f.right) / 2, img.rows - 14}, 0.5, 1, 2);
  PutVerticalText(img, ylabel, 14, (f.top + f.bottom) / 2);
  const std::vector<double> yt = NiceTicks(f.y0, f.y1);
  const double ystep = yt.size() > 1 ? yt[1] - yt[0] : 1;
  for (double t : yt) {
    if (t < f.y0 - 1e-12 || t > f.y1 + 1e-12) continue;
    const double y = log_y ? std::pow(10.0, t) : t;
    const cv::Point p = f.ToPixel(f.x0, y);
    cv::line(img, {f.left, p.y}, {f.right, p.y}, kGrid, 1);
    cv::line(img, {f.left - 4, p.y}, {f.left, p.y}, kBlack, 1);
    PutText(img, log_y ? FormatTick(y, y / 10) : FormatTick(t, ystep), {f.left - 7, p.y}, 0.4, 2,
            1);
  }
  if (x_categories) {
    const int n = int(x_categories->size());
    for (int i = 0; i < n; ++i) {
      const int u = int(f.left + (i + 0.5) / n * (f.right - f.left));
      PutText(img, (*x_categories)[i], {u, f.bottom + 8}, 0.4, 1, 0);
    }
  } else {
    const std::vector<double> xt = NiceTicks(f.x0, f.x1);
    const double xstep = xt.size() > 1 ? xt[1] - xt[0] : 1;
    for (double t : xt) {
      if (t < f.x0 - 1e-12 || t > f.x1 + 1e-12) continue;
      const int u = f.ToPixel(t, log_y ? 1.0 : f.y0).x;
      cv::line(img, {u, f.top}, {u, f.bottom}, kGrid, 1);
      cv::line(img, {u, f.bottom}, {u, f.bottom + 4}, kBlack, 1);
      PutText(img, FormatTick(t, xstep), {u, f.bottom + 8}, 0.4, 1, 0);
    }
  }
  cv::rectangle(img, {f.left, f.top}, {f.right, f.bottom}, kBlack, 1);
  return f;
}

void WritePng(const std::filesystem::path& path, const cv::Mat& img) {
  std::vector<uchar> buf;
  THROW_CHECK(cv::imencode(".png", img, buf), "PNG encoding failed for ", path.string());
  WriteTextAtomically(path, std::string(buf.begin(), buf.end()));
}

}  // namespace

bool PlotOptions::Check() const {
  if (width < 200 || height < 150)
    THROW_USER_ERROR("plot size must be at least 200x150, got ", width, "x", height);
  return true;
}

cv::Scalar PlotColor(int i) {
  // Tableau-10 in BGR.
  static const cv::Scalar kPalette[] = {
      {180, 119, 31}, {14, 127, 255},  {44, 160, 44},   {40, 39, 214},  {189, 103, 148},
      {75, 86, 140},  {194, 119, 227}, {127, 127, 127}, {34, 189, 188}, {207, 190, 23}};
  return kPalette[((i % 10) + 10) % 10];
}

std::vector<double> NiceTicks(double lo, double hi, int target) {
  std::vector<double> ticks;
  if (!(hi > lo) || !std::isfinite(lo) || !std::isfinite(hi) || target < 1) return ticks;
  const double raw = (hi - lo) / target;
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  double step = mag;
  for (double m : {1.0, 2.0, 5.0, 10.0}) {
    step = m * mag;
    if (step >= raw) break;
  }
  const long long first = (long long)std::ceil(lo / step - 1e-9);
  for (long long k = first; k * step <= hi + 1e-9 * step && ticks.size() <= 100; ++k) {
    // Round-trip through 12 significant digits so that 3 * 0.2 prints and compares as 0.6.
    char buf[32];
    std::snprintf(buf, sizeof(buf), "%.12g", double(k) * step);
    ticks.push_back(k == 0 ? 0.0 : std::strtod(buf, nullptr));
  }
  return ticks;
}

cv::Mat RenderLines(const std::string& title, const std::string& xlabel, const std::string& ylabel,
                    const std::vector<PlotSeries>& series, const PlotOptions& options) {
  options.Check();
  double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, y0 = x0, y1 = -x0;
  auto valid = [&](double x, double y) {
    return std::isfinite(x) && std::isfinite(y) && (!options.log_y || y > 0);
  };
  for (const auto& s : series) {
    THROW_CHECK_EQ(s.xs.size(), s.ys.size(), "series '", s.name, "'");
    for (size_t i = 0; i < s.xs.size(); ++i) {
      if (!valid(s.xs[i], s.ys[i])) continue;
      const double y = options.log_y ? std::log10(s.ys[i]) : s.ys[i];
      x0 = std::min(x0, s.xs[i]);
      x1 = std::max(x1, s.xs[i]);
      y0 = std::min(y0, y);
      y1 = std::max(y1, y);
    }
  }
  Expand(x0, x1);
  Expand(y0, y1);
  const double pad = 0.05 * (y1 - y0);
  y0 -= pad;
  y1 += pad;
  if (options.equal_aspect) {
    const double px = 0.05 * (x1 - x0);
    x0 -= px;
    x1 += px;
  }
  cv::Mat img(options.height, options.width, CV_8UC3, kWhite);
  const Frame f = DrawAxes(img, title, xlabel, ylabel, x0, x1, y0, y1, options.log_y,
                           options.equal_aspect, nullptr);
  cv::Mat plot_area = img(cv::Rect(f.left, f.top, f.right - f.left + 1, f.bottom - f.top + 1));
  std::vector<std::string> names;
  for (size_t k = 0; k < series.size(); ++k) {
    const auto& s = series[k];
    names.push_back(s.name);
    const cv::Scalar color = PlotColor(int(k));
    bool have_prev = false;
    cv::Point prev;
    for (size_t i = 0; i < s.xs.size(); ++i) {
      if (!valid(s.xs[i], s.ys[i])) {
        have_prev = false;
        continue;
      }
      cv::Point p = f.ToPixel(s.xs[i], s.ys[i]) - cv::Point(f.left, f.top);
      if (have_prev) cv::line(plot_area, prev, p, color, 2, cv::LINE_AA);
      if (options.markers || s.xs.size() == 1)
        cv::circle(plot_area, p, 3, color, cv::FILLED, cv::LINE_AA);
      prev = p;
      have_prev = true;
    }
  }
  DrawLegend(img, f, names);
  return img;
}

void PlotLines(const std::filesystem::path& path, const std::string& title,
               const std::string& xlabel, const std::string& ylabel,
               const std::vector<PlotSeries>& series, const PlotOptions& options) {
  WritePng(path, RenderLines(title, xlabel, ylabel, series, options));
}

cv::Mat RenderBars(const std::string& title, const std::string& ylabel,
                   const std::vector<std::string>& categories, const std::vector<BarSeries>& series,
                   const PlotOptions& options) {
  options.Check();
  double y0 = 0, y1 = 0;
  for (const auto& s : series) {
    THROW_CHECK_EQ(s.values.size(), categories.size(), "bar series '", s.name, "'");
    for (double v : s.values) {
      if (!std::isfinite(v)) continue;
      y0 = std::min(y0, v);
      y1 = std::max(y1, v);
    }
  }
  Expand(y0, y1);
  y1 += 0.08 * (y1 - y0);  // room for the legend
  cv::Mat img(options.height, options.width, CV_8UC3, kWhite);
  const Frame f = DrawAxes(img, title, "", ylabel, 0, 1, y0, y1, false, false, &categories);
  const int n = std::max<int>(1, int(categories.size()));
  const int m = std::max<int>(1, int(series.size()));
  const double group = double(f.right - f.left) / n;
  const double bar = 0.8 * group / m;
  std::vector<std::string> names;
  for (int s = 0; s < int(series.size()); ++s) {
    names.push_back(series[s].name);
    for (int c = 0; c < int(categories.size()); ++c) {
      const double v = series[s].values[c];
      if (!std::isfinite(v)) continue;
      const int u0 = int(f.left + c * group + 0.1 * group + s * bar);
      const int base = f.ToPixel(0, 0).y, top = f.ToPixel(0, v).y;
      cv::rectangle(img, {u0, std::min(base, top)}, {int(u0 + bar) - 1, std::max(base, top)},
                    PlotColor(s), cv::FILLED);
    }
  }
  DrawLegend(img, f, names);
  return img;
}

void PlotBars(const std::filesystem::path& path, const std::string& title,
              const std::string& ylabel, const std::vector<std::string>& categories,
              const std::vector<BarSeries>& series, const PlotOptions& options) {
  WritePng(path, RenderBars(title, ylabel, categories, series, options));
}

}  // namespace traqpoint
