// Model presets, validation and JSON (de)serialisation.
#include "traqpoint/model/config.h"

#include <cmath>
#include <map>
#include <sstream>

#include "traqpoint/util/check.h"

namespace traqpoint {
namespace {

std::string Join(const std::vector<std::string>& v) {
  std::ostringstream os;
  for (size_t i = 0; i < v.size(); ++i) os << (i ? ", " : "") << v[i];
  return os.str();
}

// DESIGN.md section 1: DINOv3 ConvNeXt-Base + 4-level deformable encoder (d_model 256).
ModelConfig PresetB() { return ModelConfig{}; }

// RDD's original backbone: ResNet-50 layers 1-4 (strides 4..32) + one extra 3x3 stride-2
// level (stride 64) = 5 encoder levels.
ModelConfig PresetBResNet50() {
  ModelConfig c;
  c.name = "traqpoint-b-resnet50";
  c.backbone.type = "resnet50";
  c.backbone.depths = {3, 4, 6, 3};
  c.backbone.dims = {256, 512, 1024, 2048};
  c.encoder.num_levels = 5;
  return c;
}

// CPU presets: same structure at reduced widths/depths, sized by measurement at 640x480 on
// 2 threads (docs/model.md, `traqpoint bench extract`). The stride-4 level holds 3/4 of the
// tokens, so it bypasses the attention (its projection goes straight into the fusion).
ModelConfig PresetS() {
  ModelConfig c;
  c.name = "traqpoint-s";
  c.backbone.depths = {1, 1, 1, 1};
  c.backbone.dims = {16, 32, 64, 128};
  c.encoder.d_model = 64;
  c.encoder.num_layers = 1;
  c.encoder.num_heads = 4;
  c.encoder.num_points = 4;
  c.encoder.num_levels = 4;
  c.encoder.bypass_levels = 1;  // attention over strides 8, 16, 32
  c.encoder.ffn_dim = 128;
  c.detector.block_dims = {4, 8, 16, 32};
  c.detector.head_dim = 8;
  c.descriptor_dim = 64;
  return c;
}

// Smaller still: attention over strides 16 and 32 only.
ModelConfig PresetT() {
  ModelConfig c = PresetS();
  c.name = "traqpoint-t";
  c.encoder.bypass_levels = 2;
  return c;
}

const std::map<std::string, ModelConfig (*)()>& Presets() {
  static const std::map<std::string, ModelConfig (*)()> presets = {
      {"traqpoint-b", &PresetB},
      {"traqpoint-b-resnet50", &PresetBResNet50},
      {"traqpoint-s", &PresetS},
      {"traqpoint-t", &PresetT},
  };
  return presets;
}

template <typename T>
void Get(const Json& j, const char* key, T* out) {
  if (j.contains(key)) {
    try {
      *out = j.at(key).get<T>();
    } catch (const std::exception& e) {
      THROW_USER_ERROR("model config: bad value for '", key, "': ", e.what());
    }
  }
}

}  // namespace

void ModelConfig::Check() const {
  const auto& b = backbone;
  if (b.type != "convnext" && b.type != "resnet50" && b.type != "resnet")
    THROW_USER_ERROR("model config '", name, "': backbone.type must be convnext, resnet50 or ",
                     "resnet, got '", b.type, "'");
  if (b.dims.empty() || b.dims.size() != b.depths.size() || b.dims.size() > 4)
    THROW_USER_ERROR("model config '", name, "': backbone.dims and backbone.depths need the ",
                     "same length (1..4), got ", b.dims.size(), " and ", b.depths.size());
  for (size_t i = 0; i < b.dims.size(); ++i) {
    if (b.dims[i] <= 0 || b.depths[i] <= 0)
      THROW_USER_ERROR("model config '", name, "': backbone.dims/depths must be positive");
    if (b.type != "convnext" && b.dims[i] % 4 != 0)
      THROW_USER_ERROR("model config '", name, "': resnet backbone.dims must be multiples of 4");
  }
  const auto& e = encoder;
  if (e.d_model <= 0 || e.d_model % 32 != 0)
    THROW_USER_ERROR("model config '", name, "': encoder.d_model must be a positive multiple ",
                     "of 32 (GroupNorm(32)), got ", e.d_model);
  if (e.num_heads <= 0 || e.d_model % e.num_heads != 0)
    THROW_USER_ERROR("model config '", name, "': encoder.num_heads must divide d_model");
  if (e.num_layers < 0 || e.num_points <= 0 || e.ffn_dim <= 0)
    THROW_USER_ERROR("model config '", name, "': encoder.num_layers/num_points/ffn_dim invalid");
  if (e.num_levels < int(b.dims.size()) || e.num_levels > int(b.dims.size()) + 2)
    THROW_USER_ERROR("model config '", name, "': encoder.num_levels (", e.num_levels,
                     ") must be the backbone stage count (", b.dims.size(), ") plus 0..2 extra");
  if (e.bypass_levels < 0 || e.bypass_levels >= e.num_levels)
    THROW_USER_ERROR("model config '", name, "': encoder.bypass_levels must be in [0, ",
                     "num_levels), got ", e.bypass_levels);
  if (e.dropout < 0.f || e.dropout >= 1.f)
    THROW_USER_ERROR("model config '", name, "': encoder.dropout must be in [0,1)");
  if (descriptor_dim != e.d_model)
    THROW_USER_ERROR("model config '", name, "': descriptor_dim (", descriptor_dim,
                     ") must equal encoder.d_model (", e.d_model, ")");
  if (descriptor_dim % 4 != 0)
    THROW_USER_ERROR("model config '", name, "': descriptor_dim must be a multiple of 4");
  if (detector.block_dims.size() != 4)
    THROW_USER_ERROR("model config '", name, "': detector.block_dims needs 4 entries");
  for (int d : detector.block_dims)
    if (d <= 0) THROW_USER_ERROR("model config '", name, "': detector.block_dims must be > 0");
  if (detector.head_dim <= 0)
    THROW_USER_ERROR("model config '", name, "': detector.head_dim must be > 0");
  if (!(detector.edge_ratio == 0.0f ||
        (detector.edge_ratio >= 1.0f && std::isfinite(detector.edge_ratio))))
    THROW_USER_ERROR("model config '", name,
                     "': detector.edge_ratio must be 0 (off) or a finite value >= 1, got ",
                     detector.edge_ratio);
  if (detector.edge_step < 1)
    THROW_USER_ERROR("model config '", name, "': detector.edge_step must be >= 1, got ",
                     detector.edge_step);
  if (detector.corner_window < 0 || detector.corner_window > 8)
    THROW_USER_ERROR("model config '", name, "': detector.corner_window must be in [0, 8], got ",
                     detector.corner_window);
}

Json ModelConfig::ToJson() const {
  Json j;
  j["name"] = name;
  j["backbone"] = {{"type", backbone.type},
                   {"depths", backbone.depths},
                   {"dims", backbone.dims},
                   {"layer_scale_init", backbone.layer_scale_init}};
  j["encoder"] = {{"d_model", encoder.d_model},     {"num_layers", encoder.num_layers},
                  {"num_heads", encoder.num_heads}, {"num_points", encoder.num_points},
                  {"num_levels", encoder.num_levels}, {"ffn_dim", encoder.ffn_dim},
                  {"bypass_levels", encoder.bypass_levels},
                  {"dropout", encoder.dropout}};
  j["detector"] = {{"block_dims", detector.block_dims}, {"head_dim", detector.head_dim}};
  // Only when on, so the configs of earlier files and runs stay as they were.
  if (detector.shift_average) j["detector"]["shift_average"] = true;
  if (detector.edge_ratio != 0.0f) {
    j["detector"]["edge_ratio"] = detector.edge_ratio;
    j["detector"]["edge_step"] = detector.edge_step;
  }
  if (detector.corner_window != 0) j["detector"]["corner_window"] = detector.corner_window;
  j["descriptor_dim"] = descriptor_dim;
  return j;
}

ModelConfig ModelConfig::FromJson(const Json& j) {
  if (!j.is_object()) THROW_USER_ERROR("model config: expected a JSON object");
  ModelConfig c;
  // A config naming a preset starts from it, so partial configs stay meaningful.
  if (j.contains("name") && j["name"].is_string() && Presets().count(j["name"].get<std::string>()))
    c = Preset(j["name"].get<std::string>());
  Get(j, "name", &c.name);
  if (j.contains("backbone")) {
    const Json& b = j["backbone"];
    Get(b, "type", &c.backbone.type);
    Get(b, "depths", &c.backbone.depths);
    Get(b, "dims", &c.backbone.dims);
    Get(b, "layer_scale_init", &c.backbone.layer_scale_init);
  }
  if (j.contains("encoder")) {
    const Json& e = j["encoder"];
    Get(e, "d_model", &c.encoder.d_model);
    Get(e, "num_layers", &c.encoder.num_layers);
    Get(e, "num_heads", &c.encoder.num_heads);
    Get(e, "num_points", &c.encoder.num_points);
    Get(e, "num_levels", &c.encoder.num_levels);
    Get(e, "ffn_dim", &c.encoder.ffn_dim);
    Get(e, "bypass_levels", &c.encoder.bypass_levels);
    Get(e, "dropout", &c.encoder.dropout);
  }
  if (j.contains("detector")) {
    Get(j["detector"], "block_dims", &c.detector.block_dims);
    Get(j["detector"], "head_dim", &c.detector.head_dim);
    Get(j["detector"], "shift_average", &c.detector.shift_average);
    Get(j["detector"], "edge_ratio", &c.detector.edge_ratio);
    Get(j["detector"], "edge_step", &c.detector.edge_step);
    Get(j["detector"], "corner_window", &c.detector.corner_window);
  }
  Get(j, "descriptor_dim", &c.descriptor_dim);
  c.Check();
  return c;
}

ModelConfig ModelConfig::Preset(const std::string& name) {
  const auto it = Presets().find(name);
  if (it == Presets().end())
    THROW_USER_ERROR("unknown model preset '", name, "' (known: ", Join(PresetNames()), ")");
  return it->second();
}

std::vector<std::string> ModelConfig::PresetNames() {
  std::vector<std::string> names;
  for (const auto& kv : Presets()) names.push_back(kv.first);
  return names;
}

}  // namespace traqpoint
