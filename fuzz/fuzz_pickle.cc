// The pickle interpreter (scene_info object arrays): data/pickle.h.
#include <cstdint>
#include <exception>
#include <string>

#include "traqpoint/data/pickle.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    traqpoint::Unpickle(std::string(reinterpret_cast<const char*>(data), size), 0, "fuzz");
  } catch (const std::exception&) {
  }
  return 0;
}
