// Atomic file output and small file helpers.
#include "traqpoint/util/files.h"

#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <cstring>
#include <fstream>
#include <mutex>
#include <random>
#include <sstream>

#include "traqpoint/util/check.h"

namespace traqpoint {
namespace fs = std::filesystem;

namespace {

// Fixed slots, so that the signal handler only reads memory and calls unlink (both
// async-signal-safe). A slot's path is written before its flag is set, and the flag is
// cleared before the slot is reused.
constexpr int kTempSlots = 64;
constexpr size_t kTempPathMax = 1024;
struct TempSlot {
  std::atomic<bool> used{false};
  char path[kTempPathMax];
};
TempSlot g_temp_slots[kTempSlots];
std::mutex g_temp_mutex;  // registration only; never taken by the handler

// Stays installed while it runs: a second signal (Ctrl-C reaches every process of the
// group, `timeout` signals the child and then the group) delivered to another thread must
// not find the default action and end the process before the files are gone; it runs this
// handler too, and unlinking twice is harmless.
extern "C" void CleanupAndReraise(int sig) {
  for (auto& slot : g_temp_slots)
    if (slot.used.load(std::memory_order_acquire)) ::unlink(slot.path);
  ::signal(sig, SIG_DFL);
  ::raise(sig);
}

}  // namespace

void RegisterTempFile(const fs::path& path) {
  const std::string p = fs::absolute(path).string();
  if (p.size() >= kTempPathMax) return;
  std::lock_guard<std::mutex> lock(g_temp_mutex);
  for (auto& slot : g_temp_slots) {
    if (slot.used.load(std::memory_order_relaxed)) continue;
    std::memcpy(slot.path, p.c_str(), p.size() + 1);
    slot.used.store(true, std::memory_order_release);
    return;
  }
}

void UnregisterTempFile(const fs::path& path) {
  const std::string p = fs::absolute(path).string();
  std::lock_guard<std::mutex> lock(g_temp_mutex);
  for (auto& slot : g_temp_slots) {
    if (slot.used.load(std::memory_order_relaxed) && p == slot.path) {
      slot.used.store(false, std::memory_order_release);
      return;
    }
  }
}

int NumRegisteredTempFiles() {
  std::lock_guard<std::mutex> lock(g_temp_mutex);
  int n = 0;
  for (auto& slot : g_temp_slots) n += slot.used.load(std::memory_order_relaxed);
  return n;
}

void InstallCleanupOnSignals() {
  struct sigaction sa {};
  sa.sa_handler = CleanupAndReraise;
  sigemptyset(&sa.sa_mask);
  for (int sig : {SIGINT, SIGTERM, SIGHUP}) sigaddset(&sa.sa_mask, sig);
  sa.sa_flags = 0;  // not SA_RESETHAND: see CleanupAndReraise
  for (int sig : {SIGINT, SIGTERM, SIGHUP}) ::sigaction(sig, &sa, nullptr);
}

void WriteFileAtomically(const fs::path& path,
                         const std::function<void(const fs::path&)>& write) {
  if (path.has_parent_path()) fs::create_directories(path.parent_path());
  std::random_device rd;
  const fs::path tmp = path.string() + ".tmp." + std::to_string(::getpid()) + "." +
                       std::to_string(rd() & 0xffffff);
  RegisterTempFile(tmp);
  try {
    write(tmp);
    if (!fs::exists(tmp)) THROW_USER_ERROR("writer produced no file for ", path.string());
    fs::rename(tmp, path);
  } catch (...) {
    std::error_code ec;
    fs::remove(tmp, ec);
    UnregisterTempFile(tmp);
    throw;
  }
  UnregisterTempFile(tmp);
}

void WriteTextAtomically(const fs::path& path, const std::string& content) {
  WriteFileAtomically(path, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary);
    if (!out) THROW_USER_ERROR("cannot open for writing: ", tmp.string());
    out << content;
    out.flush();
    if (!out) THROW_USER_ERROR("write failed: ", tmp.string());
  });
}

std::string ReadFile(const fs::path& path) {
  CheckFileExists(path);
  std::ifstream in(path, std::ios::binary);
  if (!in) THROW_USER_ERROR("cannot open file: ", path.string());
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void CheckFileExists(const fs::path& path, const std::string& what) {
  if (!fs::exists(path)) THROW_USER_ERROR(what, " not found: ", path.string());
}

}  // namespace traqpoint
