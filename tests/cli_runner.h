// Helpers for end-to-end tests: run the traqpoint binary and capture its output.
#pragma once

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <string>

namespace traqpoint::testing {

struct CliResult {
  int code;            // exit status
  std::string output;  // stdout and stderr
};

inline CliResult RunCli(const std::string& args) {
  const std::string cmd = std::string(TRAQPOINT_BIN) + " " + args + " 2>&1";
  std::array<char, 4096> buf{};
  std::string out;
  FILE* pipe = popen(cmd.c_str(), "r");
  if (!pipe) return {-1, ""};
  while (fgets(buf.data(), buf.size(), pipe)) out += buf.data();
  const int status = pclose(pipe);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

// A fresh empty directory under the system temp dir.
inline std::filesystem::path FreshTempDir(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() / ("traqpoint_e2e_" + name);
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

}  // namespace traqpoint::testing
