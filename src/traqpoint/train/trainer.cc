// Stage-1 and stage-2 training loops and the training benchmark (see trainer.h).
#include "traqpoint/train/trainer.h"

#include <torch/torch.h>

#include <Eigen/LU>
#include <csignal>
#include <algorithm>
#include <cstdlib>
#include <cmath>
#include <filesystem>
#include <limits>
#include <map>
#include <opencv2/imgproc.hpp>
#include <random>
#include <unordered_set>

#include "traqpoint/data/homography_gen.h"
#include "traqpoint/data/loader.h"
#include "traqpoint/data/scene_gen.h"
#include "traqpoint/data/sequences.h"
#include "traqpoint/features/detect.h"
#include "traqpoint/geometry/camera.h"
#include "traqpoint/model/bn_check.h"
#include "traqpoint/model/model_io.h"
#include "traqpoint/train/checkpoint.h"
#include "traqpoint/train/descriptor_loss.h"
#include "traqpoint/train/distributed.h"
#include "traqpoint/train/run_log.h"
#include "traqpoint/train/stage2.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/runtime.h"
#include "traqpoint/util/files.h"
#include "traqpoint/util/log.h"
#include "traqpoint/util/progress.h"
#include "traqpoint/util/timer.h"

#include <torch/csrc/autograd/profiler_legacy.h>

