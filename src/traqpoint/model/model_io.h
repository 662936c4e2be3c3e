// TraqPoint model files (config JSON + named tensors), loading by name with shape checks,
// and resolution of a `--model` spec (preset name, file, or preset:weights-file).
#pragma once

#include <torch/torch.h>

#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "traqpoint/model/model_file.h"
#include "traqpoint/model/traqpoint.h"
#include "traqpoint/util/json.h"

namespace traqpoint {

// Writes config + every parameter and buffer of `model` atomically. `metadata` is stored
// verbatim in the header (training step, data, ...).
void SaveModel(const std::filesystem::path& path, TraqPoint& model,
               const Json& metadata = Json::object());

// Builds a model from the config embedded in a TraqPoint model file and loads its weights.
// For a file with a registered state-dict reader (e.g. `.pth`), builds `traqpoint-b`.
TraqPoint LoadModel(const std::filesystem::path& path);

// Loads weights into an existing model (strict): throws naming the first tensor whose shape
// does not fit (with both shapes), or the missing / unexpected keys. Accepts TraqPoint model
// files and any extension with a registered reader.
void LoadWeights(TraqPoint& model, const std::filesystem::path& path);

// Reads the named tensors of a TraqPoint model file (CPU tensors).
std::map<std::string, torch::Tensor> ReadModelTensors(const std::filesystem::path& path);

struct LoadReport {
  std::vector<std::string> missing;     // model keys without a tensor
  std::vector<std::string> unexpected;  // tensors without a model key
  int loaded = 0;                       // keys copied
};

// By-name copy with shape checks (a shape mismatch always throws). strict: missing or
// unexpected keys throw too; otherwise they are reported. Dtypes are converted. Used by
// every loader, including the PyTorch checkpoint reader.
LoadReport LoadStateDictInto(torch::nn::Module& model,
                             const std::map<std::string, torch::Tensor>& tensors, bool strict,
                             const std::string& source = "state dict");

// A deeper copy of `from`: the same config with backbone.depths raised to `depths` (one
// entry per stage, none below the current depth). Every tensor of `from` is copied by name;
// the new ConvNeXt blocks are appended at the end of their stage with random weights drawn
// from `seed` and their layer scale (gamma) at the config's layer_scale_init (1e-6), so each
// is the identity but for that factor and the grown model computes what `from` computes (to
// about 1e-5 of the descriptors). Only a ConvNeXt backbone can grow this way: other
// backbones, other lengths, lower depths and no growth at all throw naming the --depths flag.
TraqPoint DeepenBackbone(TraqPoint& from, const std::vector<int>& depths, uint64_t seed = 0);

// Reader of a foreign state-dict file format, chosen by lower-case extension (".pth").
using StateDictReader =
    std::function<std::map<std::string, torch::Tensor>(const std::filesystem::path&)>;
void RegisterStateDictReader(const std::string& extension, StateDictReader reader);

// `--model` spec: "auto" (the shipped model, see ResolveAutoModel); a preset name ->
// random-init model of that preset (warns); a file -> that model; "PRESET:FILE" -> the
// preset's architecture with the file's weights (for .pth files); a .json config -> that
// architecture with random weights.
TraqPoint ResolveModel(const std::string& spec);

// `--device`: "cpu", "cuda" or "cuda:N". Throws a user error naming the flag for any other
// text, for "cuda" when this libtorch has no CUDA (torch::cuda::is_available() is false) and
// for a device index beyond torch::cuda::device_count().
torch::Device ParseDevice(const std::string& spec);

}  // namespace traqpoint
