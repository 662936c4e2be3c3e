// How far train-mode BatchNorm changes the detector map: the logits of a sequence's first
// frame with batch statistics over the sequence (what stage 2 optimises with --bn sequence)
// and with the running statistics (what extraction computes).
#pragma once

#include <torch/torch.h>

#include "traqpoint/model/traqpoint.h"

namespace traqpoint {

struct TrainEvalLogits {
  torch::Tensor train;  // [1,H,W] frame 0, train-mode BatchNorm over all frames
  torch::Tensor eval;   // [1,1,H,W] frame 0 alone, running statistics
};

// frames [F,3,H,W], H and W multiples of 32. No gradient; the running statistics and every
// module's train/eval mode are left as they were.
TrainEvalLogits DetectorLogitsTrainAndEval(TraqPoint model, const torch::Tensor& frames);

}  // namespace traqpoint
