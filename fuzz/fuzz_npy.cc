// .npy parsing (ParseNpy) and .npz archives (ReadNpz: zip + npy + pickled object arrays).
// The first byte chooses: even = .npy bytes, odd = an .npz file.
#include <cstdint>
#include <exception>
#include <string>

#include "fuzz_util.h"
#include "traqpoint/data/npy.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  try {
    if (data[0] % 2 == 0) {
      traqpoint::ParseNpy(std::string(reinterpret_cast<const char*>(data + 1), size - 1), "fuzz");
    } else {
      traqpoint::ReadNpz(traqpoint::fuzz::WriteInput("input.npz", data + 1, size - 1));
    }
  } catch (const std::exception&) {
  }
  return 0;
}
