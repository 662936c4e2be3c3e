// Logging to stderr with a level prefix.
#include "traqpoint/util/log.h"

#include <atomic>
#include <cstdio>
#include <mutex>

namespace traqpoint {
namespace {
std::atomic<int> g_level{int(LogLevel::kInfo)};
std::mutex g_mutex;
}  // namespace

void SetLogLevel(LogLevel level) { g_level = int(level); }

void Log(LogLevel level, const std::string& msg) {
  if (int(level) < g_level) return;
  static const char* kNames[] = {"debug", "info", "warn", "error"};
  std::lock_guard<std::mutex> lock(g_mutex);
  std::fprintf(stderr, "[%s] %s\n", kNames[int(level)], msg.c_str());
}

}  // namespace traqpoint
