// Atomic file output and small file helpers.
#include "traqpoint/util/files.h"

#include <unistd.h>

#include <fstream>
#include <random>
#include <sstream>

#include "traqpoint/util/check.h"

namespace traqpoint {
namespace fs = std::filesystem;

void WriteFileAtomically(const fs::path& path,
                         const std::function<void(const fs::path&)>& write) {
  if (path.has_parent_path()) fs::create_directories(path.parent_path());
  std::random_device rd;
  const fs::path tmp = path.string() + ".tmp." + std::to_string(::getpid()) + "." +
                       std::to_string(rd() & 0xffffff);
  try {
    write(tmp);
    if (!fs::exists(tmp)) THROW_USER_ERROR("writer produced no file for ", path.string());
    fs::rename(tmp, path);
  } catch (...) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw;
  }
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
