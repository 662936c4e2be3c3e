// The TraqPoint network: descriptor branch (backbone + deformable encoder + fusion +
// matchability) and keypoint branch (policy network), registered under the reference
// checkpoint names (`descriptor.*`, `detector.*`).
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "traqpoint/model/config.h"
#include "traqpoint/model/modules.h"

namespace traqpoint {

struct DenseOutput {
  torch::Tensor descriptors;   // [B,D,H/4,W/4] float, NOT L2-normalised
  torch::Tensor matchability;  // [B,1,H/4,W/4] in (0,1) (sigmoid applied)
};

// Every intermediate of the descriptor branch, for parity tests and diagnostics.
struct DescribeIntermediates {
  std::vector<torch::Tensor> backbone_levels;  // per backbone stage [B,C_l,H_l,W_l]; the last
                                               // stage has the final LayerNorm applied
  std::vector<torch::Tensor> srcs;             // per encoder level, after input_proj [B,d,H_l,W_l]
  std::vector<torch::Tensor> pos;              // sine position encoding per attended level
                                               // (without the level embedding)
  std::vector<std::pair<int64_t, int64_t>> spatial_shapes;  // (H_l, W_l) per attended level
                                               // (levels >= encoder.bypass_levels)
  std::vector<int64_t> level_start_index;      // offset of each level in encoder_out
  torch::Tensor encoder_out;                   // [B, sum_l H_l*W_l, d]
  DenseOutput dense;
};

// The descriptor branch (`descriptor.*`).
class DescriptorImpl : public torch::nn::Module {
 public:
  explicit DescriptorImpl(const ModelConfig& cfg);
  // rgb01: [B,3,H,W] in [0,1]. Resizes bicubically to a multiple of 16 (identity when it
  // already is), applies ImageNet normalisation, runs everything.
  // with_matchability = false skips the matchability head (inference does not use it);
  // dense.matchability is then undefined.
  DescribeIntermediates forward_debug(const torch::Tensor& rgb01, bool with_matchability = true);
  DenseOutput forward(const torch::Tensor& rgb01, bool with_matchability = true);

  torch::nn::ModuleList backbone;  // one element, `backbone.0` (as in the reference Joiner)
  torch::nn::ModuleList input_proj;
  DeformableTransformer transformer{nullptr};
  torch::nn::Sequential matchibility_head{nullptr};  // (sic) reference spelling

 private:
  ModelConfig cfg_;
  Backbone backbone0_{nullptr};
};
TORCH_MODULE(Descriptor);

class TraqPointImpl : public torch::nn::Module {
 public:
  explicit TraqPointImpl(const ModelConfig& cfg);  // random init; throws if !cfg.Check()

  // Dense descriptor map and matchability. rgb01: [B,3,H,W] float in [0,1], H,W % 32 == 0.
  DenseOutput Describe(const torch::Tensor& rgb01, bool with_matchability = true);
  // Same, with all intermediates (backbone levels, srcs, pos, encoder output).
  DescribeIntermediates DescribeDebug(const torch::Tensor& rgb01);
  // Detector logits [B,1,H,W] on the unnormalised [0,1] RGB. Train/eval mode of the module
  // decides BatchNorm behaviour (stage 2 trains in train mode).
  torch::Tensor DetectorLogits(const torch::Tensor& rgb01);

  const ModelConfig& config() const { return cfg_; }
  Descriptor descriptor() { return descriptor_; }
  Detector detector() { return detector_; }

  // Freezes (requires_grad=false) the descriptor branch, as in stage 2.
  void FreezeDescriptor(bool frozen = true);

 private:
  ModelConfig cfg_;
  Detector detector_{nullptr};
  Descriptor descriptor_{nullptr};
};
TORCH_MODULE(TraqPoint);

// Global log-softmax over all H*W pixels of each image: logits [B,1,H,W] -> [B,1,H,W]
// (the policy's log-probabilities used in stage 2).
torch::Tensor GlobalLogSoftmax(const torch::Tensor& logits);

// Throws unless rgb01 is a float [B,3,H,W] tensor with H and W multiples of 32.
void CheckModelInput(const torch::Tensor& rgb01);

// Number of distinct parameter values (tensors shared under two keys are counted once).
int64_t CountParameters(const torch::nn::Module& module);

// Every parameter and buffer by its state_dict name (both keys of a shared tensor appear).
std::vector<std::pair<std::string, torch::Tensor>> NamedStateTensors(
    const torch::nn::Module& module);

}  // namespace traqpoint
