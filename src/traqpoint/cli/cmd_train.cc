// `traqpoint train-policy` (stage 2) and `traqpoint train-descriptor` (stage 1): options only;
// the loops live in train/trainer.h.
#include <cstdio>
#include <memory>

#include "traqpoint/cli/command.h"
#include "traqpoint/train/trainer.h"
#include "traqpoint/util/check.h"

namespace traqpoint::cli {
namespace {

void AddCommon(CLI::App& app, TrainCommonOptions* c) {
  AddDeviceOption(app);  // the forward and backward passes; the rest stays on the CPU
  app.add_option("--data", c->data, "generated scenes root (make-scenes output)");
  app.add_option("--index", c->index, "training index JSON (make-sequences output)");
  app.add_option("--init", c->init, "initial model: model file, preset name or PRESET:FILE")
      ->required();
  app.add_option("--out", c->out, "run folder (config, metrics, curves, checkpoints, model)")
      ->required();
  app.add_option("--steps", c->steps, "total optimiser steps")->capture_default_str();
  app.add_option("--batch", c->batch, "samples per step over all processes")
      ->capture_default_str();
  app.add_option("--height", c->height, "training height (px)")->capture_default_str();
  app.add_option("--width", c->width, "training width (px)")->capture_default_str();
  app.add_option("--lr", c->lr, "AdamW peak learning rate")->capture_default_str();
  app.add_option("--lr-min", c->lr_min, "cosine schedule end")->capture_default_str();
  app.add_option("--weight-decay", c->weight_decay, "AdamW weight decay")->capture_default_str();
  app.add_option("--grad-clip", c->grad_clip, "max gradient norm")->capture_default_str();
  app.add_option("--seed", c->seed, "data order, augmentation and sampling seed")
      ->capture_default_str();
  app.add_option("--log-every", c->log_every, "metrics row and plots every K steps")
      ->capture_default_str();
  app.add_option("--ckpt-every", c->ckpt_every, "checkpoint every K steps")
      ->capture_default_str();
  app.add_option("--max-nan-steps", c->max_nan_steps,
                 "stop after this many non-finite steps in a row")
      ->capture_default_str();
  app.add_option("--stop-at-step", c->stop_at_step,
                 "pause once this many steps are done (checkpoint, no model.tqp); continue "
                 "later with --resume (0 = run to --steps)")
      ->capture_default_str();
  app.add_flag("--resume", c->resume, "continue the run in --out from its last checkpoint");
  app.add_flag("!--no-augment", c->augment, "no photometric augmentation");
  app.add_option("--workers", c->workers, "data loader threads")->capture_default_str();
  app.add_option("--min-overlap", c->min_overlap, "--data: min overlap of the index")
      ->capture_default_str();
  app.add_option("--max-overlap", c->max_overlap, "--data: max overlap of the index")
      ->capture_default_str();
  app.add_option("--world-size", c->world_size, "data-parallel processes (env WORLD_SIZE)")
      ->capture_default_str();
  app.add_option("--rank", c->rank, "this process (env RANK)")->capture_default_str();
  app.add_option("--init-method", c->init_method,
                 "file:///shared/file or tcp://host:port (env MASTER_ADDR/MASTER_PORT)");
  // Test hooks (hidden): make the loss of some steps NaN.
  app.add_option("--debug-nan-at-step", c->debug_nan_at_step)->group("");
  app.add_option("--debug-nan-repeat", c->debug_nan_repeat)->group("");
  app.add_option("--debug-exit-at-step", c->debug_exit_at_step)->group("");
  app.add_option("--debug-signal-at-step", c->debug_signal_at_step)->group("");
}

int Report(const TrainSummary& s, const TrainCommonOptions& c, int max_nan) {
  if (s.stopped_on_nan) {
    std::fprintf(stderr,
                 "error: stopped at step %lld: %d non-finite losses in a row (--max-nan-steps "
                 "%d); the last checkpoint in %s is from before them\n",
                 static_cast<long long>(s.steps_done), max_nan, max_nan, c.out.c_str());
    return 3;
  }
  if (s.paused && c.rank == 0) {
    std::printf("paused after step %lld of %lld (--stop-at-step); continue with the same "
                "options and --resume: %s\n",
                static_cast<long long>(s.steps_done), static_cast<long long>(c.steps),
                c.out.c_str());
    return 0;
  }
  if (c.rank == 0) {
    std::printf("trained %lld steps in %.1f s (%lld skipped non-finite); model: %s/model.tqp\n",
                static_cast<long long>(s.steps_done), s.seconds,
                static_cast<long long>(s.nan_steps), c.out.c_str());
  }
  return 0;
}

TRAQPOINT_COMMAND(
    "train-policy", "Stage 2: train the detector with track-aware policy gradients",
    [](CLI::App& app) {
      auto o = std::make_shared<TrainPolicyOptions>();
      o->common.steps = 1000;
      AddCommon(app, &o->common);
      app.add_option("--seq-len", o->seq_len, "frames per sequence (2 = pairwise ablation)")
          ->capture_default_str();
      app.add_option("--num-samples", o->num_samples, "keypoints sampled per reference frame")
          ->capture_default_str();
      app.add_option("--reward", o->reward, "track | match")->capture_default_str();
      app.add_flag("--no-rank-reward", o->no_rank_reward, "ablation: no rank reward");
      app.add_flag("--no-dist-reward", o->no_dist_reward, "ablation: no distinctiveness reward");
      app.add_flag("--supervised-only", o->supervised_only,
                   "baseline: FAST-supervised detector, no RL");
      app.add_flag("--warmup-bce", o->warmup_bce, "BCE warm-up loss instead of MSE");
      app.add_option("--credit", o->credit,
                     "REINFORCE credit: set (paper: R(A) x sum log p) | set-loo (set reward, "
                     "leave-one-out baseline over --set-samples action sets per sequence) | "
                     "point (R_i minus the "
                     "batch mean, per sample) | point-mean (the same averaged over the samples) "
                     "| covisible (point-mean crediting only points that stay in some target's "
                     "view)")
          ->capture_default_str();
      app.add_option("--set-samples", o->set_samples,
                     "action sets drawn per sequence with --credit set-loo (>= 2)")
          ->capture_default_str();
      app.add_option("--warmup-floor", o->warmup_floor,
                     "the FAST warm-up weight never drops below this (0 = the paper's 10 -> 0 "
                     "over the first 10% of steps)")
          ->capture_default_str();
      app.add_option("--warmup-sigma", o->warmup_sigma,
                     "blur of the FAST warm-up target, px (reference: 2; smaller = a sharper "
                     "map whose maxima sit on the corner)")
          ->capture_default_str();
      app.add_flag("--warmup-cells", o->warmup_cells,
                   "warm-up as a softmax over each 8x8 cell's pixels plus 'no corner' (ours, "
                   "after SuperPoint) instead of the regression to the blurred FAST map");
      app.add_option("--warmup-cells-mix", o->warmup_cells_mix,
                     "add this weight x the cell-wise loss of --warmup-cells to the regression "
                     "to the blurred FAST map (ours; 0 = off)")
          ->capture_default_str();
      app.add_option("--warmup-repeat-radius", o->warmup_repeat_radius,
                     "warm up on the FAST corners re-detected within this many px in the "
                     "sequence's other frames where depth and pose put them in view (ours; 0 = "
                     "every corner, the reference)")
          ->capture_default_str();
      app.add_option("--consistency-weight", o->consistency_weight,
                     "adds this weight x a cross-view term to the warm-up: the reference "
                     "frame's cell-wise detector softmax against the other frames' maps warped "
                     "by ground-truth depth and pose (ours; 0 = off)")
          ->capture_default_str();
      app.add_option("--entropy-scale", o->entropy_scale,
                     "multiplies the entropy weight, 0.015 -> 0.005 linearly over the run "
                     "(reference schedule)")
          ->capture_default_str();
      app.add_option("--grid-logp", o->grid_logp,
                     "log-probability of a grid sample: global (paper: the global log-softmax) "
                     "| local (its cell's log-softmax, the distribution it was drawn from)")
          ->capture_default_str();
      app.add_flag("--reset-detector", o->reset_detector,
                   "re-initialise the keypoint branch (seeded by --seed) and keep only the "
                   "descriptor of --init");
      app.add_option("--detector-dims", o->detector_dims,
                     "with --reset-detector: the new keypoint branch's 4 block widths, e.g. "
                     "4,16,32,64 (default: --init's)")
          ->delimiter(',');
      app.add_option("--detector-head", o->detector_head,
                     "with --reset-detector: the new keypoint branch's per-scale head width "
                     "(default: --init's)");
      app.add_option("--rank-patch", o->rank_patch,
                     "rank reward patch (px); 0 = 60 px at 480 px scaled with --height")
          ->capture_default_str();
      app.add_option("--redetect-radius", o->redetect_radius,
                     "our re-detection rank term (not the paper's): a frame's rank score is "
                     "1 - d/R for the distance d (px) from the projection to the nearest of the "
                     "target map's strongest NMS maxima, 0 beyond R (0 = the reference's patch "
                     "rank)")
          ->capture_default_str();
      app.add_option("--redetect-topk", o->redetect_topk,
                     "with --redetect-radius: maxima kept per target map (0 = --num-samples)")
          ->capture_default_str();
      app.add_option("--rank-gate", o->rank_gate,
                     "which (point, frame) pairs earn the rank term: visible (the reference: "
                     "in view, consistent depth and the descriptor check) | in-view (ours: "
                     "without the descriptor check, so the detector's term does not wait on "
                     "the descriptor)")
          ->capture_default_str();
      app.add_option("--reward-aggregation", o->reward_aggregation,
                     "reference (R_i over the frames where the point is in view, a failed "
                     "frame counting 0: the track term) | paper (R_i over the frames where it "
                     "is visible)")
          ->capture_default_str();
      app.add_option("--bn", o->bn,
                     "detector BatchNorm: sequence (train mode over each sequence's frames) | "
                     "frozen (running statistics after the warm-up: RL sees the extraction map)")
          ->capture_default_str();
      app.add_option("--pretrain-steps", o->pretrain_steps,
                     "steps of FAST supervision alone before the paper's schedule (which then "
                     "runs over the remaining steps)")
          ->capture_default_str();
      app.add_option("--desc-cache", o->desc_cache,
                     "folder caching the frozen descriptors on disk (per model and size)");
      return [o]() { return Report(TrainPolicy(*o), o->common, o->common.max_nan_steps); };
    });

TRAQPOINT_COMMAND(
    "train-descriptor", "Stage 1: train the descriptor branch on pairs with depth and pose",
    [](CLI::App& app) {
      auto o = std::make_shared<TrainDescriptorOptions>();
      AddCommon(app, &o->common);
      app.add_option("--min-correspondences", o->min_correspondences,
                     "pairs with fewer ground-truth matches are skipped")
          ->capture_default_str();
      app.add_option("--max-matches", o->max_matches, "correspondences kept per pair")
          ->capture_default_str();
      app.add_option("--homography-fraction", o->homography_fraction,
                     "share of pairs replaced by warped, relit photo crops (correspondences "
                     "from the homography; 0 = generated scenes only)")
          ->capture_default_str();
      auto* level = app.add_option_function<std::vector<double>>(
          "--homography-level",
          [o](const std::vector<double>& v) {
            o->homography_level_min = v[0];
            o->homography_level_max = v[1];
          },
          "MIN MAX viewpoint difficulty of the warped pairs, in (0, 1] (default 0.2 1)");
      level->expected(2);
      app.add_option("--homography-packages", o->homography_packages,
                     "Debian packages whose photos are warped (default: every known one)");
      app.add_option("--homography-photos", o->homography_dirs,
                     "extra folders of photos to warp");
      app.add_option("--homography-holdout", o->homography_holdout,
                     "photos directly in these folders are never warped (default: the "
                     "demo's /usr/share/backgrounds)")
          ->capture_default_str();
      app.add_option("--local-negatives", o->local_negatives,
                     "ours: each match also competes with the 8 cells this many cells around "
                     "it (0 = the reference's loss)")
          ->capture_default_str();
      return [o]() { return Report(TrainDescriptor(*o), o->common, o->common.max_nan_steps); };
    });

}  // namespace
}  // namespace traqpoint::cli
