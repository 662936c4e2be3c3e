// The training loops behind `traqpoint train-policy` (stage 2) and `traqpoint
// train-descriptor` (stage 1): data, run folder, AdamW + cosine schedule, NaN skipping,
// atomic checkpoints and resume, data parallelism. Torch-free so the CLI stays cheap.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "traqpoint/util/json.h"

namespace traqpoint {

// Options shared by both stages.
struct TrainCommonOptions {
  std::string data;        // generated-scenes root (make-scenes output); builds OUT/index.json
  std::string index;       // or a ready training index (make-sequences output)
  std::string init;        // --init: model file, preset name, or PRESET:FILE
  std::string out;         // run folder
  int64_t steps = 1000;    // total optimiser steps of the run
  int batch = 4;           // samples per step over ALL ranks (must divide by world size)
  int height = 240;        // training resolution; padded to a multiple of 32 for the network
  int width = 320;
  double lr = 2e-4;        // AdamW peak learning rate
  double lr_min = 5e-6;    // cosine schedule end
  double weight_decay = 1e-4;
  double grad_clip = 1.0;  // max global gradient norm
  uint64_t seed = 0;       // data order, augmentation, sampling
  int log_every = 10;      // metrics row + plots every K steps
  int ckpt_every = 100;    // checkpoint every K steps (and at the end)
  // --stop-at-step: pause once this many steps are done (checkpoint, no model.tqp); --resume
  // continues. Splits a run over sessions, or branches several runs from one shared prefix.
  int64_t stop_at_step = 0;  // 0 = run to --steps
  int max_nan_steps = 5;   // stop after this many non-finite steps in a row
  bool resume = false;     // continue from OUT/checkpoint.pt
  bool augment = true;     // photometric augmentation of the loaded frames
  int workers = 2;         // loader threads
  double min_overlap = 0.1, max_overlap = 0.7;  // index building from --data
  // Data parallel.
  int world_size = 1;
  // Where the network runs: "cpu", "cuda", "cuda:N" ("" = DefaultDevice(), util/runtime.h).
  // Only the forward and backward passes run there; CUDA needs world_size 1.
  std::string device;
  int rank = 0;
  std::string init_method;
  // Hidden test hooks: the loss of steps [nan_at, nan_at + nan_repeat) is made NaN.
  int64_t debug_nan_at_step = -1;
  int debug_nan_repeat = 1;
  int64_t debug_exit_at_step = -1;  // _Exit(137) once this many steps are done (a kill -9)
  int64_t debug_signal_at_step = -1;  // raise(SIGTERM) once this many steps are done (kill)
  bool Check() const;      // throws naming the bad flag
};

struct TrainPolicyOptions {
  TrainCommonOptions common;
  int seq_len = 5;              // frames per sequence (2 = pairwise ablation)
  int num_samples = 256;        // N: one per grid cell + the rest global
  std::string reward = "track"; // "track" | "match"
  bool no_rank_reward = false;
  bool no_dist_reward = false;
  bool supervised_only = false; // FAST-supervised detector baseline, no RL
  // REINFORCE credit (stage2.h): "set" (the paper's R(A) for every sample; default), "point"
  // (per-sample R_i minus the batch mean: the training reward rises faster, but on the
  // generated validation scenes the policy collapses onto few points and pose AUC and AKTL
  // fall; docs/training.md), "point-mean" or "covisible" (point-mean over the points that
  // project into some target with consistent depth; the others get no credit).
  // "set-loo": set credit with a leave-one-out baseline over `set_samples` action sets drawn
  // per sequence (stage2.h).
  std::string credit = "set";
  int set_samples = 4;
  bool warmup_bce = false;      // BCE warm-up instead of MSE
  double warmup_floor = 0.0;    // the warm-up weight never drops below this (0 = paper)
  // Blur of the FAST warm-up target (px). The reference's 2 makes a peak 5 px wide, so the
  // detector's maxima sit 1-2 px off the corner; smaller values ask for a sharper map (ours).
  double warmup_sigma = 2.0;
  // Ours (stage2.h): the warm-up as a cell-wise softmax over 8x8 blocks (SuperPoint's loss)
  // instead of the regression to the blurred map, and/or only the FAST corners re-detected
  // within this many px in the sequence's targets where depth and pose put them in view
  // (0 = every corner, the reference).
  bool warmup_cells = false;
  double warmup_cells_mix = 0;  // > 0: MSE/BCE + this x the cell-wise loss
  int warmup_repeat_radius = 0;
  double consistency_weight = 0;  // > 0: + this x CrossViewCellLoss in the warm-up
  double entropy_scale = 1.0;   // multiplies the entropy weight schedule (0.015 -> 0.005)
  // "global" (paper): every sample's log-probability from the global log-softmax; "local":
  // grid samples use their cell's log-softmax, the distribution they were drawn from.
  std::string grid_logp = "global";
  // Re-initialise the keypoint branch (seeded by --seed, as a preset's random init) instead
  // of keeping the --init model's: a new policy on top of a trained descriptor.
  bool reset_detector = false;
  // With reset_detector: the new keypoint branch's block widths (4 entries) and per-scale head
  // width instead of --init's (empty / 0 = keep). The descriptor is copied as it is.
  std::vector<int> detector_dims;
  int detector_head = 0;
  int rank_patch = 0;           // 0 = 60 px at 480 px, scaled with the height
  // Our re-detection rank term (RewardOptions::redetect_radius; 0 = the reference's patch
  // rank) and the number of target maxima it counts (0 = --num-samples).
  double redetect_radius = 0;
  int redetect_topk = 0;
  // "reference" (R_i over the frames where the point is in view, failures 0) | "paper"
  // (R_i over the frames where it is visible); RewardOptions::aggregation.
  std::string reward_aggregation = "reference";
  // Ours: which (point, frame) pairs earn the rank term, RewardOptions::rank_gate.
  std::string rank_gate = "visible";
  // "sequence": train-mode BatchNorm over the 5 frames of each sequence for the whole run;
  // "frozen": train mode during the warm-up, then the running statistics (eval mode), so RL
  // optimises the map extraction computes.
  std::string bn = "sequence";
  int64_t pretrain_steps = 0;   // FAST supervision alone before the paper's schedule
  std::string desc_cache;       // optional folder caching the frozen descriptors on disk
  bool Check() const;
};

struct TrainDescriptorOptions {
  TrainCommonOptions common;
  int min_correspondences = 30;  // pairs with fewer ground-truth matches are skipped
  int max_matches = 10000;       // correspondences kept per pair (random subset)
  // Share of the pairs replaced by warped photos (data/homography_gen.h MakeWarpedPhotoPair:
  // a crop and a random perspective view of it, relit), drawn per pair from (seed, step).
  // Their correspondences come from the homography. 0 = generated scenes only.
  double homography_fraction = 0.0;
  // Viewpoint difficulty of the warped pairs, uniform in [min, max] (1 = HomographyGenOptions'
  // full ranges: 25 deg rotation, scale exp(+-0.35), corners shifted by 22%).
  double homography_level_min = 0.2, homography_level_max = 1.0;
  // Photos of the warped pairs: these Debian packages (empty = every known one) and folders.
  std::vector<std::string> homography_packages;
  std::vector<std::string> homography_dirs;
  // Photos directly inside these folders are never used: the default holds out the photos of
  // `traqpoint demo` (its --image-dir), so the demo stays a test of unseen photos.
  std::vector<std::string> homography_holdout = {"/usr/share/backgrounds"};
  // Ours (DescriptorLossOptions::local_negatives): each match also competes with the 8 cells
  // this many cells around it. 0 = off, the reference's loss.
  int local_negatives = 0;
  bool Check() const;
};

// What a finished run reports (also written to OUT/summary.json by rank 0).
struct TrainSummary {
  int64_t steps_done = 0;
  int64_t nan_steps = 0;       // skipped steps in total
  bool stopped_on_nan = false; // the run ended early: max_nan_steps in a row
  bool paused = false;         // --stop-at-step: stopped before --steps, resumable
  double seconds = 0;
  Json last_metrics;
};

// Both throw Error with a clear message on bad input; a NaN stop returns stopped_on_nan.
TrainSummary TrainPolicy(const TrainPolicyOptions& options);
TrainSummary TrainDescriptor(const TrainDescriptorOptions& options);

// `traqpoint bench train`: synthetic 5-frame sequences / pairs at height x width.
struct BenchTrainOptions {
  std::string model = "traqpoint-s";  // preset or model file
  int height = 240, width = 320;
  int seq_len = 5;
  int num_samples = 256;
  int max_matches = 10000;            // stage-1 correspondences per pair (the reference's)
  int iters = 5;                      // timed steps
  int warmup = 1;                     // untimed steps first
  std::string device;                 // "" = DefaultDevice() (util/runtime.h)
  bool profile = false;               // op-level self times of the timed steps (libtorch profiler)
  // Stage 2's BatchNorm: "sequence" (batch statistics, the warm-up's regime) or "frozen"
  // (running statistics, the regime of train-policy --bn frozen after the warm-up).
  std::string bn = "sequence";
  bool Check() const;
};
// One row of a profile: an op's self time (its time minus that of the ops it called).
struct OpProfileRow {
  std::string name;
  double self_ms = 0;  // per timed step
  int64_t calls = 0;   // per timed step
};
struct BenchTrainResult {
  double stage2_steps_per_s = 0, stage2_forward_ms = 0, stage2_reward_ms = 0,
         stage2_backward_ms = 0, stage2_descriptor_cache_ms = 0;
  // --bn frozen: the same step with the detector in NCHW (before session 9); 0 otherwise.
  double stage2_nchw_steps_per_s = 0;
  double stage1_steps_per_s = 0, stage1_forward_ms = 0, stage1_loss_ms = 0,
         stage1_backward_ms = 0;
  // The same stage-1 step with the loss's positives as the diagonal of the full product (the
  // code before session 7), timed in the same process right before.
  double stage1_baseline_steps_per_s = 0, stage1_baseline_loss_ms = 0,
         stage1_baseline_backward_ms = 0;
  int64_t stage1_matches = 0;
  // With BenchTrainOptions::profile: the ops with the most self time, per stage.
  std::vector<OpProfileRow> stage2_profile, stage1_profile;
  Json ToJson() const;
};
BenchTrainResult BenchTrain(const BenchTrainOptions& options);

}  // namespace traqpoint