namespace traqpoint {

namespace fs = std::filesystem;

bool TrainCommonOptions::Check() const {
  if (data.empty() && index.empty()) {
    THROW_USER_ERROR(
        "no training data: pass --data SCENES_DIR or --index INDEX.json. Generated scenes "
        "are made with e.g. `traqpoint make-scenes --out scenes --scenes 20 --frames 30 "
        "--width 320 --height 240`");
  }
  if (!data.empty() && !index.empty()) THROW_USER_ERROR("pass --data or --index, not both");
  if (!data.empty() && !fs::is_directory(data)) {
    THROW_USER_ERROR("--data ", data, " is not a folder (make it with `traqpoint make-scenes`)");
  }
  if (!index.empty()) CheckFileExists(index, "--index");
  if (init.empty()) THROW_USER_ERROR("--init is required (a model file or a preset name)");
  if (out.empty()) THROW_USER_ERROR("--out is required");
  if (steps < 1) THROW_USER_ERROR("--steps must be >= 1, got ", steps);
  if (batch < 1) THROW_USER_ERROR("--batch must be >= 1, got ", batch);
  if (height < 32 || width < 32 || height % 4 || width % 4) {
    THROW_USER_ERROR("--height/--width must be >= 32 and multiples of 4, got ", height, "x",
                     width);
  }
  if (!(lr > 0) || !(lr_min >= 0) || lr_min > lr) {
    THROW_USER_ERROR("--lr must be > 0 and >= --lr-min >= 0, got ", lr, " and ", lr_min);
  }
  if (weight_decay < 0) THROW_USER_ERROR("--weight-decay must be >= 0");
  if (!(grad_clip > 0)) THROW_USER_ERROR("--grad-clip must be > 0, got ", grad_clip);
  if (log_every < 1) THROW_USER_ERROR("--log-every must be >= 1, got ", log_every);
  if (ckpt_every < 1) THROW_USER_ERROR("--ckpt-every must be >= 1, got ", ckpt_every);
  if (stop_at_step < 0) THROW_USER_ERROR("--stop-at-step must be >= 0, got ", stop_at_step);
  if (max_nan_steps < 1) THROW_USER_ERROR("--max-nan-steps must be >= 1, got ", max_nan_steps);
  if (workers < 0) THROW_USER_ERROR("--workers must be >= 0");
  if (world_size >= 1 && batch % world_size != 0) {
    THROW_USER_ERROR("--batch ", batch, " must be a multiple of --world-size ", world_size);
  }
  return true;
}

bool TrainPolicyOptions::Check() const {
  common.Check();
  if (seq_len < 2) THROW_USER_ERROR("--seq-len must be >= 2, got ", seq_len);
  if (num_samples < 1) THROW_USER_ERROR("--num-samples must be >= 1, got ", num_samples);
  if (reward != "track" && reward != "match") {
    THROW_USER_ERROR("--reward must be track or match, got ", reward);
  }
  if (rank_patch < 0) THROW_USER_ERROR("--rank-patch must be >= 0");
  if (!(redetect_radius >= 0) || !std::isfinite(redetect_radius))
    THROW_USER_ERROR("--redetect-radius must be >= 0 px, got ", redetect_radius);
  if (redetect_topk < 0) THROW_USER_ERROR("--redetect-topk must be >= 0, got ", redetect_topk);
  if (redetect_topk > 0 && redetect_radius == 0)
    THROW_USER_ERROR("--redetect-topk needs --redetect-radius");
  if (redetect_radius > 0 && no_rank_reward)
    THROW_USER_ERROR("--redetect-radius replaces the rank reward, which --no-rank-reward removes");
  if (redetect_radius > 0 && (reward == "match" || supervised_only))
    THROW_USER_ERROR("--redetect-radius changes the track reward's rank term; --reward match and "
                     "--supervised-only have none");
  if (rank_gate != "visible" && rank_gate != "in-view")
    THROW_USER_ERROR("--rank-gate must be visible or in-view, got '", rank_gate, "'");
  if (rank_gate != "visible" && (no_rank_reward || reward == "match" || supervised_only))
    THROW_USER_ERROR("--rank-gate changes the track reward's rank term; --no-rank-reward, "
                     "--reward match and --supervised-only have none");
  if ((!detector_dims.empty() || detector_head != 0) && !reset_detector)
    THROW_USER_ERROR("--detector-dims / --detector-head need --reset-detector");
  if (!detector_dims.empty() && detector_dims.size() != 4)
    THROW_USER_ERROR("--detector-dims needs 4 widths, got ", detector_dims.size());
  for (int d : detector_dims)
    if (d <= 0) THROW_USER_ERROR("--detector-dims: widths must be > 0, got ", d);
  if (detector_head < 0) THROW_USER_ERROR("--detector-head must be > 0");
  if (!(warmup_floor >= 0)) THROW_USER_ERROR("--warmup-floor must be >= 0, got ", warmup_floor);
  if (!(warmup_sigma >= 0.3 && warmup_sigma <= 3))
    THROW_USER_ERROR("--warmup-sigma must be in [0.3, 3] px, got ", warmup_sigma);
  if (warmup_cells && warmup_bce)
    THROW_USER_ERROR("--warmup-cells is a cross-entropy of its own; drop --warmup-bce");
  if (warmup_cells && warmup_sigma != 2.0)
    THROW_USER_ERROR("--warmup-sigma blurs the regression target; --warmup-cells has none");
  if (!(warmup_cells_mix >= 0 && warmup_cells_mix <= 100))
    THROW_USER_ERROR("--warmup-cells-mix must be in [0, 100], got ", warmup_cells_mix);
  if (warmup_cells && warmup_cells_mix > 0)
    THROW_USER_ERROR("--warmup-cells-mix adds the cell-wise loss to the regression; "
                     "--warmup-cells replaces the regression by it");
  if (warmup_repeat_radius < 0 || warmup_repeat_radius > 8)
    THROW_USER_ERROR("--warmup-repeat-radius must be in [0, 8] px, got ", warmup_repeat_radius);
  if (!(consistency_weight >= 0 && consistency_weight <= 100))
    THROW_USER_ERROR("--consistency-weight must be in [0, 100], got ", consistency_weight);
  if (!(entropy_scale >= 0)) {
    THROW_USER_ERROR("--entropy-scale must be >= 0, got ", entropy_scale);
  }
  if (grid_logp != "global" && grid_logp != "local") {
    THROW_USER_ERROR("--grid-logp must be global or local, got ", grid_logp);
  }
  if (reward_aggregation != "reference" && reward_aggregation != "paper") {
    THROW_USER_ERROR("--reward-aggregation must be reference or paper, got ",
                     reward_aggregation);
  }
  if (bn != "sequence" && bn != "frozen") {
    THROW_USER_ERROR("--bn must be sequence or frozen, got ", bn);
  }
  if (pretrain_steps < 0 || pretrain_steps >= common.steps) {
    THROW_USER_ERROR("--pretrain-steps must be in [0, --steps), got ", pretrain_steps);
  }
  return true;
}

bool TrainDescriptorOptions::Check() const {
  common.Check();
  if (min_correspondences < 1) THROW_USER_ERROR("--min-correspondences must be >= 1");
  if (max_matches < min_correspondences) {
    THROW_USER_ERROR("--max-matches must be >= --min-correspondences");
  }
  if (local_negatives < 0)
    THROW_USER_ERROR("--local-negatives must be >= 0 (cells), got ", local_negatives);
  if (!(homography_fraction >= 0 && homography_fraction <= 1)) {
    THROW_USER_ERROR("--homography-fraction must be in [0, 1], got ", homography_fraction);
  }
  if (!(homography_level_min > 0 && homography_level_min <= homography_level_max &&
        homography_level_max <= 1)) {
    THROW_USER_ERROR("--homography-level needs 0 < MIN <= MAX <= 1, got ", homography_level_min,
                     " ", homography_level_max);
  }
  return true;
}

bool BenchTrainOptions::Check() const {
  if (height < 32 || width < 32 || height % 4 || width % 4) {
    THROW_USER_ERROR("--height/--width must be >= 32 and multiples of 4");
  }
  if (seq_len < 2) THROW_USER_ERROR("--seq-len must be >= 2");
  if (num_samples < 1) THROW_USER_ERROR("--num-samples must be >= 1");
  if (max_matches < 1) THROW_USER_ERROR("--max-matches must be >= 1");
  if (iters < 1) THROW_USER_ERROR("--iters must be >= 1");
  if (warmup < 0) THROW_USER_ERROR("--warmup must be >= 0");
  if (bn != "sequence" && bn != "frozen")
    THROW_USER_ERROR("--bn must be sequence or frozen, got ", bn);
  return true;
}

namespace {
Json ProfileJson(const std::vector<OpProfileRow>& rows) {
  Json out = Json::array();
  for (const auto& r : rows) out.push_back({{"op", r.name}, {"self_ms", r.self_ms}, {"calls", r.calls}});
  return out;
}

}  // namespace

Json BenchTrainResult::ToJson() const {
  return {{"stage2", {{"steps_per_s", stage2_steps_per_s}, {"forward_ms", stage2_forward_ms},
                      {"reward_ms", stage2_reward_ms}, {"backward_ms", stage2_backward_ms},
                      {"descriptor_cache_fill_ms", stage2_descriptor_cache_ms},
                      {"nchw_baseline_steps_per_s", stage2_nchw_steps_per_s}}},
          {"stage1", {{"steps_per_s", stage1_steps_per_s}, {"forward_ms", stage1_forward_ms},
                      {"loss_ms", stage1_loss_ms}, {"backward_ms", stage1_backward_ms},
                      {"matches", stage1_matches}}},
          {"stage1_baseline_full_product",
           {{"steps_per_s", stage1_baseline_steps_per_s}, {"loss_ms", stage1_baseline_loss_ms},
            {"backward_ms", stage1_baseline_backward_ms}}},
          {"stage2_profile", ProfileJson(stage2_profile)},
          {"stage1_profile", ProfileJson(stage1_profile)}};
}

namespace {

uint64_t Mix(uint64_t a, uint64_t b) {
  uint64_t z = a + 0x9E3779B97F4A7C15ULL * (b + 1);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

// Cosine decay from lr to lr_min over the run (value used for the update of `step`).
double CosineLr(int64_t step, int64_t total, double lr, double lr_min) {
  const double t = total > 1 ? static_cast<double>(step) / (total - 1) : 1.0;
  return lr_min + 0.5 * (lr - lr_min) * (1.0 + std::cos(M_PI * t));
}

// Brings a frame to exactly width x height (the loader keeps the aspect ratio; scenes of
// another aspect are stretched, as the reference's square resize does).
void ExactResize(FrameData* f, int width, int height) {
  if (f->rgb.cols == width && f->rgb.rows == height) return;
  const int w0 = f->rgb.cols, h0 = f->rgb.rows;
  cv::resize(f->rgb, f->rgb, cv::Size(width, height), 0, 0, cv::INTER_AREA);
  if (!f->depth.empty()) {
    cv::resize(f->depth, f->depth, cv::Size(width, height), 0, 0, cv::INTER_NEAREST);
  }
  f->K = Camera::FromK(f->K, w0, h0).Resized(width, height).K();
}

torch::Tensor ImageTensor(const cv::Mat& rgb) {  // [3,H,W] float in [0,1]
  THROW_CHECK_EQ(rgb.type(), CV_8UC3);
  const cv::Mat c = rgb.isContinuous() ? rgb : rgb.clone();
  return torch::from_blob(c.data, {c.rows, c.cols, 3}, torch::kUInt8)
      .permute({2, 0, 1})
      .to(torch::kFloat32)
      .div(255.0);
}

torch::Tensor DepthTensor(const cv::Mat& depth, int h, int w) {  // [H,W], 0 = missing
  if (depth.empty()) return torch::zeros({h, w});
  const cv::Mat c = depth.isContinuous() ? depth : depth.clone();
  return torch::from_blob(c.data, {c.rows, c.cols}, torch::kFloat32).clone();
}

torch::Tensor Matrix3Tensor(const Eigen::Matrix3d& m) {
  auto t = torch::empty({3, 3});
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) t[r][c] = static_cast<float>(m(r, c));
  return t;
}

torch::Tensor Matrix4Tensor(const Eigen::Matrix4d& m) {
  auto t = torch::empty({4, 4});
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) t[r][c] = static_cast<float>(m(r, c));
  return t;
}

// The network needs H, W multiples of 32: pad bottom/right with zeros, crop outputs back.
torch::Tensor PadTo32(const torch::Tensor& x) {
  const int64_t h = x.size(-2), w = x.size(-1);
  const int64_t ph = (32 - h % 32) % 32, pw = (32 - w % 32) % 32;
  if (ph == 0 && pw == 0) return x;
  return torch::constant_pad_nd(x, {0, pw, 0, ph}, 0.0);
}

torch::Tensor CropTo(const torch::Tensor& x, int64_t h, int64_t w) {
  return x.slice(-2, 0, h).slice(-1, 0, w);
}

// The device the model's parameters are on (--device). Only the network runs there: its
// inputs are copied to it and its outputs back to the CPU (autograd follows the copies), so
// sampling, rewards, losses, generators, caches and Gloo reductions stay CPU code.
torch::Device ModelDevice(TraqPoint& model) { return model->parameters().front().device(); }

// --device of a training command; CUDA only in a single process (the Gloo reductions of the
// gradients run on CPU tensors).
torch::Device TrainDevice(const TrainCommonOptions& c) {
  const std::string spec = c.device.empty() ? DefaultDevice() : c.device;
  const torch::Device d = ParseDevice(spec);
  if (d.is_cuda() && c.world_size > 1)
    THROW_USER_ERROR("--device ", spec, " with --world-size ", c.world_size,
                     ": data-parallel training runs on the CPU only; use one process");
  return d;
}

// Frozen dense descriptors of a batch of frames [N,3,H,W] -> [N,D,H/4,W/4] (on the CPU).
torch::Tensor DescribeFrames(TraqPoint& model, const torch::Tensor& images) {
  torch::NoGradGuard no_grad;
  const auto dense = model->Describe(PadTo32(images.to(ModelDevice(model))));
  return CropTo(dense.descriptors, images.size(2) / 4, images.size(3) / 4)
      .to(torch::kCPU)
      .contiguous();
}

TrainingIndex LoadIndex(const TrainCommonOptions& c, int seq_len, bool is_main,
                        Distributed& dist) {
  if (!c.index.empty()) return ReadTrainingIndex(c.index);
  DatasetOptions d;
  d.type = "scenes";
  d.root = fs::absolute(c.data);  // frame paths are resolved against the root
  SequenceOptions s;
  s.seq_len = seq_len;
  s.min_overlap = s.pair_min_overlap = c.min_overlap;
  s.max_overlap = s.pair_max_overlap = c.max_overlap;
  s.seed = c.seed;
  const fs::path file = fs::path(c.out) / "index.json";
  // Rank 0 builds the index; the others wait and read it.
  if (is_main) LoadOrBuildTrainingIndex(file, d, s);
  dist.Barrier();
  return LoadOrBuildTrainingIndex(file, d, s);
}

LoaderOptions MakeLoaderOptions(const TrainCommonOptions& c, LoaderOptions::Kind kind) {
  LoaderOptions lo;
  lo.kind = kind;
  lo.batch_size = c.batch;  // the global batch: rank r takes its slice of every step
  lo.seed = c.seed;
  lo.num_workers = c.workers;
  lo.resize.size = std::max(c.height, c.width);
  lo.resize.multiple = 4;
  lo.augment.enabled = c.augment;
  return lo;
}

Json CommonJson(const TrainCommonOptions& c) {
  return {{"data", c.data}, {"index", c.index}, {"init", c.init}, {"steps", c.steps},
          {"batch", c.batch}, {"height", c.height}, {"width", c.width}, {"lr", c.lr},
          {"lr_min", c.lr_min}, {"weight_decay", c.weight_decay}, {"grad_clip", c.grad_clip},
          {"seed", c.seed}, {"log_every", c.log_every}, {"ckpt_every", c.ckpt_every},
          {"max_nan_steps", c.max_nan_steps}, {"augment", c.augment},
          {"min_overlap", c.min_overlap}, {"max_overlap", c.max_overlap},
          {"world_size", c.world_size}, {"optimizer", "AdamW"}, {"schedule", "cosine"}};
}

DistributedOptions MakeDistOptions(const TrainCommonOptions& c) {
  DistributedOptions d;
  d.world_size = c.world_size;
  d.rank = c.rank;
  d.init_method = c.init_method;
  d.FromEnvironment();
  d.Check();
  return d;
}

bool DebugNan(const TrainCommonOptions& c, int64_t step) {
  return c.debug_nan_at_step >= 0 && step >= c.debug_nan_at_step &&
         step < c.debug_nan_at_step + c.debug_nan_repeat;
}

// Module::parameters() lists a module registered under two names twice (the backbone's final
// LayerNorm is both `norm` and `norms.<last>`, as in the DINOv3 checkpoints). Handed to the
// optimiser as is, that tensor was updated twice per step, counted twice by the gradient
// clip, and libtorch's Optimizer::load moved its saved state twice, leaving a null state that
// made every resumed stage-1 run crash in AdamW::step. Each tensor once, in first-seen order.
std::vector<torch::Tensor> UniqueTensors(const std::vector<torch::Tensor>& tensors) {
  std::vector<torch::Tensor> out;
  std::unordered_set<const void*> seen;
  for (const auto& t : tensors)
    if (seen.insert(t.unsafeGetTensorImpl()).second) out.push_back(t);
  return out;
}

// The parts of a step every stage shares: a fresh or resumed run, the optimiser update with
// NaN skipping, logging and checkpoints.
class Loop {
 public:
  Loop(const TrainCommonOptions& c, const Json& config, TraqPoint model,
       const std::vector<torch::Tensor>& params, Distributed* dist)
      : c_(c), model_(model), params_(UniqueTensors(params)), dist_(dist) {
    optimizer_ = std::make_unique<torch::optim::AdamW>(
        params_, torch::optim::AdamWOptions(c.lr).weight_decay(c.weight_decay));
    const fs::path out(c.out);
    if (c.resume) {
      const auto state = LoadCheckpoint(out, *model_, *optimizer_);
      if (!state) {
        THROW_USER_ERROR("--resume: no checkpoint in ", out.string(),
                         " (start the run without --resume)");
      }
      if (state->seed != c.seed) {
        THROW_USER_ERROR("--resume: the checkpoint in ", out.string(), " was made with --seed ",
                         state->seed, ", not ", c.seed);
      }
      start_ = state->step;
      nan_total_ = state->extra.value("nan_steps", 0);
      nan_in_row_ = state->extra.value("nan_in_row", 0);
      if (dist_->is_main()) LogInfo("resuming " + out.string() + " at step " + std::to_string(start_));
    } else if (fs::exists(out / "checkpoint.pt")) {
      THROW_USER_ERROR(out.string(), " already holds a run: pass --resume to continue it or "
                       "choose another --out");
    } else {
      dist_->Broadcast(*model_);  // all ranks start from rank 0's weights
    }
    log_ = std::make_unique<RunLog>(out, config, start_, dist_->is_main());
  }

