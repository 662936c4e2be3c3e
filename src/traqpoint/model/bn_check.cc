// Train- vs eval-mode detector logits (see bn_check.h).
#include "traqpoint/model/bn_check.h"

#include <vector>

#include "traqpoint/util/check.h"

namespace traqpoint {

TrainEvalLogits DetectorLogitsTrainAndEval(TraqPoint model, const torch::Tensor& frames) {
  THROW_CHECK(frames.dim() == 4 && frames.size(1) == 3, "frames must be [F,3,H,W], got ",
              frames.sizes());
  torch::NoGradGuard no_grad;
  auto& det = *model->detector();
  std::vector<torch::Tensor> saved;
  for (auto& b : det.buffers()) saved.push_back(b.clone());
  std::vector<bool> modes;
  const auto modules = det.modules(/*include_self=*/true);
  for (const auto& m : modules) modes.push_back(m->is_training());
  TrainEvalLogits out;
  det.train();
  out.train = model->DetectorLogits(frames).select(0, 0);
  size_t j = 0;
  for (auto& b : det.buffers()) b.copy_(saved[j++]);  // the forward updated them
  det.eval();
  out.eval = model->DetectorLogits(frames.slice(0, 0, 1));
  for (size_t i = 0; i < modules.size(); ++i) modules[i]->train(modes[i]);
  return out;
}

}  // namespace traqpoint
