// Tests of the util layer: checks, atomic files, JSON I/O, durations.
#include <gtest/gtest.h>

#include <functional>
#include <malloc.h>
#include <cstdlib>
#include <cstring>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"
#include "traqpoint/util/limits.h"
#include "traqpoint/util/json.h"
#include "traqpoint/util/progress.h"
#include "traqpoint/util/runtime.h"
#include "traqpoint/util/timer.h"

namespace traqpoint {
namespace {
namespace fs = std::filesystem;

fs::path TempDir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("traqpoint_util_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

TEST(Check, ThrowsWithValuesAndLocation) {
  try {
    THROW_CHECK_EQ(1 + 1, 3, "while adding");
    FAIL() << "no throw";
  } catch (const Error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("util_test.cc"), std::string::npos) << what;
    EXPECT_NE(what.find("(2 vs 3)"), std::string::npos) << what;
    EXPECT_NE(what.find("while adding"), std::string::npos) << what;
  }
  EXPECT_NO_THROW(THROW_CHECK_LT(1, 2));
}

TEST(Files, AtomicWriteReplacesWholeFile) {
  const fs::path dir = TempDir("atomic");
  const fs::path file = dir / "out.txt";
  WriteTextAtomically(file, "first");
  WriteTextAtomically(file, "second");
  EXPECT_EQ(ReadFile(file), "second");
  // Only the final file remains: no temporary files left behind.
  int count = 0;
  for (const auto& e : fs::directory_iterator(dir)) count += e.is_regular_file();
  EXPECT_EQ(count, 1);
}

TEST(Files, FailedWriteLeavesOldContentAndNoTemp) {
  const fs::path dir = TempDir("atomic_fail");
  const fs::path file = dir / "out.txt";
  WriteTextAtomically(file, "keep me");
  EXPECT_THROW(WriteFileAtomically(file,
                                   [](const fs::path& tmp) {
                                     std::ofstream(tmp) << "partial";
                                     throw Error("writer failed");
                                   }),
               Error);
  EXPECT_EQ(ReadFile(file), "keep me");
  int count = 0;
  for (const auto& e : fs::directory_iterator(dir)) count += e.is_regular_file();
  EXPECT_EQ(count, 1);
}

// Forks a child that installs the signal cleanup and runs `body(ready_fd)`: the body writes
// one byte to ready_fd when its temporaries exist, then blocks. The parent runs `check` on
// them, sends SIGTERM and expects the child to end by it.
void SigtermChildWhenReady(const std::function<void(int)>& body,
                           const std::function<void()>& check) {
  int ready[2];
  ASSERT_EQ(::pipe(ready), 0);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    InstallCleanupOnSignals();
    body(ready[1]);
    std::_Exit(4);
  }
  char c;
  ASSERT_EQ(::read(ready[0], &c, 1), 1);
  check();
  ::kill(child, SIGTERM);
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  EXPECT_TRUE(WIFSIGNALED(status));
  EXPECT_EQ(WTERMSIG(status), SIGTERM);
  ::close(ready[0]);
  ::close(ready[1]);
}

// A signal during an atomic write removes the temporary file: the child blocks inside the
// writer, the parent sends SIGTERM; afterwards neither the output nor a temporary exists.
TEST(Files, SignalDuringAtomicWriteLeavesNoTemporary) {
  const fs::path dir = fs::temp_directory_path() / "traqpoint_util_signal";
  fs::remove_all(dir);
  fs::create_directories(dir);
  SigtermChildWhenReady(
      [&](int ready) {
        WriteFileAtomically(dir / "out.bin", [&](const fs::path& tmp) {
          std::ofstream(tmp) << "partial";
          if (::write(ready, "x", 1) != 1) std::_Exit(3);
          ::pause();  // killed here
        });
      },
      [&] { EXPECT_FALSE(fs::is_empty(dir)); });
  EXPECT_TRUE(fs::is_empty(dir));
  fs::remove_all(dir);
}

TEST(Files, SignalRemovesARegisteredTemporaryFolderWithItsContents) {
  const fs::path dir = fs::temp_directory_path() / "traqpoint_util_signal_dir";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const fs::path tmp = dir / "scene_0000.tmp.1";
  SigtermChildWhenReady(
      [&](int ready) {
        RegisterTempDir(tmp);
        // More entries than one 4 KB listing holds, in two levels, as a scene has.
        for (const char* sub : {"images", "depth"}) {
          fs::create_directories(tmp / sub);
          for (int i = 0; i < 300; ++i)
            std::ofstream(tmp / sub / ("frame_with_a_long_name_" + std::to_string(i) + ".png"))
                << i;
        }
        std::ofstream(tmp / "frames.json") << "{}";
        if (::write(ready, "x", 1) != 1) std::_Exit(3);
        ::pause();  // killed here
      },
      [&] { ASSERT_TRUE(fs::exists(tmp / "images" / "frame_with_a_long_name_299.png")); });
  EXPECT_TRUE(fs::is_empty(dir)) << "left: " << (fs::exists(tmp) ? tmp.string() : "");
  fs::remove_all(dir);
}

TEST(Files, TemporariesAreRegisteredOnlyWhileTheyExist) {
  const fs::path p = fs::temp_directory_path() / "traqpoint_util_registry.txt";
  const int before = NumRegisteredTempFiles();
  WriteFileAtomically(p, [&](const fs::path& tmp) {
    EXPECT_EQ(NumRegisteredTempFiles(), before + 1);
    std::ofstream(tmp) << "x";
  });
  EXPECT_EQ(NumRegisteredTempFiles(), before);
  EXPECT_THROW(WriteFileAtomically(p, [](const fs::path&) { throw std::runtime_error("no"); }),
               std::runtime_error);
  EXPECT_EQ(NumRegisteredTempFiles(), before);
  fs::remove(p);
}

TEST(Limits, DefaultsEnvironmentOverridesAndMessages) {
  ::unsetenv("TRAQPOINT_MAX_IMAGE_SIDE");
  ::unsetenv("TRAQPOINT_MAX_IMAGE_PIXELS");
  EXPECT_EQ(CurrentLimits().max_image_side, 16384);
  EXPECT_NO_THROW(CheckImageLimits(4000, 3000, "image"));
  try {
    CheckImageLimits(100000, 80000, "image a.png");
    FAIL();
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("image a.png: 100000x80000 exceeds the limit of 16384"), std::string::npos)
        << m;
    EXPECT_NE(m.find("TRAQPOINT_MAX_IMAGE_SIDE"), std::string::npos) << m;
  }
  EXPECT_THROW(CheckImageLimits(10000, 9000, "image"), Error);  // 90 MP > 50 MP
  ::setenv("TRAQPOINT_MAX_IMAGE_PIXELS", "100000000", 1);
  EXPECT_NO_THROW(CheckImageLimits(10000, 9000, "image"));
  ::setenv("TRAQPOINT_MAX_IMAGE_SIDE", "lots", 1);
  EXPECT_THROW(CurrentLimits(), Error);
  ::unsetenv("TRAQPOINT_MAX_IMAGE_SIDE");
  ::unsetenv("TRAQPOINT_MAX_IMAGE_PIXELS");
}

