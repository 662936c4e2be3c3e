// Progress bar implementation.
#include "traqpoint/util/progress.h"

#include <unistd.h>

#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace traqpoint {
namespace {
std::atomic<bool> g_progress_quiet{false};
}  // namespace

void SetProgressQuiet(bool quiet) { g_progress_quiet = quiet; }

std::string FormatDuration(double s) {
  char buf[32];
  if (!std::isfinite(s) || s < 0) return "?";
  if (s < 60) {
    std::snprintf(buf, sizeof(buf), "%.1fs", s);
  } else if (s < 3600) {
    std::snprintf(buf, sizeof(buf), "%dm%02ds", int(s) / 60, int(s) % 60);
  } else {
    std::snprintf(buf, sizeof(buf), "%dh%02dm", int(s) / 3600, (int(s) % 3600) / 60);
  }
  return buf;
}

ProgressBar::ProgressBar(std::string label, int64_t total, std::string unit)
    : label_(std::move(label)), unit_(std::move(unit)), total_(total) {
  tty_ = ::isatty(2);
  quiet_ = g_progress_quiet || std::getenv("TRAQPOINT_QUIET") != nullptr;
  start_ = last_draw_ = std::chrono::steady_clock::now();
  Draw(true);
}

ProgressBar::~ProgressBar() {
  if (!finished_) Finish();
}

void ProgressBar::Tick(int64_t n) {
  done_ += n;
  Draw(false);
}

void ProgressBar::SetPostfix(const std::string& text) { postfix_ = text; }

void ProgressBar::Finish() {
  if (finished_) return;
  Draw(true);
  if (!quiet_ && tty_) std::fputc('\n', stderr);
  finished_ = true;
}

void ProgressBar::Draw(bool force) {
  if (quiet_) return;
  const auto now = std::chrono::steady_clock::now();
  const double elapsed = std::chrono::duration<double>(now - start_).count();
  const double frac = total_ > 0 ? std::min(1.0, double(done_) / double(total_)) : 0.0;
  const double rate = elapsed > 0 ? done_ / elapsed : 0.0;
  const double eta = rate > 0 ? (total_ - done_) / rate : NAN;
  if (tty_) {
    if (!force && std::chrono::duration<double>(now - last_draw_).count() < 0.1) return;
    last_draw_ = now;
    const int width = 30;
    const int filled = int(frac * width);
    std::string bar(filled, '#');
    bar.resize(width, '-');
    std::fprintf(stderr, "\r%s [%s] %lld/%lld %.2f %s/s ETA %s %s\033[K", label_.c_str(),
                 bar.c_str(), (long long)done_, (long long)total_, rate, unit_.c_str(),
                 FormatDuration(eta).c_str(), postfix_.c_str());
  } else {
    const int decile = int(frac * 10);
    if (!force && decile == last_decile_) return;
    // A forced draw (Finish) repeats nothing: a line is printed once per decile, and the
    // final one once.
    if (decile == last_decile_ && (done_ != total_ || done_ == last_printed_)) return;
    last_decile_ = decile;
    last_printed_ = done_;
    std::fprintf(stderr, "%s %3d%% %lld/%lld %.2f %s/s elapsed %s ETA %s %s\n", label_.c_str(),
                 int(frac * 100), (long long)done_, (long long)total_, rate, unit_.c_str(),
                 FormatDuration(elapsed).c_str(), FormatDuration(eta).c_str(),
                 postfix_.c_str());
  }
  std::fflush(stderr);
}

}  // namespace traqpoint
