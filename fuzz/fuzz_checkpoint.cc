// PyTorch checkpoints: zip reader, pickle of data.pkl, storages and tensor views. The first
// byte chooses whether record CRCs are checked (a mutated pickle fails its CRC, so without
// this most inputs would never reach the pickle interpreter).
#include <cstdint>
#include <exception>

#include "fuzz_util.h"
#include "traqpoint/model/pytorch_checkpoint.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  try {
    const auto path = traqpoint::fuzz::WriteInput("input.pth", data + 1, size - 1);
    if (!traqpoint::IsPytorchCheckpoint(path)) return 0;
    traqpoint::PytorchCheckpointOptions options;
    options.verify_crc = data[0] % 2 == 0;
    const auto c = traqpoint::ReadPytorchCheckpoint(path, options);
    for (const auto& [name, t] : c.tensors) (void)t.ContiguousBytes();
  } catch (const std::exception&) {
  }
  return 0;
}
