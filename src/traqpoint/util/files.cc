// Atomic file output and small file helpers.
#include "traqpoint/util/files.h"

#include <dirent.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/syscall.h>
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
  bool is_dir = false;  // a folder: removed with its contents
  char path[kTempPathMax];
};
TempSlot g_temp_slots[kTempSlots];
std::mutex g_temp_mutex;  // registration only; never taken by the handler

// Stays installed while it runs: a second signal (Ctrl-C reaches every process of the
// group, `timeout` signals the child and then the group) delivered to another thread must
// not find the default action and end the process before the files are gone; it runs this
// handler too, and unlinking twice is harmless.
// Removes `name` under the folder `parent_fd` with everything inside it, using only
// async-signal-safe calls (openat, getdents64, unlinkat, close; no allocation, no opendir).
// Each pass lists the folder from its start and removes what it lists, until a pass finds
// nothing: removing entries while reading a listing can skip some. Depth is bounded (a
// temporary folder of ours is two levels deep), as is the number of passes.
struct LinuxDirent64 {
  uint64_t d_ino;
  int64_t d_off;
  unsigned short d_reclen;
  unsigned char d_type;
  char d_name[1];
};
void RemoveTreeSignalSafe(int parent_fd, const char* name, int depth) {
  const int fd = ::openat(parent_fd, name, O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC);
  if (fd < 0) {
    ::unlinkat(parent_fd, name, 0);  // not a folder (or gone)
    return;
  }
  alignas(8) char buf[4096];
  for (int pass = 0; pass < 100000 && depth < 8; ++pass) {
    if (::lseek(fd, 0, SEEK_SET) != 0) break;
    const long n = ::syscall(SYS_getdents64, fd, buf, sizeof(buf));
    if (n <= 0) break;
    bool removed = false;
    for (long off = 0; off < n;) {
      const auto* d = reinterpret_cast<const LinuxDirent64*>(buf + off);
      off += d->d_reclen;
      const char* e = d->d_name;
      if (e[0] == '.' && (e[1] == 0 || (e[1] == '.' && e[2] == 0))) continue;
      if (d->d_type == DT_DIR) {
        RemoveTreeSignalSafe(fd, e, depth + 1);
      } else {
        ::unlinkat(fd, e, 0);
      }
      removed = true;
    }
    if (!removed) break;
  }
  ::close(fd);
  ::unlinkat(parent_fd, name, AT_REMOVEDIR);
}

extern "C" void CleanupAndReraise(int sig) {
  for (auto& slot : g_temp_slots) {
    if (!slot.used.load(std::memory_order_acquire)) continue;
    if (slot.is_dir) {
      RemoveTreeSignalSafe(AT_FDCWD, slot.path, 0);
    } else {
      ::unlink(slot.path);
    }
  }
  ::signal(sig, SIG_DFL);
  ::raise(sig);
}

}  // namespace

namespace {
void Register(const fs::path& path, bool is_dir) {
  const std::string p = fs::absolute(path).string();
  if (p.size() >= kTempPathMax) return;
  std::lock_guard<std::mutex> lock(g_temp_mutex);
  for (auto& slot : g_temp_slots) {
    if (slot.used.load(std::memory_order_relaxed)) continue;
    std::memcpy(slot.path, p.c_str(), p.size() + 1);
    slot.is_dir = is_dir;
    slot.used.store(true, std::memory_order_release);
    return;
  }
}
}  // namespace

void RegisterTempFile(const fs::path& path) { Register(path, false); }
void RegisterTempDir(const fs::path& path) { Register(path, true); }
void UnregisterTempDir(const fs::path& path) { UnregisterTempFile(path); }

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

namespace {
// Produces `path` through a registered temporary next to it ("<path>.tmp.<pid>.<random>"):
// fill(tmp) writes it, and it is renamed over `path` (replacing an older folder when
// `folder`). A throw removes the temporary; a signal's handler does (see CleanupAndReraise).
void ProduceAtomically(const fs::path& path, bool folder,
                       const std::function<void(const fs::path&)>& fill) {
  if (path.has_parent_path()) fs::create_directories(path.parent_path());
  std::random_device rd;
  const fs::path tmp = path.string() + ".tmp." + std::to_string(::getpid()) + "." +
                       std::to_string(rd() & 0xffffff);
  Register(tmp, folder);
  try {
    if (folder) fs::create_directories(tmp);
    fill(tmp);
    if (!fs::exists(tmp)) THROW_USER_ERROR("writer produced no file for ", path.string());
    if (folder) fs::remove_all(path);
    fs::rename(tmp, path);
  } catch (...) {
    std::error_code ec;
    fs::remove_all(tmp, ec);
    UnregisterTempFile(tmp);
    throw;
  }
  UnregisterTempFile(tmp);
}
}  // namespace

void WriteFileAtomically(const fs::path& path,
                         const std::function<void(const fs::path&)>& write) {
  ProduceAtomically(path, false, write);
}

void WriteFolderAtomically(const fs::path& path,
                           const std::function<void(const fs::path&)>& write) {
  ProduceAtomically(path, true, write);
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
