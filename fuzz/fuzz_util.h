// Shared by the fuzz targets: a per-process scratch folder, and writing an input to a file
// there (most readers take a path). Every reader must turn bad input into an exception:
// the targets catch std::exception, so a crash, a sanitizer report, a hang or an
// out-of-memory is a finding.
#pragma once

#include <unistd.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

namespace traqpoint::fuzz {

inline const std::filesystem::path& ScratchDir() {
  static const std::filesystem::path dir = [] {
    const std::filesystem::path base =
        std::filesystem::exists("/dev/shm") ? "/dev/shm" : std::filesystem::temp_directory_path();
    auto d = base / ("traqpoint_fuzz_" + std::to_string(::getpid()));
    std::filesystem::create_directories(d);
    return d;
  }();
  return dir;
}

inline std::filesystem::path WriteInput(const std::string& name, const uint8_t* data,
                                        size_t size) {
  const auto p = ScratchDir() / name;
  std::ofstream(p, std::ios::binary | std::ios::trunc)
      .write(reinterpret_cast<const char*>(data), std::streamsize(size));
  return p;
}

}  // namespace traqpoint::fuzz
