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

// The same for a folder: write(tmp_dir) fills a fresh folder next to `path`, which then
// replaces `path` (an existing folder there is removed first). A throw or a signal (see
// below) removes the temporary folder; readers see the old folder, nothing, or the new one.
// Paths written inside should be relative to the folder, as the folder is renamed.
void WriteFolderAtomically(const std::filesystem::path& path,
                           const std::function<void(const std::filesystem::path&)>& write);

// Temporary files that must not outlive the process. WriteFileAtomically registers its
// temporary path while it exists; other writers with temporaries of their own do the same
// (at most 64 at once; paths up to 1023 bytes, longer ones are not tracked). After
// InstallCleanupOnSignals(), SIGINT, SIGTERM and SIGHUP unlink every registered file, then
// the signal's default action ends the process (exit status 128 + signal in a shell): a
// killed command leaves no temporary file and, as outputs are renamed into place only when
// complete, no half-written output.
void RegisterTempFile(const std::filesystem::path& path);
void UnregisterTempFile(const std::filesystem::path& path);
// The same for a folder built under a temporary name and renamed into place when complete
// (a generated scene): the signal handler removes it with its contents (async-signal-safe).
void RegisterTempDir(const std::filesystem::path& path);
void UnregisterTempDir(const std::filesystem::path& path);
void InstallCleanupOnSignals();
// Registered temporaries now (for tests).
int NumRegisteredTempFiles();

// Writes `content` to `path` atomically.
void WriteTextAtomically(const std::filesystem::path& path, const std::string& content);

// Reads a whole file; throws naming the file when it is missing or unreadable.
std::string ReadFile(const std::filesystem::path& path);

// Throws "<what> not found: <path>" when `path` does not exist.
void CheckFileExists(const std::filesystem::path& path, const std::string& what = "file");

}  // namespace traqpoint
