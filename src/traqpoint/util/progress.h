// A terminal progress bar with rate and ETA, for long loops.
#pragma once

#include <chrono>
#include <cstdint>
#include <string>

namespace traqpoint {

// Usage: ProgressBar bar("extract", n); for (...) { ...; bar.Tick(); } bar.Finish();
// Draws to stderr at most 10 times per second; with a non-terminal stderr (logs, CI) it prints
// a plain line every 10% instead. Quiet when TRAQPOINT_QUIET is set or after
// SetProgressQuiet(true) (the CLI's --quiet).
class ProgressBar {
 public:
  ProgressBar(std::string label, int64_t total, std::string unit = "it");
  ~ProgressBar();
  void Tick(int64_t n = 1);
  void SetPostfix(const std::string& text);  // e.g. "loss 0.12"
  void Finish();

 private:
  void Draw(bool force);
  std::string label_, unit_, postfix_;
  int64_t total_ = 0, done_ = 0, last_printed_ = -1;
  int last_decile_ = -1;
  bool tty_ = false, quiet_ = false, finished_ = false;
  std::chrono::steady_clock::time_point start_, last_draw_;
};

// Silences (or re-enables) every progress bar created afterwards in this process.
void SetProgressQuiet(bool quiet);

// "1h02m", "3m05s", "12.3s"
std::string FormatDuration(double seconds);

}  // namespace traqpoint