  int64_t start() const { return start_; }
  // The step the loop runs to in this call: --steps, or --stop-at-step when that comes first.
  int64_t end() const {
    return c_.stop_at_step > 0 ? std::min(c_.stop_at_step, c_.steps) : c_.steps;
  }
  void BeginStep() { optimizer_->zero_grad(); }
  // Values measured at this step only (not averaged over the interval), for the next row.
  void SetSnapshot(std::map<std::string, double> values) { snapshot_ = std::move(values); }
  TraqPoint& model() { return model_; }

  // After the local backward passes: agree on skipping, sum gradients, clip, update.
  // Returns false when the step was skipped (a non-finite loss or gradient on any rank).
  bool Update(int64_t step, bool local_bad) {
    bool bad = dist_->SumScalars({local_bad ? 1.0 : 0.0})[0] > 0;
    double norm = 0;
    if (!bad) {
      dist_->SumGradients(params_);
      norm = torch::nn::utils::clip_grad_norm_(params_, c_.grad_clip);
      bad = !std::isfinite(norm);  // same on every rank: the gradients were summed
    }
    lr_ = CosineLr(step, c_.steps, c_.lr, c_.lr_min);
    if (bad) {
      ++nan_total_;
      ++nan_in_row_;
      ++interval_nan_;
      optimizer_->zero_grad();
      if (dist_->is_main()) {
        LogWarn("step " + std::to_string(step) + ": non-finite loss, step skipped (" +
                std::to_string(nan_in_row_) + " in a row, " + std::to_string(nan_total_) +
                " in total)");
      }
      return false;
    }
    for (auto& g : optimizer_->param_groups()) {
      static_cast<torch::optim::AdamWOptions&>(g.options()).lr(lr_);
    }
    optimizer_->step();
    nan_in_row_ = 0;
    grad_norm_sum_ += norm;
    return true;
  }

  bool TooManyNans() const { return nan_in_row_ >= c_.max_nan_steps; }

  // Adds a step's metrics (already summed over ranks); writes a row / checkpoint when due.
  void EndStep(int64_t step, const std::map<std::string, double>& metrics, bool ok,
               double seconds) {
    ++interval_steps_;
    interval_seconds_ += seconds;
    if (ok) {
      ++interval_ok_;
      for (const auto& [k, v] : metrics) sums_[k] += v;
    }
    if (WritesRowAt(step)) WriteRow(step);
    const bool last = step + 1 == end() || TooManyNans();
    if (((step + 1) % c_.ckpt_every == 0 || last) && !TooManyNans()) Checkpoint(step + 1);
  }

  // Whether EndStep(step, ...) writes a metrics row: every log_every steps and at the end.
  bool WritesRowAt(int64_t step) const {
    return (step + 1) % c_.log_every == 0 || step + 1 == end() || TooManyNans();
  }

  void Checkpoint(int64_t steps_done) {
    if (!dist_->is_main()) return;
    CheckpointState s;
    s.step = steps_done;
    s.seed = c_.seed;
    s.extra = {{"nan_steps", nan_total_}, {"nan_in_row", nan_in_row_}};
    SaveCheckpoint(c_.out, *model_, *optimizer_, s);
  }

  TrainSummary Finish(int64_t steps_done, const Json& metadata, double seconds) {
    TrainSummary s;
    s.steps_done = steps_done;
    s.nan_steps = nan_total_;
    s.stopped_on_nan = TooManyNans();
    s.paused = !s.stopped_on_nan && steps_done < c_.steps;
    s.seconds = seconds;
    s.last_metrics = last_row_;
    if (dist_->is_main()) {
      log_->Plot();
      if (!s.stopped_on_nan && !s.paused) {
        Json meta = metadata;
        meta["steps"] = steps_done;
        SaveModel(fs::path(c_.out) / "model.tqp", model_, meta);
      }
      WriteJsonFile(fs::path(c_.out) / "summary.json",
                    {{"steps_done", steps_done}, {"nan_steps", nan_total_},
                     {"stopped_on_nan", s.stopped_on_nan}, {"paused", s.paused},
                     {"seconds", seconds},
                     {"last_metrics", last_row_}});
    }
    dist_->Barrier();
    return s;
  }

