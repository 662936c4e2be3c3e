// Wall-clock timing helpers for benchmarks and training logs.
#pragma once

#include <algorithm>
#include <chrono>
#include <vector>

namespace traqpoint {

class Timer {
 public:
  Timer() : start_(std::chrono::steady_clock::now()) {}
  void Reset() { start_ = std::chrono::steady_clock::now(); }
  double Seconds() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }
  double Millis() const { return 1e3 * Seconds(); }

 private:
  std::chrono::steady_clock::time_point start_;
};

inline double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

}  // namespace traqpoint
