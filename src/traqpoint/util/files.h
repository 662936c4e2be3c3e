// Atomic file output (temp file + rename) and small file helpers.
#pragma once

#include <filesystem>
#include <functional>
#include <string>

namespace traqpoint {

// Calls write(tmp_path) to produce the file at a temporary path next to `path`, then renames
// it over `path`. If write throws, the temporary file is removed and `path` is untouched, so
// readers never see a partial file.
void WriteFileAtomically(const std::filesystem::path& path,
                         const std::function<void(const std::filesystem::path&)>& write);

// Writes `content` to `path` atomically.
void WriteTextAtomically(const std::filesystem::path& path, const std::string& content);

// Reads a whole file; throws naming the file when it is missing or unreadable.
std::string ReadFile(const std::filesystem::path& path);

// Throws "<what> not found: <path>" when `path` does not exist.
void CheckFileExists(const std::filesystem::path& path, const std::string& what = "file");

}  // namespace traqpoint