 private:
  void WriteRow(int64_t step) {
    Json row = {{"step", step + 1}};
    const double n = std::max<int64_t>(interval_ok_, 1);
    for (const auto& [k, v] : sums_) row[k] = interval_ok_ ? v / n : NAN;
    row["lr"] = lr_;
    row["grad_norm"] = interval_ok_ ? grad_norm_sum_ / n : NAN;
    row["step_time"] = interval_seconds_ / std::max<int64_t>(interval_steps_, 1);
    row["nan_steps"] = nan_total_;
    row["skipped_in_interval"] = interval_nan_;
    for (const auto& [k, v] : snapshot_) row[k] = v;
    snapshot_.clear();
    last_row_ = row;
    log_->AddRow(row);
    sums_.clear();
    interval_ok_ = interval_steps_ = interval_nan_ = 0;
    interval_seconds_ = grad_norm_sum_ = 0;
  }

  const TrainCommonOptions& c_;
  TraqPoint model_;
  std::vector<torch::Tensor> params_;
  Distributed* dist_;
  std::unique_ptr<torch::optim::AdamW> optimizer_;
  std::unique_ptr<RunLog> log_;
  int64_t start_ = 0, nan_total_ = 0, nan_in_row_ = 0;
  double lr_ = 0;
  std::map<std::string, double> sums_, snapshot_;
  int64_t interval_ok_ = 0, interval_steps_ = 0, interval_nan_ = 0;
  double interval_seconds_ = 0, grad_norm_sum_ = 0;
  Json last_row_ = Json::object();
};

// Frozen descriptors per frame name, computed once from the un-augmented frame.
class DescriptorCache {
 public:
  DescriptorCache(TraqPoint model, const DataLoader* clean, std::string disk_dir, int h, int w)
      : model_(model), clean_(clean), dir_(std::move(disk_dir)), h_(h), w_(w) {
    if (!dir_.empty()) {
      fs::create_directories(dir_);
      CheckFingerprint();
    }
  }

  // [F,D,h,w] for the frames of `sample`.
  torch::Tensor Get(const Sample& sample) {
    std::vector<torch::Tensor> out(sample.frames.size());
    bool missing = false;
    for (size_t i = 0; i < sample.frames.size(); ++i) {
      const std::string key = sample.frames[i].name;
      auto it = mem_.find(key);
      if (it == mem_.end() && !dir_.empty() && fs::exists(DiskPath(key))) {
        torch::Tensor t;
        torch::load(t, DiskPath(key).string());
        it = mem_.emplace(key, t).first;
      }
      if (it != mem_.end()) {
        out[i] = it->second;
      } else {
        missing = true;
      }
    }
    if (missing) {
      Timer timer;
      // Reload the frames without augmentation so the cache does not depend on which
      // step saw a frame first (resume stays exact).
      Sample s = clean_->LoadSample(sample.index, 0);
      for (size_t i = 0; i < s.frames.size(); ++i) {
        if (out[i].defined()) continue;
        ExactResize(&s.frames[i], w_, h_);
        // One frame per forward pass: the values do not depend on which frames happened to
        // be missing together (resumed and data-parallel runs see the same numbers).
        out[i] = DescribeFrames(model_, ImageTensor(s.frames[i].rgb).unsqueeze(0))[0].clone();
        const std::string key = s.frames[i].name;
        mem_[key] = out[i];
        if (!dir_.empty()) {
          WriteFileAtomically(DiskPath(key),
                              [&](const fs::path& tmp) { torch::save(out[i], tmp.string()); });
        }
      }
      fill_seconds_ += timer.Seconds();
    }
    return torch::stack(out);
  }

  double fill_seconds() const { return fill_seconds_; }

 private:
  // The files are keyed by frame name and size, so a folder filled with another descriptor
  // would be read back silently: the folder records a fingerprint (FNV-1a of the descriptor
  // branch's parameters and buffers) and refuses any other descriptor.
  void CheckFingerprint() {
    uint64_t hash = 1469598103934665603ull;
    auto mix = [&hash](const torch::Tensor& t) {
      const torch::Tensor c = t.detach().to(torch::kCPU).contiguous();
      const auto* p = static_cast<const uint8_t*>(c.data_ptr());
      for (size_t i = 0; i < c.nbytes(); ++i) hash = (hash ^ p[i]) * 1099511628211ull;
    };
    for (const auto& t : model_->descriptor()->parameters()) mix(t);
    for (const auto& t : model_->descriptor()->buffers()) mix(t);
    char buf[32];
    std::snprintf(buf, sizeof(buf), "%016llx", static_cast<unsigned long long>(hash));
    const fs::path file = fs::path(dir_) / "descriptor_fingerprint.txt";
    if (fs::exists(file)) {
      const std::string have = ReadFile(file);
      if (have.rfind(buf, 0) != 0) {
        THROW_USER_ERROR("--desc-cache ", dir_, " holds descriptors of another model (fingerprint ",
                         have.substr(0, 16), ", this model's is ", buf,
                         "): pass another folder or delete it");
      }
      return;
    }
    for (const auto& e : fs::directory_iterator(dir_)) {
      if (e.path().extension() == ".pt") {
        THROW_USER_ERROR("--desc-cache ", dir_, " holds cached descriptors of unknown origin (no ",
                         "descriptor_fingerprint.txt, written since session 7): pass another "
                         "folder or delete it");
      }
    }
    WriteTextAtomically(file, std::string(buf) + "\n");
  }

  fs::path DiskPath(const std::string& key) const {
    std::string k = key;
    std::replace(k.begin(), k.end(), '/', '_');
    return fs::path(dir_) / (k + "_" + std::to_string(h_) + "x" + std::to_string(w_) + ".pt");
  }

