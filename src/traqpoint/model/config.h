// Model configuration: presets and JSON (de)serialisation. Torch-free.
#pragma once

#include <string>
#include <vector>

#include "traqpoint/util/json.h"

namespace traqpoint {

struct BackboneConfig {
  std::string type = "convnext";          // "convnext" (DINOv3-style) | "resnet50" | "resnet"
  std::vector<int> depths{3, 3, 27, 3};   // blocks per stage
  std::vector<int> dims{128, 256, 512, 1024};
  float layer_scale_init = 1e-6f;
};

struct EncoderConfig {
  int d_model = 256;
  int num_layers = 4;
  int num_heads = 8;
  int num_points = 8;
  int num_levels = 4;     // projected levels (backbone stages + extra coarser ones)
  // CPU presets: the finest `bypass_levels` levels skip the attention (their projection goes
  // straight into the stride-4 fusion), so the encoder attends over num_levels - bypass_levels
  // levels. The stride-4 level holds 3/4 of all tokens. 0 = the paper's network.
  int bypass_levels = 0;
  int ffn_dim = 1024;
  float dropout = 0.1f;
};

struct DetectorConfig {
  std::vector<int> block_dims{8, 16, 32, 64};
  int head_dim = 16;  // per-scale 1x1 conv width before concatenation
  // Ours: the logits are the mean of the network's logits on the input and on its copies
  // shifted by one pixel right, down and both (shifted back). The stride-2 pooling after the
  // full-resolution block makes a plain forward depend on the parity of an image's position:
  // shifting an image by 1 px moved the shipped detector's peaks where a 2 px shift did not.
  // Averaging the four phases removes that dependence. The full-resolution block runs once
  // (it is shift-equivariant); the pooled levels run four times.
  bool shift_average = false;
  // Ours, an inference setting carried by the file (0 = off, the reference): extraction
  // drops NMS peaks on edges of the map before top-k, DetectOptions::edge_ratio and
  // DetectOptions::edge_step.
  float edge_ratio = 0.0f;
  int edge_step = 1;
  // Ours, an inference setting carried by the file (0 = off, the reference): extraction moves
  // each keypoint to the corner point of the image's gradients in the (2w+1)^2 px window
  // around it, then samples its descriptor there (features/refine.h RefineKeypointsAtCorners).
  int corner_window = 0;
};

struct ModelConfig {
  std::string name = "traqpoint-b";
  BackboneConfig backbone;
  EncoderConfig encoder;
  DetectorConfig detector;
  int descriptor_dim = 256;  // = encoder.d_model

  void Check() const;  // throws naming the bad field
  Json ToJson() const;
  static ModelConfig FromJson(const Json& j);
  static ModelConfig Preset(const std::string& name);  // throws listing known presets
  static std::vector<std::string> PresetNames();
};

}  // namespace traqpoint
