// HDF5 feature, match and track files (features/h5io.h). The first byte chooses the reader.
#include <cstdint>
#include <exception>

#include "fuzz_util.h"
#include "traqpoint/features/h5io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  try {
    const auto path = traqpoint::fuzz::WriteInput("input.h5", data + 1, size - 1);
    switch (data[0] % 3) {
      case 0:
        for (const auto& name : traqpoint::ListFeatureNames(path))
          (void)traqpoint::ReadFeatures(path, name);
        break;
      case 1:
        (void)traqpoint::ReadMatches(path, "a.ppm", "b.ppm");
        break;
      default:
        (void)traqpoint::ReadTracksFile(path);
    }
  } catch (const std::exception&) {
  }
  return 0;
}