TEST(Limits, ArchiveMembersAreBoundedByTheLimitAndByDeflatesRatio) {
  ::unsetenv("TRAQPOINT_MAX_ARCHIVE_MEMBER_BYTES");
  EXPECT_EQ(CurrentLimits().max_archive_member_bytes, int64_t(4) << 30);
  EXPECT_NO_THROW(CheckArchiveMemberSize(1000, 1000, false, "a.npz: member x"));
  EXPECT_NO_THROW(CheckArchiveMemberSize(1000, -1, true, "a.npz: member x"));  // size unknown
  EXPECT_NO_THROW(CheckArchiveMemberSize(1032 * 100 + 1024, 100, true, "a.npz: member x"));
  EXPECT_THROW(CheckArchiveMemberSize(1032 * 100 + 1025, 100, true, "a.npz: member x"), Error);
  EXPECT_THROW(CheckArchiveMemberSize(1001, 1000, false, "a.npz: member x"), Error);  // stored
  try {
    CheckArchiveMemberSize(uint64_t(5) << 30, -1, true, "a.npz: member x");
    FAIL();
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("a.npz: member x: declares 5368709120 bytes"), std::string::npos) << m;
    EXPECT_NE(m.find("TRAQPOINT_MAX_ARCHIVE_MEMBER_BYTES"), std::string::npos) << m;
  }
  ::setenv("TRAQPOINT_MAX_ARCHIVE_MEMBER_BYTES", "8589934592", 1);
  EXPECT_NO_THROW(CheckArchiveMemberSize(uint64_t(5) << 30, -1, true, "a.npz: member x"));
  ::unsetenv("TRAQPOINT_MAX_ARCHIVE_MEMBER_BYTES");
}

