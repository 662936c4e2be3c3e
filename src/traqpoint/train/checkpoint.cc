// Atomic training checkpoints (see checkpoint.h).
#include "traqpoint/train/checkpoint.h"

#include <algorithm>

#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"

namespace traqpoint {

namespace {

// torch::serialize archives refuse '.' in keys.
std::string Key(std::string name) {
  std::replace(name.begin(), name.end(), '.', '|');
  return "model/" + name;
}

}  // namespace

void SaveCheckpoint(const std::filesystem::path& dir, torch::nn::Module& module,
                    torch::optim::Optimizer& optimizer, const CheckpointState& state) {
  std::filesystem::create_directories(dir);
  torch::serialize::OutputArchive archive;
  for (const auto& p : module.named_parameters(true)) archive.write(Key(p.key()), p.value());
  for (const auto& b : module.named_buffers(true)) archive.write(Key(b.key()), b.value(), true);
  torch::serialize::OutputArchive opt;
  optimizer.save(opt);
  archive.write("optimizer", opt);
  Json meta = {{"step", state.step}, {"seed", state.seed}, {"extra", state.extra}};
  // Everything needed to resume lives in the one atomically written file.
  archive.write("meta", c10::IValue(meta.dump()));
  WriteFileAtomically(dir / "checkpoint.pt",
                      [&](const std::filesystem::path& tmp) { archive.save_to(tmp.string()); });
  WriteJsonFile(dir / "checkpoint.json", meta);  // for people; not read back
}

std::optional<CheckpointState> LoadCheckpoint(const std::filesystem::path& dir,
                                              torch::nn::Module& module,
                                              torch::optim::Optimizer& optimizer) {
  const auto path = dir / "checkpoint.pt";
  if (!std::filesystem::exists(path)) return std::nullopt;
  torch::serialize::InputArchive archive;
  try {
    archive.load_from(path.string());
  } catch (const std::exception& e) {
    THROW_USER_ERROR("cannot read checkpoint ", path.string(), ": ", e.what());
  }
  torch::NoGradGuard no_grad;
  for (auto& p : module.named_parameters(true)) {
    torch::Tensor t;
    archive.read(Key(p.key()), t);
    THROW_CHECK(t.sizes() == p.value().sizes(), "checkpoint ", path.string(), " tensor ",
                p.key(), " has another shape");
    p.value().copy_(t);
  }
  for (auto& b : module.named_buffers(true)) {
    torch::Tensor t;
    archive.read(Key(b.key()), t, true);
    b.value().copy_(t);
  }
  torch::serialize::InputArchive opt;
  archive.read("optimizer", opt);
  optimizer.load(opt);
  c10::IValue meta_v;
  archive.read("meta", meta_v);
  const Json meta = Json::parse(meta_v.toStringRef());
  CheckpointState s;
  s.step = meta.at("step").get<int64_t>();
  s.seed = meta.at("seed").get<uint64_t>();
  s.extra = meta.value("extra", Json::object());
  return s;
}

at::Generator StepGenerator(uint64_t seed, int64_t step) {
  // splitmix64 of (seed, step): independent streams per step.
  uint64_t z = seed + 0x9E3779B97F4A7C15ULL * static_cast<uint64_t>(step + 1);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  z ^= z >> 31;
  return at::detail::createCPUGenerator(z);
}

}  // namespace traqpoint
