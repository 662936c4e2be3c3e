// The shared pickle interpreter (util/pickle.h). Every input runs twice: with the NumPy
// object-array hooks (data/pickle.h, as scene_info files use them) and with the torch
// checkpoint allow-list and stand-in hooks (the interpreter core; fuzz_checkpoint runs the real
// torch hooks inside zip archives).
#include <cstdint>
#include <exception>
#include <string>

#include "traqpoint/data/pickle.h"
#include "traqpoint/util/pickle.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    traqpoint::Unpickle(std::string(reinterpret_cast<const char*>(data), size), 0, "fuzz");
  } catch (const std::exception&) {
  }
  using traqpoint::PickleRef;
  using traqpoint::PickleValue;
  traqpoint::PickleHooks hooks;
  hooks.profile = traqpoint::PickleProfile::kTorchCheckpoint;
  hooks.call = [](const std::string&, const PickleRef& args, bool) {
    auto d = traqpoint::MakePickleValue(PickleValue::Kind::kDict);
    for (const auto& a : args->items) traqpoint::PickleDictSet(d, a, a);
    return d;
  };
  hooks.build = [](const PickleRef&, const PickleRef&) {};
  hooks.persistent_load = [](const PickleRef&) {
    return traqpoint::MakePickleValue(PickleValue::Kind::kNone);
  };
  try {
    traqpoint::Unpickle(data, size, "fuzz", hooks);
  } catch (const std::exception&) {
  }
  return 0;
}
