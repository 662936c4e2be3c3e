// Reference checkpoint -> TraqPoint model: tensor conversion, name mapping, shape checks and
// architecture inference.
#include "traqpoint/model/name_map.h"

#include <algorithm>
#include <regex>
#include <set>
#include <sstream>

#include "traqpoint/model/model_io.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/log.h"

namespace traqpoint {
namespace {

torch::ScalarType ToTorchDtype(CheckpointDtype d) {
  switch (d) {
    case CheckpointDtype::kFloat32: return torch::kFloat32;
    case CheckpointDtype::kFloat64: return torch::kFloat64;
    case CheckpointDtype::kFloat16: return torch::kFloat16;
    case CheckpointDtype::kBFloat16: return torch::kBFloat16;
    case CheckpointDtype::kInt64: return torch::kInt64;
    case CheckpointDtype::kInt32: return torch::kInt32;
    case CheckpointDtype::kInt16: return torch::kInt16;
    case CheckpointDtype::kInt8: return torch::kInt8;
    case CheckpointDtype::kUInt8: return torch::kUInt8;
    case CheckpointDtype::kBool: return torch::kBool;
  }
  return torch::kFloat32;
}

std::string ShapeString(torch::IntArrayRef s) {
  std::ostringstream os;
  os << "[";
  for (size_t i = 0; i < s.size(); ++i) os << (i ? ", " : "") << s[i];
  os << "]";
  return os.str();
}

bool StartsWith(const std::string& s, const std::string& p) {
  return s.size() >= p.size() && s.compare(0, p.size(), p) == 0;
}

bool EndsWith(const std::string& s, const std::string& p) {
  return s.size() >= p.size() && s.compare(s.size() - p.size(), p.size(), p) == 0;
}

// Strips `prefix` from every key when all keys carry it.
bool StripCommonPrefix(std::vector<std::pair<std::string, torch::Tensor>>* sd,
                       const std::string& prefix) {
  if (sd->empty()) return false;
  for (const auto& [k, t] : *sd)
    if (!StartsWith(k, prefix)) return false;
  for (auto& [k, t] : *sd) k = k.substr(prefix.size());
  return true;
}

constexpr char kDino[] = "descriptor.backbone.0.dino.";

// Number of distinct integer values of `group` in keys matching `re` (e.g. stages.(\d+)).
int CountIndices(const std::map<std::string, torch::Tensor>& t, const std::regex& re) {
  std::set<int> seen;
  std::smatch m;
  for (const auto& [k, v] : t)
    if (std::regex_search(k, m, re)) seen.insert(std::stoi(m[1].str()));
  return seen.empty() ? 0 : *seen.rbegin() + 1;
}

const torch::Tensor& Need(const std::map<std::string, torch::Tensor>& t, const std::string& key,
                          const std::string& source) {
  const auto it = t.find(key);
  if (it == t.end())
    THROW_USER_ERROR(source, ": cannot infer the architecture, key '", key,
                     "' is missing (pass --config PRESET)");
  return it->second;
}

bool SameArchitecture(ModelConfig a, ModelConfig b) {
  a.name = b.name = "";
  a.backbone.layer_scale_init = b.backbone.layer_scale_init = 0;
  a.encoder.dropout = b.encoder.dropout = 0;
  return a.ToJson() == b.ToJson();
}

}  // namespace

std::vector<std::pair<std::string, torch::Tensor>> CheckpointToTorch(const PytorchCheckpoint& c) {
  std::map<const CheckpointStorage*, torch::Tensor> bases;
  std::vector<std::pair<std::string, torch::Tensor>> out;
  out.reserve(c.tensors.size());
  for (const auto& [name, t] : c.tensors) {
    const CheckpointStorage* s = t.storage.get();
    auto it = bases.find(s);
    if (it == bases.end()) {
      // One owning copy per storage; the mapping of the file can then be released.
      torch::Tensor base =
          torch::from_blob(const_cast<uint8_t*>(s->data), {s->numel},
                           torch::TensorOptions().dtype(ToTorchDtype(s->dtype)))
              .clone();
      it = bases.emplace(s, base).first;
    }
    out.emplace_back(name, it->second.as_strided(t.sizes, t.strides, t.storage_offset));
  }
  return out;
}

std::map<std::string, torch::Tensor> MapReferenceStateDict(
    const std::vector<std::pair<std::string, torch::Tensor>>& reference, NameMapReport* report) {
  NameMapReport local;
  NameMapReport& r = report ? *report : local;
  std::vector<std::pair<std::string, torch::Tensor>> sd = reference;
  // Wrappers some trainers write ({"state_dict": ...}, {"model": ...}, next to an optimizer):
  // when no key is at a known root, keep the wrapped level's tensors only.
  auto known_root = [](const std::string& k) {
    for (const char* p : {"descriptor.", "detector.", "module.", "downsample_layers.", "stages.",
                          "norms.", "norm."})
      if (StartsWith(k, p)) return true;
    return false;
  };
  if (std::none_of(sd.begin(), sd.end(), [&](const auto& kv) { return known_root(kv.first); })) {
    for (const std::string wrapper : {"state_dict.", "model.", "net."}) {
      std::vector<std::pair<std::string, torch::Tensor>> inner;
      for (const auto& kv : sd)
        if (StartsWith(kv.first, wrapper)) inner.push_back(kv);
      if (inner.empty()) continue;
      for (const auto& kv : sd)
        if (!StartsWith(kv.first, wrapper)) r.dropped.push_back(kv.first);
      sd = inner;
      StripCommonPrefix(&sd, wrapper);
      r.stripped_prefix += wrapper;
      break;
    }
  }
  if (StripCommonPrefix(&sd, "module.")) r.stripped_prefix += "module.";

  // A bare DINOv3 ConvNeXt file (the backbone's own pretrained weights).
  bool bare = !sd.empty();
  for (const auto& [k, t] : sd)
    bare = bare && (StartsWith(k, "downsample_layers.") || StartsWith(k, "stages.") ||
                    StartsWith(k, "norms.") || StartsWith(k, "norm."));
  if (bare) {
    for (auto& [k, t] : sd) k = kDino + k;
    r.bare_dinov3_backbone = true;
  }

  std::map<std::string, torch::Tensor> out;
  for (auto& [k, t] : sd) out[k] = t;

  // dino.norm == dino.norms.<last>: fill whichever is absent.
  const int num_norms = CountIndices(out, std::regex(R"(backbone\.0\.dino\.norms\.(\d+)\.)"));
  if (out.count(std::string(kDino) + "norm.weight") || num_norms > 0) {
    // With a single key present we cannot know the stage count from norms; use the stages.
    const int stages = CountIndices(out, std::regex(R"(backbone\.0\.dino\.stages\.(\d+)\.)"));
    const std::string last = std::string(kDino) + "norms." + std::to_string(stages - 1) + ".";
    for (const std::string p : {"weight", "bias"}) {
      const std::string a = std::string(kDino) + "norm." + p, b = last + p;
      if (out.count(a) && !out.count(b) && stages > 0) {
        out[b] = out[a];
        r.filled.push_back(b);
      } else if (out.count(b) && !out.count(a)) {
        out[a] = out[b];
        r.filled.push_back(a);
      } else if (out.count(a) && out.count(b) && !torch::equal(out[a], out[b])) {
        LogWarn("checkpoint: '" + a + "' and '" + b +
                "' differ although the reference stores one tensor; using '" + a + "'");
        out[b] = out[a];
      }
    }
  }
  return out;
}

void CheckStateDictShapes(const torch::nn::Module& model,
                          const std::map<std::string, torch::Tensor>& tensors, bool strict,
                          const std::string& source) {
  std::vector<std::string> missing;
  std::set<std::string> ours;
  for (const auto& [name, t] : NamedStateTensors(model)) {
    ours.insert(name);
    const auto it = tensors.find(name);
    if (it == tensors.end()) {
      if (!EndsWith(name, "num_batches_tracked")) missing.push_back(name);
      continue;
    }
    if (it->second.sizes() != t.sizes())
      THROW_USER_ERROR(source, ": shape mismatch for '", name, "': checkpoint has ",
                       ShapeString(it->second.sizes()), ", the model expects ",
                       ShapeString(t.sizes()));
  }
  if (!strict) return;
  std::vector<std::string> unexpected;
  for (const auto& [name, t] : tensors)
    if (!ours.count(name)) unexpected.push_back(name);
  auto list = [](const std::vector<std::string>& v) {
    std::ostringstream os;
    for (size_t i = 0; i < v.size() && i < 5; ++i) os << (i ? ", " : "") << "'" << v[i] << "'";
    if (v.size() > 5) os << " and " << v.size() - 5 << " more";
    return os.str();
  };
  if (!missing.empty())
    THROW_USER_ERROR(source, ": ", missing.size(), " model tensors are missing from the "
                     "checkpoint: ", list(missing), " (wrong --config?)");
  if (!unexpected.empty())
    THROW_USER_ERROR(source, ": ", unexpected.size(), " checkpoint tensors have no place in the "
                     "model: ", list(unexpected), " (wrong --config?)");
}

ModelConfig ReferenceReducedConfig() {
  ModelConfig c;
  c.name = "reference-reduced";
  c.backbone.dims = {16, 32, 64, 128};
  c.backbone.depths = {1, 1, 1, 1};
  c.encoder.num_layers = 2;
  return c;
}

ModelConfig InferConfigFromStateDict(const std::map<std::string, torch::Tensor>& t,
                                     const std::string& source) {
  ModelConfig c;
  c.name = "inferred";
  const std::string dino = kDino;
  if (!t.count(dino + "downsample_layers.0.0.weight")) {
    bool resnet = false;
    for (const auto& [k, v] : t) resnet = resnet || StartsWith(k, "descriptor.backbone.0.body.");
    THROW_USER_ERROR(source, ": cannot infer the architecture of ",
                     resnet ? "a ResNet-backbone" : "this", " checkpoint from its shapes; pass "
                     "--config PRESET (", [] {
                       std::string s;
                       for (const auto& n : ModelConfig::PresetNames()) s += (s.empty() ? "" : ", ") + n;
                       return s;
                     }(), ")");
  }
  const int stages = CountIndices(t, std::regex(R"(backbone\.0\.dino\.downsample_layers\.(\d+)\.)"));
  c.backbone.dims.clear();
  c.backbone.depths.clear();
  for (int i = 0; i < stages; ++i) {
    const std::string key = dino + "downsample_layers." + std::to_string(i) +
                            (i == 0 ? ".0.weight" : ".1.weight");
    c.backbone.dims.push_back(static_cast<int>(Need(t, key, source).size(0)));
    c.backbone.depths.push_back(CountIndices(
        t, std::regex("backbone\\.0\\.dino\\.stages\\." + std::to_string(i) + "\\.(\\d+)\\.")));
  }
  auto& e = c.encoder;
  const torch::Tensor& level_embed = Need(t, "descriptor.transformer.level_embed", source);
  // input_proj.N holds every level; the level embedding only the attended ones.
  const int projected = CountIndices(t, std::regex(R"(descriptor\.input_proj\.(\d+)\.)"));
  const int attended = static_cast<int>(level_embed.size(0));
  e.num_levels = std::max(projected, attended);
  e.bypass_levels = e.num_levels - attended;
  e.d_model = static_cast<int>(level_embed.size(1));
  c.descriptor_dim = e.d_model;
  e.num_layers = CountIndices(t, std::regex(R"(transformer\.encoder\.layers\.(\d+)\.)"));
  if (e.num_layers > 0) {
    const std::string l0 = "descriptor.transformer.encoder.layers.0.";
    e.ffn_dim = static_cast<int>(Need(t, l0 + "linear1.weight", source).size(0));
    const int64_t hlp = Need(t, l0 + "self_attn.attention_weights.weight", source).size(0);
    e.num_heads = hlp % (8 * attended) == 0 ? 8 : 4;
    if (hlp % (e.num_heads * attended) != 0)
      THROW_USER_ERROR(source, ": cannot split attention_weights rows (", hlp,
                       ") into heads x levels x points; pass --config");
    e.num_points = static_cast<int>(hlp / (e.num_heads * attended));
  }
  const std::string det = "detector.";
  c.detector.block_dims = {
      static_cast<int>(Need(t, det + "block1.conv1.weight", source).size(0)),
      static_cast<int>(Need(t, det + "block2.conv1.weight", source).size(0)),
      static_cast<int>(Need(t, det + "block3.conv1.weight", source).size(0)),
      static_cast<int>(Need(t, det + "block4.conv1.weight", source).size(0))};
  c.detector.head_dim = static_cast<int>(Need(t, det + "conv1.weight", source).size(0));
  // Only heads * points is visible: a preset matches when its own head count fits too.
  std::vector<ModelConfig> known;
  for (const auto& name : ModelConfig::PresetNames()) known.push_back(ModelConfig::Preset(name));
  known.push_back(ReferenceReducedConfig());
  const int heads_times_points = e.num_heads * e.num_points;
  for (const ModelConfig& p : known) {
    ModelConfig q = c;
    q.encoder.num_heads = p.encoder.num_heads;
    q.encoder.num_points = heads_times_points / std::max(1, p.encoder.num_heads);
    if (q.encoder.num_heads * q.encoder.num_points == heads_times_points &&
        SameArchitecture(p, q))
      return p;
  }
  c.Check();
  return c;
}

std::map<std::string, torch::Tensor> ReadReferenceStateDict(const std::filesystem::path& path,
                                                            NameMapReport* report) {
  const PytorchCheckpoint ckpt = ReadPytorchCheckpoint(path);
  NameMapReport local;
  NameMapReport& r = report ? *report : local;
  for (const auto& [k, v] : ckpt.others) r.ignored_others.push_back(k + " = " + v);
  return MapReferenceStateDict(CheckpointToTorch(ckpt), &r);
}

namespace {

void LoadMapped(TraqPoint& model, const std::map<std::string, torch::Tensor>& tensors,
                const NameMapReport& r, const std::string& source) {
  const bool strict = !r.bare_dinov3_backbone;
  CheckStateDictShapes(*model, tensors, strict, source);
  // Only keys the model holds are copied: the model keeps its own num_batches_tracked when the
  // file has none (older torch versions).
  std::map<std::string, torch::Tensor> present;
  for (const auto& [name, t] : NamedStateTensors(*model)) {
    const auto it = tensors.find(name);
    if (it != tensors.end()) present[name] = it->second;
  }
  LoadStateDictInto(*model, present, /*strict=*/false, source);
  if (r.bare_dinov3_backbone)
    LogWarn(source + ": only the backbone was loaded; the encoder, heads and detector are random");
}

}  // namespace

void LoadReferenceWeights(TraqPoint& model, const std::filesystem::path& path,
                          NameMapReport* report) {
  NameMapReport local;
  NameMapReport& r = report ? *report : local;
  const auto tensors = ReadReferenceStateDict(path, &r);
  LoadMapped(model, tensors, r, path.string());
}

TraqPoint LoadReferenceCheckpoint(const std::filesystem::path& path,
                                  const std::optional<ModelConfig>& config,
                                  NameMapReport* report) {
  NameMapReport local;
  NameMapReport& r = report ? *report : local;
  const std::map<std::string, torch::Tensor> tensors = ReadReferenceStateDict(path, &r);
  const std::string source = path.string();
  ModelConfig cfg;
  if (config) {
    cfg = *config;
  } else if (r.bare_dinov3_backbone) {
    THROW_USER_ERROR(source, ": a bare DINOv3 backbone file has no transformer or detector; "
                     "pass --config PRESET to choose the rest of the architecture");
  } else {
    cfg = InferConfigFromStateDict(tensors, source);
  }
  TraqPoint model(cfg);
  LoadMapped(model, tensors, r, source);
  return model;
}

}  // namespace traqpoint
