// 2-D points bucketed on a square grid, for radius searches without the quadratic cost of
// comparing every pair (16 M distances per image pair at 4096 keypoints). With the cell size
// equal to the search radius, every point within the radius of a query lies in the 3 x 3
// cells around the query's cell. Used by the tracker's gating and by the keypoint metrics'
// nearest-neighbour search.
#pragma once

#include <cmath>
#include <cstdint>
#include <opencv2/core.hpp>
#include <unordered_map>
#include <vector>

#include "traqpoint/util/check.h"

namespace traqpoint {

class PointGrid {
 public:
  // points: [N,2] CV_32F (x, y), or empty; cell > 0. Keeps no reference to `points`.
  PointGrid(const cv::Mat& points, double cell) : cell_(cell) {
    THROW_CHECK(cell > 0, "PointGrid cell size must be > 0, got ", cell);
    THROW_CHECK(points.empty() || (points.type() == CV_32F && points.cols == 2),
                "PointGrid points must be [N,2] CV_32F");
    for (int i = 0; i < points.rows; ++i) {
      const float* p = points.ptr<float>(i);
      cells_[Key(Cell(p[0]), Cell(p[1]))].push_back(i);
    }
  }

  // Calls fn(i) for every point i in the 3 x 3 cells around (x, y): all points within `cell`
  // of it, and some farther ones (the caller checks the distance). Order: cells by column
  // offset then row offset (-1, 0, 1), points of a cell in index order.
  template <typename Fn>
  void ForEachNear(double x, double y, Fn&& fn) const {
    const int64_t cx = Cell(x), cy = Cell(y);
    for (int64_t dx = -1; dx <= 1; ++dx) {
      for (int64_t dy = -1; dy <= 1; ++dy) {
        const auto it = cells_.find(Key(cx + dx, cy + dy));
        if (it == cells_.end()) continue;
        for (const int i : it->second) fn(i);
      }
    }
  }

  double cell() const { return cell_; }

 private:
  int64_t Cell(double v) const { return int64_t(std::floor(v / cell_)); }
  // Cells left of or above the origin (keypoints near or past the border) are valid: both
  // coordinates go in as unsigned 32-bit halves (a left shift of a negative value is UB).
  static int64_t Key(int64_t cx, int64_t cy) {
    return int64_t((uint64_t(uint32_t(cx)) << 32) | uint64_t(uint32_t(cy)));
  }

  double cell_;
  std::unordered_map<int64_t, std::vector<int>> cells_;
};

}  // namespace traqpoint