  TraqPoint model_;
  const DataLoader* clean_;
  std::string dir_;
  int h_, w_;
  std::map<std::string, torch::Tensor> mem_;
  double fill_seconds_ = 0;
};

// One sequence as a batch of one (B = 1).
Stage2Batch SequenceBatch(Sample sample, int h, int w) {
  std::vector<torch::Tensor> imgs, depths, ks, rel;
  for (auto& f : sample.frames) {
    ExactResize(&f, w, h);
    imgs.push_back(ImageTensor(f.rgb));
    depths.push_back(DepthTensor(f.depth, h, w));
    ks.push_back(Matrix3Tensor(f.K));
  }
  const Eigen::Matrix4d ref_inv = sample.frames[0].cam_from_world.inverse();
  for (size_t i = 1; i < sample.frames.size(); ++i) {
    rel.push_back(Matrix4Tensor(sample.frames[i].cam_from_world * ref_inv));
  }
  Stage2Batch b;
  b.images = torch::stack(imgs).unsqueeze(0);
  b.depths = torch::stack(depths).unsqueeze(0);
  b.intrinsics = torch::stack(ks).unsqueeze(0);
  b.target_from_ref = torch::stack(rel).unsqueeze(0);
  return b;
}

// Grid cell (scaled from 40 px at 480 px) and global samples for N points.
HybridSamplerOptions SamplerFor(int h, int w, int num_samples) {
  HybridSamplerOptions s;
  int g = std::max(4, static_cast<int>(std::lround(40.0 * h / 480.0)));
  while (static_cast<int64_t>(h / g) * (w / g) > num_samples) ++g;
  s.grid_cell = g;
  s.num_global = num_samples - (h / g) * (w / g);
  return s;
}

// Copies every parameter and buffer of `from` whose name starts with "detector." (the keypoint
// branch) into `to`, or with `detector` false every other one (the descriptor branch:
// backbone, encoder, heads). That branch must have the same architecture in both.
void CopyBranchWeights(TraqPoint from, TraqPoint to, bool detector) {
  torch::NoGradGuard no_grad;
  const auto in_branch = [&](const std::string& k) {
    return (k.rfind("detector.", 0) == 0) == detector;
  };
  auto dst = to->named_parameters(true);
  for (const auto& t : from->named_parameters(true)) {
    if (!in_branch(t.key())) continue;
    THROW_CHECK(dst.contains(t.key()), "parameter ", t.key(), " missing");
    dst[t.key()].copy_(t.value());
  }
  auto dst_buf = to->named_buffers(true);
  for (const auto& t : from->named_buffers(true)) {
    if (!in_branch(t.key())) continue;
    THROW_CHECK(dst_buf.contains(t.key()), "buffer ", t.key(), " missing");
    dst_buf[t.key()].copy_(t.value());
  }
}

Stage2Options MakeStage2Options(const TrainPolicyOptions& o, int h, int w) {
  Stage2Options s;
  s.sampler = SamplerFor(h, w, o.num_samples);
  s.sampler.local_grid_logp = o.grid_logp == "local";
  s.reward.use_rank = !o.no_rank_reward;
  s.reward.use_dist = !o.no_dist_reward;
  s.reward.rank_patch = o.rank_patch;
  s.reward.redetect_radius = o.redetect_radius;
  s.reward.redetect_topk = o.redetect_topk;
  s.reward.aggregation = o.reward_aggregation;
  s.reward.rank_gate = o.rank_gate;
  s.schedule.pretrain_steps = o.pretrain_steps;
  s.reward_type = o.reward;
  s.supervised_only = o.supervised_only;
  s.credit = o.credit;
  s.set_samples = o.set_samples;
  s.warmup_bce = o.warmup_bce;
  s.schedule.warmup_floor = o.warmup_floor;
  s.warmup_sigma = o.warmup_sigma;
  s.warmup_cells = o.warmup_cells;
  s.warmup_cells_mix = o.warmup_cells_mix;
  s.warmup_repeat_radius = o.warmup_repeat_radius;
  s.consistency_weight = o.consistency_weight;
  s.schedule.lambda0 *= o.entropy_scale;
  s.schedule.lambda1 *= o.entropy_scale;
  // The entropy grid must divide the image: the largest divisor of both sides up to 16.
  int g = 16;
  while (g > 1 && (h % g || w % g)) --g;
  s.entropy_grid = g;
  s.Check();
  return s;
}

void SetBatchNormTraining(torch::nn::Module& module, bool training) {
  for (auto& sub : module.modules(/*include_self=*/false)) {
    if (auto* bn = sub->as<torch::nn::BatchNorm2dImpl>()) bn->train(training);
  }
}

// The detector map on a sequence's reference frame, as `model-info --image` reports it: logit
// range and keypoints kept (top-k, threshold 0, and above score 0.5), and the rank correlation
// between its logits with train-mode BatchNorm over the sequence and with the running
// statistics that extraction uses. frames [F,3,H,W].
std::map<std::string, double> DetectorDiagnostics(TraqPoint model, const torch::Tensor& frames,
                                                  int max_keypoints = 4096) {
  THROW_CHECK(frames.dim() == 4 && frames.size(1) == 3, "frames must be [F,3,H,W]");
  torch::NoGradGuard no_grad;
  const int64_t h = frames.size(2), w = frames.size(3);
  const TrainEvalLogits l =
      DetectorLogitsTrainAndEval(model, PadTo32(frames).to(ModelDevice(model)));
  const auto train_logits = CropTo(l.train, h, w).to(torch::kCPU);
  const auto eval_logits = CropTo(l.eval, h, w).to(torch::kCPU);  // [1,1,H,W], as extraction
  const auto flat = eval_logits.flatten();
  DetectOptions d;
  d.top_k = max_keypoints;
  const Detections k = SoftDetect(torch::sigmoid(eval_logits), d);
  std::map<std::string, double> m;
  m["logit_min"] = flat.min().item<double>();
  m["logit_median"] = flat.median().item<double>();
  m["logit_max"] = flat.max().item<double>();
  m["logit_range"] = m["logit_max"] - m["logit_min"];
  m["keypoints"] = k.valid.sum().item<double>();
  m["keypoints_score_0.5"] = (k.valid & (k.scores > 0.5)).sum().item<double>();
  m["bn_train_eval_rank_corr"] = RankCorrelation(train_logits, eval_logits);
  return m;
}

void CheckIndexFits(const TrainingIndex& index, bool sequences, int seq_len,
                    const std::string& source) {
  if (sequences) {
    if (index.sequences.empty()) {
      THROW_USER_ERROR(source, " has no sequences of ", seq_len,
                       " frames (more frames per scene or a wider --min/--max-overlap help)");
    }
    if (static_cast<int>(index.sequences[0].frames.size()) != seq_len) {
      THROW_USER_ERROR(source, " holds sequences of ", index.sequences[0].frames.size(),
                       " frames, not --seq-len ", seq_len);
    }
  } else if (index.pairs.empty()) {
    THROW_USER_ERROR(source, " has no pairs (a wider --min/--max-overlap may help)");
  }
}

}  // namespace

