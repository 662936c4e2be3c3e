// The project's model file: header (magic, version, JSON, tensor table) and tensor reads.
#include <cstdint>
#include <exception>

#include "fuzz_util.h"
#include "traqpoint/model/model_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    const auto path = traqpoint::fuzz::WriteInput("input.tqp", data, size);
    (void)traqpoint::ReadModelFileHeader(path);
    (void)traqpoint::ReadModelTensors(path);
  } catch (const std::exception&) {
  }
  return 0;
}
