// Training checkpoints: model parameters + buffers, optimiser state, step and RNG seed,
// written atomically so a run killed with -9 resumes from the last complete checkpoint.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <filesystem>
#include <optional>

#include "traqpoint/util/json.h"

namespace traqpoint {

struct CheckpointState {
  int64_t step = 0;       // steps completed
  uint64_t seed = 0;      // run seed; step s draws from a generator seeded by (seed, s)
  Json extra;             // free-form (counters such as NaN steps)
};

// Writes <dir>/checkpoint.pt (module tensors + optimiser) and <dir>/checkpoint.json, each
// atomically; the JSON is written last and names the step, so a crash between the two leaves
// the previous pair readable only if both exist for the same step (checked on load).
void SaveCheckpoint(const std::filesystem::path& dir, torch::nn::Module& module,
                    torch::optim::Optimizer& optimizer, const CheckpointState& state);

// Loads the last checkpoint of `dir` into module and optimiser; nullopt when there is none.
std::optional<CheckpointState> LoadCheckpoint(const std::filesystem::path& dir,
                                              torch::nn::Module& module,
                                              torch::optim::Optimizer& optimizer);

// Deterministic per-step generator: the same (seed, step) always draws the same samples, so
// a resumed run repeats the uninterrupted one exactly.
at::Generator StepGenerator(uint64_t seed, int64_t step);

}  // namespace traqpoint