TrainSummary TrainPolicy(const TrainPolicyOptions& o) {
  o.Check();
  const TrainCommonOptions& c = o.common;
  const torch::Device device = TrainDevice(c);  // before any work: a bad --device fails fast
  Distributed dist(MakeDistOptions(c));
  if (c.batch % dist.world_size() != 0) {
    THROW_USER_ERROR("--batch ", c.batch, " must be a multiple of the world size ",
                     dist.world_size());
  }
  const int local = c.batch / dist.world_size();
  fs::create_directories(c.out);
  const TrainingIndex index = LoadIndex(c, o.seq_len, dist.is_main(), dist);
  CheckIndexFits(index, true, o.seq_len, c.index.empty() ? c.data : c.index);
  DataLoader loader(index, MakeLoaderOptions(c, LoaderOptions::Kind::kSequences));
  LoaderOptions clean_opts = MakeLoaderOptions(c, LoaderOptions::Kind::kSequences);
  clean_opts.augment.enabled = false;
  clean_opts.num_workers = 0;
  DataLoader clean(index, clean_opts);

  // libtorch seeds its default generator at random: a preset's random init (and so the
  // whole run) must depend on --seed only.
  torch::manual_seed(c.seed);
  TraqPoint model = ResolveModel(c.init);
  if (o.reset_detector) {
    // The detector a preset gets from random init under --seed: the whole model is built as
    // train-descriptor builds it, so a stage-1 run's own initial detector is reproduced.
    ModelConfig cfg = model->config();
    if (!o.detector_dims.empty()) cfg.detector.block_dims = o.detector_dims;
    if (o.detector_head > 0) cfg.detector.head_dim = o.detector_head;
    cfg.Check();
    torch::manual_seed(c.seed);
    TraqPoint fresh(cfg);
    if (o.detector_dims.empty() && o.detector_head == 0) {
      CopyBranchWeights(fresh, model, /*detector=*/true);
    } else {
      // Another keypoint branch: the fresh model keeps its detector and takes --init's
      // descriptor branch, which has the same architecture.
      CopyBranchWeights(model, fresh, /*detector=*/false);
      model = fresh;
    }
  }
  model->to(device);
  model->FreezeDescriptor(true);
  const Stage2Options s2 = MakeStage2Options(o, c.height, c.width);
  Stage2Options s2_frozen = s2;
  s2_frozen.frozen_bn = true;
  const int64_t warmup_end = Stage2WarmupEnd(c.steps, s2.schedule);
  Json config = {{"stage", "policy"},
                 {"common", CommonJson(c)},
                 {"seq_len", o.seq_len},
                 {"num_samples", o.num_samples},
                 {"grid_cell", s2.sampler.grid_cell},
                 {"num_global", s2.sampler.num_global},
                 {"entropy_grid", s2.entropy_grid},
                 {"reward", o.reward},
                 {"rank_reward", !o.no_rank_reward},
                 {"dist_reward", !o.no_dist_reward},
                 {"rank_patch", s2.reward.RankPatch(c.height)},
                 {"supervised_only", o.supervised_only},
                 {"credit", o.credit},
                 {"set_samples", o.credit == "set-loo" ? o.set_samples : 1},
                 {"warmup", o.warmup_cells ? "cells" : o.warmup_bce ? "bce" : "mse"},
                 {"warmup_floor", o.warmup_floor},
                 {"entropy_scale", o.entropy_scale},
                 {"entropy_weight", {s2.schedule.lambda0, s2.schedule.lambda1}},
                 {"grid_logp", o.grid_logp},
                 {"reset_detector", o.reset_detector},
                 {"reward_aggregation", o.reward_aggregation},
                 {"bn", o.bn},
                 {"pretrain_steps", o.pretrain_steps},
                 {"model", model->config().ToJson()}};
  // Only when set, so the configs of earlier runs still equal theirs on --resume.
  if (!o.detector_dims.empty()) config["detector_dims"] = o.detector_dims;
  if (o.detector_head > 0) config["detector_head"] = o.detector_head;
  if (o.warmup_sigma != 2.0) config["warmup_sigma"] = o.warmup_sigma;
  if (o.warmup_repeat_radius > 0) config["warmup_repeat_radius"] = o.warmup_repeat_radius;
  if (o.consistency_weight > 0) config["consistency_weight"] = o.consistency_weight;
  if (o.warmup_cells_mix > 0) config["warmup_cells_mix"] = o.warmup_cells_mix;
  if (o.rank_gate != "visible") config["rank_gate"] = o.rank_gate;
  if (o.redetect_radius > 0) {
    config["redetect_radius"] = o.redetect_radius;
    config["redetect_topk"] = o.redetect_topk > 0 ? o.redetect_topk : o.num_samples;
  }
  Loop loop(c, config, model, model->detector()->parameters(), &dist);
  DescriptorCache cache(model, &clean, o.desc_cache, c.height, c.width);
  const LogitsFn logits_fn = [&](const torch::Tensor& images) {
    return CropTo(model->DetectorLogits(PadTo32(images.to(device))), images.size(2),
                  images.size(3))
        .to(torch::kCPU);
  };
  loader.Seek(loop.start());
  std::unique_ptr<ProgressBar> bar;
  if (dist.is_main()) bar = std::make_unique<ProgressBar>("train-policy", loop.end() - loop.start(), "step");
  Timer total;
  int64_t step = loop.start();
  for (; step < loop.end(); ++step) {
    Timer timer;
    const Batch batch = loader.Next();
    loop.BeginStep();
    model->train();
    model->descriptor()->eval();  // frozen: no dropout, no BatchNorm statistics updates
    const bool frozen_bn = o.bn == "frozen" && step >= warmup_end;
    if (frozen_bn) SetBatchNormTraining(*model->detector(), false);
    // Keep the detector's BatchNorm statistics so a skipped step leaves no trace.
    std::vector<torch::Tensor> saved;
    for (auto& b : model->detector()->buffers()) saved.push_back(b.clone());
    std::map<std::string, double> m;
    bool bad = false;
    torch::Tensor first_frames;  // [F,3,H,W] of this rank's first sequence, for diagnostics
    for (int i = 0; i < local; ++i) {
      const int g = dist.rank() * local + i;  // index in the global batch
      Stage2Batch sb = SequenceBatch(batch.samples[g], c.height, c.width);
      // The FAST-supervised baseline has no reward, so it needs no descriptors.
      if (!o.supervised_only) sb.desc_maps = cache.Get(batch.samples[g]).unsqueeze(0);
      if (i == 0) first_frames = sb.images.select(0, 0);
      // One sequence per forward pass: BatchNorm sees the same frames whatever the number
      // of ranks, so 1 x batch 2 equals 2 x batch 1.
      Stage2StepResult r = Stage2Loss(logits_fn, sb, step, c.steps, frozen_bn ? s2_frozen : s2,
                                      StepGenerator(Mix(c.seed, g), step));
      torch::Tensor loss = r.loss / c.batch;
      if (DebugNan(c, step)) loss = loss * std::numeric_limits<float>::quiet_NaN();
      const double lv = loss.item<double>();
      if (!std::isfinite(lv)) {
        bad = true;
        continue;
      }
      loss.backward();
      m["loss"] += lv;
      m["rl_loss"] += r.rl_loss / c.batch;
      m["entropy"] += r.entropy / c.batch;
      m["warmup_loss"] += r.warmup_loss / c.batch;
      if (o.warmup_repeat_radius > 0) m["warmup_kept"] += r.warmup_kept / c.batch;
      if (o.consistency_weight > 0) {
        m["consistency_loss"] += r.consistency_loss / c.batch;
        m["consistency_seen"] += r.consistency_seen / c.batch;
      }
      m["mean_reward"] += r.mean_reward / c.batch;
      m["rank_part"] += r.rank_part / c.batch;
      m["dist_part"] += r.dist_part / c.batch;
      m["visible_fraction"] += r.visible_fraction / c.batch;
      m["in_view_fraction"] += r.in_view_fraction / c.batch;
      m["forward_s"] += r.seconds_forward / local;
      m["reward_s"] += r.seconds_reward / local;
      m["w_rl"] = r.weights.rl;
      m["w_warmup"] = r.weights.warmup;
      m["entropy_weight"] = r.weights.entropy;
    }
    // Sum the metrics over ranks (the timing and weights are per rank: averaged / kept).
    std::vector<double> vals;
    for (const auto& [k, v] : m) vals.push_back(v);
    const bool ok = [&] {
      const bool updated = loop.Update(step, bad);
      if (!updated) {
        torch::NoGradGuard ng;
        size_t j = 0;
        for (auto& b : model->detector()->buffers()) b.copy_(saved[j++]);
      } else {
        dist.AverageBuffers(*model->detector());
      }
      return updated;
    }();
    if (ok) {
      vals = dist.SumScalars(vals);
      size_t j = 0;
      for (auto& [k, v] : m) {
        v = vals[j++];
        if (k == "forward_s" || k == "reward_s") v /= dist.world_size();
        if (k == "w_rl" || k == "w_warmup" || k == "entropy_weight") v /= dist.world_size();
      }
    }
    if (loop.WritesRowAt(step) && dist.is_main() && first_frames.defined()) {
      // The detector as extraction sees it (model-info --image): flat or collapsed maps show.
      loop.SetSnapshot(DetectorDiagnostics(model, first_frames));
    }
    loop.EndStep(step, m, ok, timer.Seconds());
    if (c.debug_exit_at_step == step + 1) std::_Exit(137);
    if (c.debug_signal_at_step == step + 1) std::raise(SIGTERM);
    if (bar) {
      if (ok) {
        char buf[96];
        std::snprintf(buf, sizeof(buf), "reward %.3f loss %.3f", m["mean_reward"], m["loss"]);
        bar->SetPostfix(buf);
      }
      bar->Tick();
    }
    if (loop.TooManyNans()) {
      ++step;
      break;
    }
  }
  if (bar) bar->Finish();
  TrainSummary s = loop.Finish(step, {{"stage", "policy"}, {"init", c.init}}, total.Seconds());
  if (dist.is_main()) {
    LogInfo("descriptor cache filled in " + FormatDuration(cache.fill_seconds()));
  }
  return s;
}

namespace {

// The photos of train-descriptor's warped pairs, without the held-out folders. Throws naming
// the flags when none is left.
std::vector<PhotoInfo> WarpedPairPhotos(const TrainDescriptorOptions& o) {
  PhotoLibraryOptions lib;
  if (!o.homography_packages.empty()) lib.packages = o.homography_packages;
  for (const auto& d : o.homography_dirs) lib.extra_dirs.emplace_back(d);
  std::vector<PhotoInfo> photos;
  try {
    photos = FindPhotos(lib);
  } catch (const std::exception& e) {
    THROW_USER_ERROR("--homography-fraction: no photos for the warped pairs (",
                     e.what(), "); install them or pass --homography-photos DIR");
  }
  std::vector<PhotoInfo> kept;
  for (const auto& p : photos) {
    bool held_out = false;
    for (const auto& dir : o.homography_holdout) {
      std::error_code ec;
      if (fs::equivalent(p.path.parent_path(), dir, ec)) held_out = true;
    }
    if (!held_out) kept.push_back(p);
  }
  if (kept.empty()) {
    THROW_USER_ERROR("--homography-fraction: every photo found is in a held-out folder ",
                     "(--homography-holdout)");
  }
  return kept;
}

// Replaces `images`/`corr` by a warped-photo pair when the draw of (seed, step, pair) says
// so; returns whether it did.
bool MaybeWarpedPair(const TrainDescriptorOptions& o, const std::vector<PhotoInfo>& photos,
                     int64_t step, int g, const CoarseCorrespondenceOptions& co,
                     at::Generator gen, torch::Tensor* images, Correspondences* corr) {
  if (o.homography_fraction <= 0) return false;
  const TrainCommonOptions& c = o.common;
  SceneRng rng(MixSeed(c.seed, uint64_t(step), uint64_t(g) + 1));
  if (!(rng.Uniform() < o.homography_fraction)) return false;
  HomographyGenOptions ho;
  ho.width = c.width;
  ho.height = c.height;
  ho.seed = c.seed;
  const double level = rng.Uniform(o.homography_level_min, o.homography_level_max);
  const WarpedPhotoPair pair = MakeWarpedPhotoPair(ho, photos, rng.Next(), level);
  std::array<double, 9> H;
  for (int i = 0; i < 9; ++i) H[i] = pair.H(i / 3, i % 3);
  *corr = HomographyCorrespondences(H, c.height, c.width, co, gen);
  cv::Mat rgb0, rgb1;
  cv::cvtColor(pair.image0, rgb0, cv::COLOR_BGR2RGB);
  cv::cvtColor(pair.image1, rgb1, cv::COLOR_BGR2RGB);
  *images = torch::stack({ImageTensor(rgb0), ImageTensor(rgb1)});
  return true;
}

}  // namespace