TEST(Files, MissingFileNamesThePath) {
  try {
    ReadFile("/nonexistent/dir/file.bin");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/dir/file.bin"), std::string::npos);
  }
}

TEST(Json, RoundTripAndBadJsonNamesFile) {
  const fs::path dir = TempDir("json");
  Json j = {{"a", 1}, {"b", {1.5, 2.5}}};
  WriteJsonFile(dir / "x.json", j);
  EXPECT_EQ(ReadJsonFile(dir / "x.json"), j);
  WriteTextAtomically(dir / "bad.json", "{not json");
  try {
    ReadJsonFile(dir / "bad.json");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("bad.json"), std::string::npos);
  }
  AppendJsonLine(dir / "m.jsonl", {{"step", 1}});
  AppendJsonLine(dir / "m.jsonl", {{"step", 2}});
  EXPECT_EQ(ReadFile(dir / "m.jsonl"), "{\"step\":1}\n{\"step\":2}\n");
}

TEST(Progress, FormatDuration) {
  EXPECT_EQ(FormatDuration(12.34), "12.3s");
  EXPECT_EQ(FormatDuration(185), "3m05s");
  EXPECT_EQ(FormatDuration(3720), "1h02m");
  EXPECT_EQ(FormatDuration(-1), "?");
}

TEST(Runtime, SetNumThreads) {
  SetNumThreads(1);
  EXPECT_EQ(NumThreads(), 1);
  SetNumThreads(0);
  EXPECT_EQ(NumThreads(), HardwareThreads());
}

// AddressSanitizer replaces malloc (gcc defines the first macro, clang has the feature).
#if defined(__SANITIZE_ADDRESS__)
#define TRAQPOINT_TEST_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define TRAQPOINT_TEST_ASAN 1
#endif
#endif

TEST(Runtime, ReuseFreedMemoryKeepsLargeBlocksInTheHeap) {
#if defined(TRAQPOINT_TEST_ASAN)
  GTEST_SKIP() << "AddressSanitizer replaces malloc";
#else
  ASSERT_EQ(setenv("TRAQPOINT_MALLOC", "system", 1), 0);
  EXPECT_FALSE(ReuseFreedMemory());  // the opt-out
  ASSERT_EQ(unsetenv("TRAQPOINT_MALLOC"), 0);
  ASSERT_TRUE(ReuseFreedMemory());
  // 64 MiB is above glibc's largest default mmap threshold (32 MiB): without the call it
  // would be a fresh mapping, given back to the kernel on free.
  const size_t n = size_t(64) << 20;
  const size_t mapped_before = mallinfo2().hblkhd;
  char* p = static_cast<char*>(std::malloc(n));
  ASSERT_NE(p, nullptr);
  std::memset(p, 1, n);
  EXPECT_EQ(mallinfo2().hblkhd, mapped_before);  // from the heap, not a new mapping
  std::free(p);
  EXPECT_GE(mallinfo2().arena, n);  // still held for the next large tensor
#endif
}

TEST(Timer, Median) {
  EXPECT_DOUBLE_EQ(Median({3, 1, 2}), 2.0);
  EXPECT_DOUBLE_EQ(Median({4, 1, 2, 3}), 2.5);
}

}  // namespace
}  // namespace traqpoint
