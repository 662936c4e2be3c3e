// Tests of the OpenCV-drawn charts: ticks, colours of the drawn series, PNG output.
#include "traqpoint/util/plot.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <opencv2/imgcodecs.hpp>

namespace traqpoint {
namespace {

int CountColor(const cv::Mat& img, const cv::Scalar& c) {
  int n = 0;
  for (int y = 0; y < img.rows; ++y)
    for (int x = 0; x < img.cols; ++x) {
      const cv::Vec3b p = img.at<cv::Vec3b>(y, x);
      n += p[0] == c[0] && p[1] == c[1] && p[2] == c[2];
    }
  return n;
}

TEST(Plot, NiceTicks) {
  EXPECT_EQ(NiceTicks(0, 1, 5), (std::vector<double>{0, 0.2, 0.4, 0.6, 0.8, 1.0}));
  EXPECT_EQ(NiceTicks(0, 100, 5), (std::vector<double>{0, 20, 40, 60, 80, 100}));
  const auto t = NiceTicks(-3, 7, 5);
  EXPECT_DOUBLE_EQ(t.front(), -2);
  EXPECT_DOUBLE_EQ(t.back(), 6);
  EXPECT_TRUE(NiceTicks(1, 1).empty());
}

TEST(Plot, LinesDrawEverySeriesInItsColour) {
  std::vector<PlotSeries> s = {{"a", {0, 1, 2}, {0, 1, 4}}, {"b", {0, 1, 2}, {4, 2, 0}}};
  const cv::Mat img = RenderLines("t", "x", "y", s);
  EXPECT_EQ(img.cols, 900);
  EXPECT_GT(CountColor(img, PlotColor(0)), 100);
  EXPECT_GT(CountColor(img, PlotColor(1)), 100);
  EXPECT_EQ(CountColor(img, PlotColor(2)), 0);
}

TEST(Plot, NonFiniteAndEmptyAndWritesPng) {
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<PlotSeries> s = {{"a", {0, 1, 2, 3}, {1, inf, NAN, 2}}, {"empty", {}, {}}};
  PlotOptions o;
  o.equal_aspect = true;
  o.markers = true;
  const auto path = std::filesystem::temp_directory_path() / "traqpoint_plot_test.png";
  PlotLines(path, "title", "x", "y", s, o);
  const cv::Mat back = cv::imread(path.string());
  ASSERT_FALSE(back.empty());
  EXPECT_EQ(back.rows, 560);
  std::filesystem::remove(path);
  EXPECT_THROW(RenderLines("t", "x", "y", {{"bad", {0, 1}, {0}}}), std::exception);
  PlotOptions tiny;
  tiny.width = 10;
  EXPECT_THROW(RenderLines("t", "x", "y", {}, tiny), std::exception);
}

TEST(Plot, Bars) {
  const cv::Mat img =
      RenderBars("t", "y", {"sift", "orb"}, {{"auc@5", {10, 5}}, {"auc@10", {20, 8}}});
  EXPECT_GT(CountColor(img, PlotColor(0)), 500);
  EXPECT_GT(CountColor(img, PlotColor(1)), 500);
  EXPECT_THROW(RenderBars("t", "y", {"a"}, {{"s", {1, 2}}}), std::exception);
}

}  // namespace
}  // namespace traqpoint