TrainSummary TrainDescriptor(const TrainDescriptorOptions& o) {
  o.Check();
  const TrainCommonOptions& c = o.common;
  const torch::Device device = TrainDevice(c);  // before any work: a bad --device fails fast
  Distributed dist(MakeDistOptions(c));
  if (c.batch % dist.world_size() != 0) {
    THROW_USER_ERROR("--batch ", c.batch, " must be a multiple of the world size ",
                     dist.world_size());
  }
  const int local = c.batch / dist.world_size();
  fs::create_directories(c.out);
  const TrainingIndex index = LoadIndex(c, 2, dist.is_main(), dist);
  CheckIndexFits(index, false, 2, c.index.empty() ? c.data : c.index);
  DataLoader loader(index, MakeLoaderOptions(c, LoaderOptions::Kind::kPairs));

  // libtorch seeds its default generator at random: a preset's random init (and so the
  // whole run) must depend on --seed only.
  torch::manual_seed(c.seed);
  TraqPoint model = ResolveModel(c.init);
  model->to(device);
  DescriptorLossOptions lo;
  CoarseCorrespondenceOptions co;
  co.max_matches = o.max_matches;
  std::vector<PhotoInfo> warped_photos;
  if (o.homography_fraction > 0) warped_photos = WarpedPairPhotos(o);
  Json config = {{"stage", "descriptor"},
                 {"common", CommonJson(c)},
                 {"min_correspondences", o.min_correspondences},
                 {"max_matches", o.max_matches},
                 {"homography_fraction", o.homography_fraction},
                 {"homography_level", {o.homography_level_min, o.homography_level_max}},
                 {"homography_packages", o.homography_packages},
                 {"homography_dirs", o.homography_dirs},
                 {"homography_holdout", o.homography_holdout},
                 {"homography_photos", warped_photos.size()},
                 {"temperature", lo.temperature},
                 {"focal_alpha", lo.focal_alpha},
                 {"focal_gamma", lo.focal_gamma},
                 {"focal_weight", lo.focal_weight},
                 {"model", model->config().ToJson()}};
  // Recorded only when set, so runs from before the option resume as they were.
  lo.local_negatives = o.local_negatives;
  if (o.local_negatives > 0) config["local_negatives"] = o.local_negatives;
  Loop loop(c, config, model, model->descriptor()->parameters(), &dist);
  loader.Seek(loop.start());
  std::unique_ptr<ProgressBar> bar;
  if (dist.is_main()) {
    bar = std::make_unique<ProgressBar>("train-descriptor", loop.end() - loop.start(), "step");
  }
  Timer total;
  int64_t step = loop.start();
  for (; step < loop.end(); ++step) {
    Timer timer;
    const Batch batch = loader.Next();
    loop.BeginStep();
    model->train();
    // Correspondences first: the loss is averaged over the valid pairs of ALL ranks.
    struct Pair {
      torch::Tensor images;
      Correspondences corr;
      int g;
    };
    std::vector<Pair> pairs;
    double skipped = 0, warped = 0;
    for (int i = 0; i < local; ++i) {
      const int g = dist.rank() * local + i;
      {
        torch::Tensor images;
        Correspondences corr;
        if (MaybeWarpedPair(o, warped_photos, step, g, co,
                            StepGenerator(Mix(c.seed, g), step), &images, &corr)) {
          ++warped;
          if (corr.cells0.size(0) < o.min_correspondences) {
            ++skipped;
          } else {
            pairs.push_back({images, corr, g});
          }
          continue;
        }
      }
      Sample s = batch.samples[g];
      for (auto& f : s.frames) ExactResize(&f, c.width, c.height);
      const auto& f0 = s.frames[0];
      const auto& f1 = s.frames[1];
      auto gen = StepGenerator(Mix(c.seed, g), step);
      Correspondences corr = CoarseCorrespondences(
          DepthTensor(f0.depth, c.height, c.width), DepthTensor(f1.depth, c.height, c.width),
          Matrix3Tensor(f0.K), Matrix3Tensor(f1.K),
          Matrix4Tensor(f1.cam_from_world * f0.cam_from_world.inverse()), co, gen);
      if (corr.cells0.size(0) < o.min_correspondences) {
        ++skipped;
        continue;
      }
      pairs.push_back({torch::stack({ImageTensor(f0.rgb), ImageTensor(f1.rgb)}), corr, g});
    }
    const double valid = dist.SumScalars({static_cast<double>(pairs.size())})[0];
    // Every rank fills the same keys: the metrics are summed with one collective.
    std::map<std::string, double> m = {{"loss", 0}, {"dual_softmax", 0}, {"matchability", 0},
                                       {"positive_prob", 0}, {"matches", 0}};
    bool bad = false;
    for (const auto& p : pairs) {
      // Dropout masks depend on (seed, step, pair), not on how pairs are spread over ranks.
      torch::manual_seed(Mix(Mix(c.seed, p.g), step));
      const auto dense = model->Describe(PadTo32(p.images.to(device)));
      const int64_t h = c.height / 4, w = c.width / 4;
      const auto desc = CropTo(dense.descriptors, h, w).to(torch::kCPU);
      const auto match = CropTo(dense.matchability, h, w).to(torch::kCPU);
      const auto parts = DescriptorPairLoss(desc[0], desc[1], match[0], match[1], p.corr, lo);
      torch::Tensor loss = parts.total / valid;
      if (DebugNan(c, step)) loss = loss * std::numeric_limits<float>::quiet_NaN();
      const double lv = loss.item<double>();
      if (!std::isfinite(lv)) {
        bad = true;
        continue;
      }
      loss.backward();
      m["loss"] += lv;
      m["dual_softmax"] += parts.dual_softmax.item<double>() / valid;
      m["matchability"] += parts.matchability.item<double>() / valid;
      m["positive_prob"] += parts.mean_positive_prob / valid;
      m["matches"] += static_cast<double>(p.corr.cells0.size(0)) / valid;
    }
    m["skipped_pairs"] = skipped;
    m["warped_pairs"] = warped;
    bool ok = false;
    if (valid > 0) {
      ok = loop.Update(step, bad);
      if (ok) dist.AverageBuffers(*model->descriptor());
    }
    std::vector<double> vals;
    for (const auto& [k, v] : m) vals.push_back(v);
    vals = dist.SumScalars(vals);
    size_t j = 0;
    for (auto& [k, v] : m) v = vals[j++];
    loop.EndStep(step, m, ok, timer.Seconds());
    if (c.debug_exit_at_step == step + 1) std::_Exit(137);
    if (c.debug_signal_at_step == step + 1) std::raise(SIGTERM);
    if (bar) {
      if (ok) {
        char buf[64];
        std::snprintf(buf, sizeof(buf), "loss %.3f", m["loss"]);
        bar->SetPostfix(buf);
      }
      bar->Tick();
    }
    if (loop.TooManyNans()) {
      ++step;
      break;
    }
  }
  if (bar) bar->Finish();
  return loop.Finish(step, {{"stage", "descriptor"}, {"init", c.init}}, total.Seconds());
}

