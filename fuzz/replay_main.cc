// Replays saved fuzz inputs through a fuzz target's LLVMFuzzerTestOneInput without libFuzzer,
// so that any compiler (gcc included) and any build (plain or TRAQPOINT_SANITIZE) can run a
// target's corpus as a regression test:
//
//   replay_<target> PATH...      (files, or folders read recursively)
//
// Every input must come back from the target: a crash, a sanitizer report or an exception
// the target did not catch ends the run with the input's name on stderr. Exits 2 when the
// paths hold no input at all, so a test over a misplaced corpus cannot pass vacuously.
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <system_error>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

namespace {

namespace fs = std::filesystem;

// The regular files under the paths, each folder's files in name order (a stable order makes
// a failure reproducible by rerunning with the file it names).
bool Collect(const fs::path& p, std::vector<fs::path>& out) {
  std::error_code ec;
  if (fs::is_regular_file(p, ec)) {
    out.push_back(p);
    return true;
  }
  if (!fs::is_directory(p, ec)) return false;
  std::vector<fs::path> found;
  for (fs::recursive_directory_iterator it(p, ec), end; !ec && it != end; it.increment(ec)) {
    if (it->is_regular_file(ec)) found.push_back(it->path());
  }
  if (ec) return false;
  std::sort(found.begin(), found.end());
  out.insert(out.end(), found.begin(), found.end());
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s PATH...  (fuzz inputs: files or folders)\n", argv[0]);
    return 2;
  }
  std::vector<fs::path> inputs;
  for (int i = 1; i < argc; ++i) {
    if (!Collect(argv[i], inputs)) {
      std::fprintf(stderr, "error: not a file or folder: %s\n", argv[i]);
      return 2;
    }
  }
  if (inputs.empty()) {
    std::fprintf(stderr, "error: no inputs under the given paths\n");
    return 2;
  }
  size_t bytes = 0;
  for (const auto& p : inputs) {
    std::ifstream f(p, std::ios::binary);
    if (!f) {
      std::fprintf(stderr, "error: cannot read %s\n", p.c_str());
      return 1;
    }
    const std::vector<char> data((std::istreambuf_iterator<char>(f)),
                                 std::istreambuf_iterator<char>());
    // Named before the call: a crash or sanitizer report below follows this line.
    std::fprintf(stderr, "replaying %s (%zu bytes)\n", p.c_str(), data.size());
    try {
      // libFuzzer never passes a null pointer, even for an empty input.
      static const uint8_t kEmpty = 0;
      LLVMFuzzerTestOneInput(
          data.empty() ? &kEmpty : reinterpret_cast<const uint8_t*>(data.data()), data.size());
    } catch (const std::exception& e) {
      std::fprintf(stderr, "error: %s: the target let an exception escape: %s\n", p.c_str(),
                   e.what());
      return 1;
    }
    bytes += data.size();
  }
  std::printf("replayed %zu inputs (%zu bytes) without a finding\n", inputs.size(), bytes);
  return 0;
}
