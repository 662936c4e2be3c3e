// Reference (PyTorch) state-dict names -> our module names, shape checks, preset inference and
// loading of the authors' .pth checkpoints into a TraqPoint model (table in docs/checkpoints.md).
#pragma once

#include <torch/torch.h>

#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "traqpoint/model/config.h"
#include "traqpoint/model/pytorch_checkpoint.h"
#include "traqpoint/model/traqpoint.h"

namespace traqpoint {

// The tensors of a checkpoint as CPU torch tensors, in file order. Tensors that share a storage
// in the file share memory here too (views keep their offsets and strides).
std::vector<std::pair<std::string, torch::Tensor>> CheckpointToTorch(const PytorchCheckpoint& c);

// What MapReferenceStateDict did, for messages and docs.
struct NameMapReport {
  std::string stripped_prefix;             // "" | "state_dict." | "model." | "module." ...
  bool bare_dinov3_backbone = false;       // keys were a bare ConvNeXt state dict
  std::vector<std::string> dropped;        // keys we do not use (num_batches_tracked, ...)
  std::vector<std::string> filled;         // our keys filled from an alias (dino.norm <-> norms.N)
  std::vector<std::string> ignored_others; // non-tensor entries of the file (epoch, ...)
};

// Maps a reference state dict to our names:
//  * strips one wrapper level (`state_dict.` / `model.` / `net.`, when every tensor key has it)
//    and a DataParallel `module.` prefix;
//  * a bare DINOv3 ConvNeXt state dict (downsample_layers.*, stages.*, norm*) goes under
//    `descriptor.backbone.0.dino.`;
//  * `dino.norm.*` and `dino.norms.<last>.*` are one tensor: either key fills the other;
//  * everything else is the identity (our modules are registered under the reference names).
std::map<std::string, torch::Tensor> MapReferenceStateDict(
    const std::vector<std::pair<std::string, torch::Tensor>>& reference,
    NameMapReport* report = nullptr);

// Compares `tensors` with the model's state (every parameter and buffer, in model order):
// throws on the first shape mismatch, naming the key and both shapes. With strict, missing
// keys (except num_batches_tracked, which older torch versions did not save) and unexpected
// keys throw as well, listing the first few.
void CheckStateDictShapes(const torch::nn::Module& model,
                          const std::map<std::string, torch::Tensor>& tensors, bool strict,
                          const std::string& source);

// Infers the architecture from the tensor shapes (backbone dims/depths, encoder layers, levels,
// d_model, FFN width, detector widths). Heads cannot be told apart from points by shape: the
// preset value 8 is assumed (4 when 8 does not divide). The result is named after the preset
// it equals (e.g. "traqpoint-b"), else "inferred".
ModelConfig InferConfigFromStateDict(const std::map<std::string, torch::Tensor>& tensors,
                                     const std::string& source = "state dict");

// The reduced reference model of the parity fixtures (../shared/parity/model_fixture_meta.json):
// ConvNeXt dims 16/32/64/128, depths 1/1/1/1, 2 encoder layers, d_model 256.
ModelConfig ReferenceReducedConfig();

// Reads a .pth file (detected by content) and returns its tensors under our names.
std::map<std::string, torch::Tensor> ReadReferenceStateDict(const std::filesystem::path& path,
                                                            NameMapReport* report = nullptr);

// Loads a reference checkpoint into an existing model: name mapping, then strict shape checks
// (first mismatch reported with both shapes), then the by-name copy. A bare DINOv3 backbone
// file loads only the backbone (non-strict, with a warning).
void LoadReferenceWeights(TraqPoint& model, const std::filesystem::path& path,
                          NameMapReport* report = nullptr);

// Builds the model for a reference checkpoint and loads it (strict, shape-checked). The
// architecture is `config` when given, else inferred from the shapes. A bare DINOv3 backbone
// file loads only the backbone (the rest stays randomly initialised, with a warning).
TraqPoint LoadReferenceCheckpoint(const std::filesystem::path& path,
                                  const std::optional<ModelConfig>& config = std::nullopt,
                                  NameMapReport* report = nullptr);

}  // namespace traqpoint