namespace {

// Records libtorch's legacy CPU profiler events while alive; Rows() folds them into self times
// per op name (a PushRange's time minus that of the ranges nested in it, per thread).
class OpProfiler {
 public:
  explicit OpProfiler(bool on) : on_(on) {
    if (on_) {
      torch::autograd::profiler::enableProfilerLegacy(
          torch::profiler::impl::ProfilerConfig(torch::profiler::impl::ProfilerState::CPU));
    }
  }
  ~OpProfiler() {
    if (on_ && !done_) torch::autograd::profiler::disableProfilerLegacy();
  }
  std::vector<OpProfileRow> Rows(int steps, size_t top = 15) {
    if (!on_) return {};
    done_ = true;
    const auto lists = torch::autograd::profiler::disableProfilerLegacy();
    std::map<std::string, OpProfileRow> by_name;
    using Event = torch::autograd::profiler::LegacyEvent;
    using Kind = torch::autograd::profiler::EventKind;
    for (const auto& list : lists) {
      struct Open {
        const Event* event;
        double child_us;
      };
      std::vector<Open> stack;
      for (const auto& e : list) {
        if (e.kind() == Kind::PushRange) {
          stack.push_back({&e, 0.0});
        } else if (e.kind() == Kind::PopRange && !stack.empty()) {
          const Open open = stack.back();
          stack.pop_back();
          const double us = open.event->cpuElapsedUs(e);
          OpProfileRow& row = by_name[open.event->name()];
          row.name = open.event->name();
          row.self_ms += 1e-3 * (us - open.child_us);
          ++row.calls;
          if (!stack.empty()) stack.back().child_us += us;
        }
      }
    }
    std::vector<OpProfileRow> rows;
    for (auto& [name, row] : by_name) {
      row.self_ms /= steps;
      row.calls = (row.calls + steps - 1) / steps;
      rows.push_back(row);
    }
    std::sort(rows.begin(), rows.end(),
              [](const OpProfileRow& a, const OpProfileRow& b) { return a.self_ms > b.self_ms; });
    if (rows.size() > top) rows.resize(top);
    return rows;
  }

 private:
  bool on_;
  bool done_ = false;
};

}  // namespace

BenchTrainResult BenchTrain(const BenchTrainOptions& o) {
  o.Check();
  const std::string spec = o.device.empty() ? DefaultDevice() : o.device;
  const torch::Device device = ParseDevice(spec);
  TraqPoint model = ResolveModel(o.model);
  model->to(device);
  const int h = o.height, w = o.width, f = o.seq_len;
  torch::manual_seed(0);
  // Synthetic sequence: smooth random images, a fronto-parallel plane 4 m away, targets
  // translated sideways by a few centimetres (most points stay visible).
  Stage2Batch b;
  b.images = torch::nn::functional::interpolate(
                 torch::rand({f, 3, h / 8, w / 8}),
                 torch::nn::functional::InterpolateFuncOptions()
                     .size(std::vector<int64_t>{h, w})
                     .mode(torch::kBilinear)
                     .align_corners(false))
                 .unsqueeze(0);
  b.depths = torch::full({1, f, h, w}, 4.0f);
  auto k = torch::tensor({{0.8f * w, 0.f, w / 2.f}, {0.f, 0.8f * w, h / 2.f}, {0.f, 0.f, 1.f}});
  b.intrinsics = k.expand({1, f, 3, 3}).contiguous();
  std::vector<torch::Tensor> rel;
  for (int i = 1; i < f; ++i) {
    auto t = torch::eye(4);
    t[0][3] = 0.05f * i;
    rel.push_back(t);
  }
  b.target_from_ref = torch::stack(rel).unsqueeze(0);
  BenchTrainResult r;
  {
    Timer t;
    b.desc_maps = DescribeFrames(model, b.images[0]).unsqueeze(0);
    r.stage2_descriptor_cache_ms = 1e3 * t.Seconds();
  }
  TrainPolicyOptions po;
  Stage2Options s2 = MakeStage2Options(po, h, w);
  s2.frozen_bn = o.bn == "frozen";
  model->FreezeDescriptor(true);
  auto params = model->detector()->parameters();
  torch::optim::AdamW opt(params, torch::optim::AdamWOptions(2e-4).weight_decay(1e-4));
  const LogitsFn logits_fn = [&](const torch::Tensor& images) {
    return CropTo(model->DetectorLogits(PadTo32(images.to(device))), images.size(2),
                  images.size(3))
        .to(torch::kCPU);
  };
  model->train();
  model->descriptor()->eval();
  if (s2.frozen_bn) SetBatchNormTraining(*model->detector(), false);
  std::vector<double> fwd, rew, bwd, tot;
  std::unique_ptr<OpProfiler> profiler;
  // Returns the steps per second; `record` fills r's stage-2 figures and profile.
  auto time_stage2 = [&](bool record) {
    fwd.clear(), rew.clear(), bwd.clear(), tot.clear();
    for (int it = 0; it < o.warmup + o.iters; ++it) {
      if (it == o.warmup) profiler = std::make_unique<OpProfiler>(o.profile && record);
      Timer t;
      opt.zero_grad();
      // Step 1000 of 1000: past the warm-up, the full RL loss.
      auto res = Stage2Loss(logits_fn, b, 1000, 1000, s2, StepGenerator(0, it));
      Timer tb;
      res.loss.backward();
      torch::nn::utils::clip_grad_norm_(params, 1.0);
      opt.step();
      if (it < o.warmup) continue;
      fwd.push_back(res.seconds_forward);
      rew.push_back(res.seconds_reward);
      bwd.push_back(tb.Seconds());
      tot.push_back(t.Seconds());
    }
    if (record) {
      r.stage2_forward_ms = 1e3 * Median(fwd);
      r.stage2_reward_ms = 1e3 * Median(rew);
      r.stage2_backward_ms = 1e3 * Median(bwd);
      r.stage2_steps_per_s = 1.0 / Median(tot);
      r.stage2_profile = profiler->Rows(o.iters);
    }
    return 1.0 / Median(tot);
  };
  if (s2.frozen_bn) {
    // Baseline in the same process: the NCHW training path that frozen BatchNorm used before.
    model->detector()->channels_last_with_running_stats = false;
    r.stage2_nchw_steps_per_s = time_stage2(false);
    model->detector()->channels_last_with_running_stats = true;
  }
  time_stage2(true);

  // Stage 1: one pair (frames 0 and 1 of the sequence), backbone and encoder trained.
  model->FreezeDescriptor(false);
  model->train();
  auto dparams = model->descriptor()->parameters();
  torch::optim::AdamW opt1(dparams, torch::optim::AdamWOptions(2e-4).weight_decay(1e-4));
  const auto depth = b.depths[0][0];
  CoarseCorrespondenceOptions co;
  co.max_matches = o.max_matches;
  const auto corr = CoarseCorrespondences(depth, depth, k, k, b.target_from_ref[0][0], co);
  r.stage1_matches = corr.cells0.size(0);
  const auto pair = b.images[0].slice(0, 0, 2);
  auto time_stage1 = [&](bool fused) {
    DescriptorLossOptions lo;
    lo.fused_diagonal = fused;
    fwd.clear(), rew.clear(), bwd.clear(), tot.clear();
    for (int it = 0; it < o.warmup + o.iters; ++it) {
      if (it == o.warmup) profiler = std::make_unique<OpProfiler>(o.profile && fused);
      Timer t;
      opt1.zero_grad();
      const auto dense = model->Describe(PadTo32(pair.to(device)));
      const auto desc = CropTo(dense.descriptors, h / 4, w / 4).to(torch::kCPU);
      const auto match = CropTo(dense.matchability, h / 4, w / 4).to(torch::kCPU);
      const double tf = t.Seconds();
      Timer tl;
      const auto parts = DescriptorPairLoss(desc[0], desc[1], match[0], match[1], corr, lo);
      const double tloss = tl.Seconds();
      Timer tb;
      parts.total.backward();
      torch::nn::utils::clip_grad_norm_(dparams, 1.0);
      opt1.step();
      if (it < o.warmup) continue;
      fwd.push_back(tf);
      rew.push_back(tloss);
      bwd.push_back(tb.Seconds());
      tot.push_back(t.Seconds());
    }
  };
  time_stage1(false);
  r.stage1_baseline_loss_ms = 1e3 * Median(rew);
  r.stage1_baseline_backward_ms = 1e3 * Median(bwd);
  r.stage1_baseline_steps_per_s = 1.0 / Median(tot);
  time_stage1(true);
  r.stage1_profile = profiler->Rows(o.iters);
  r.stage1_forward_ms = 1e3 * Median(fwd);
  r.stage1_loss_ms = 1e3 * Median(rew);
  r.stage1_backward_ms = 1e3 * Median(bwd);
  r.stage1_steps_per_s = 1.0 / Median(tot);
  return r;
}

}  // namespace traqpoint
