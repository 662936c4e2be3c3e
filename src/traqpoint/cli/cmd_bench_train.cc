// `traqpoint bench train`: speed of one stage-2 and one stage-1 training step.
#include <algorithm>
#include <cstdio>
#include <memory>

#include "traqpoint/cli/command.h"
#include "traqpoint/train/trainer.h"
#include "traqpoint/util/files.h"

namespace traqpoint::cli {
namespace {

TRAQPOINT_COMMAND(
    "bench train", "Time a stage-2 step (cached descriptors) and a stage-1 step",
    [](CLI::App& app) {
      auto o = std::make_shared<BenchTrainOptions>();
      AddDeviceOption(app);
      auto json_out = std::make_shared<std::string>();
      app.add_option("--model", o->model, "preset or model file")->capture_default_str();
      app.add_option("--height", o->height, "image height")->capture_default_str();
      app.add_option("--width", o->width, "image width")->capture_default_str();
      app.add_option("--seq-len", o->seq_len, "frames per stage-2 sequence")->capture_default_str();
      app.add_option("--num-samples", o->num_samples, "keypoints per reference")
          ->capture_default_str();
      app.add_option("--max-matches", o->max_matches,
                     "stage-1 correspondences per pair (train-descriptor --max-matches)")
          ->capture_default_str();
      app.add_option("--iters", o->iters, "timed steps (median reported)")->capture_default_str();
      app.add_option("--warmup", o->warmup, "untimed steps first")->capture_default_str();
      app.add_option("--bn", o->bn,
                     "stage-2 BatchNorm: sequence (batch statistics) or frozen (running "
                     "statistics, as train-policy --bn frozen after the warm-up; also times the "
                     "NCHW detector as a baseline)")
          ->capture_default_str();
      app.add_flag("--profile", o->profile,
                   "print the ops with the most self time per timed step (libtorch profiler)");
      app.add_option("--json", *json_out, "also write the figures to this JSON file");
      return [=]() {
        const BenchTrainResult r = BenchTrain(*o);
        std::printf("model %s, %dx%d, threads as set by --threads\n", o->model.c_str(), o->height,
                    o->width);
        std::printf("stage 2 (%d frames, N=%d, cached descriptors): %.2f steps/s  forward %.1f ms"
                    "  reward %.1f ms  backward+update %.1f ms  (descriptor cache fill %.1f ms, "
                    "once per frame)\n",
                    o->seq_len, o->num_samples, r.stage2_steps_per_s, r.stage2_forward_ms,
                    r.stage2_reward_ms, r.stage2_backward_ms, r.stage2_descriptor_cache_ms);
        if (r.stage2_nchw_steps_per_s > 0)
          std::printf("stage 2 baseline (frozen BatchNorm, NCHW detector as before session 9): "
                      "%.2f steps/s  -> channels-last step %.2fx faster\n",
                      r.stage2_nchw_steps_per_s,
                      r.stage2_steps_per_s / r.stage2_nchw_steps_per_s);
        std::printf("stage 1 (1 pair, %lld matches): %.2f steps/s  forward %.1f ms  loss %.1f ms  "
                    "backward+update %.1f ms\n",
                    static_cast<long long>(r.stage1_matches), r.stage1_steps_per_s,
                    r.stage1_forward_ms, r.stage1_loss_ms, r.stage1_backward_ms);
        std::printf("stage 1 baseline (positives from the full M x M product, the loss before "
                    "session 7): %.2f steps/s  loss %.1f ms  backward+update %.1f ms  -> fused "
                    "step %.2fx faster\n",
                    r.stage1_baseline_steps_per_s, r.stage1_baseline_loss_ms,
                    r.stage1_baseline_backward_ms,
                    r.stage1_steps_per_s / std::max(r.stage1_baseline_steps_per_s, 1e-12));
        for (const auto* rows : {&r.stage2_profile, &r.stage1_profile}) {
          if (rows->empty()) continue;
          std::printf("\n%s: ops by self time per timed step\n",
                      rows == &r.stage2_profile ? "stage 2" : "stage 1");
          for (const auto& row : *rows)
            std::printf("  %9.1f ms %6lld x  %s\n", row.self_ms,
                        static_cast<long long>(row.calls), row.name.c_str());
        }
        if (!json_out->empty()) WriteTextAtomically(*json_out, r.ToJson().dump(2) + "\n");
        return 0;
      };
    });

}  // namespace
}  // namespace traqpoint::cli
