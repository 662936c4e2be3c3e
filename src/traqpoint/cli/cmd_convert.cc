// `traqpoint convert`: a reference PyTorch checkpoint (.pth) -> a TraqPoint model file.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <memory>
#include <optional>
#include <vector>

#include "traqpoint/cli/command.h"
#include "traqpoint/features/refine.h"
#include "traqpoint/model/model_io.h"
#include "traqpoint/model/name_map.h"
#include "traqpoint/model/pytorch_checkpoint.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"
#include "traqpoint/util/json.h"
#include "traqpoint/util/log.h"

namespace traqpoint::cli {
namespace {

struct ConvertOptions {
  std::string input;   // torch.save checkpoint (detected by content)
  std::string output;  // TraqPoint model file to write (atomically)
  std::string config;  // "" = infer from the shapes; else a preset name or a config JSON file
  bool list = false;   // print the tensors and exit

  void Check() const {
    if (!IsPytorchCheckpoint(input))
      THROW_USER_ERROR("convert: ", input, " is not a PyTorch zip checkpoint (torch.save >= 1.6)",
                       std::filesystem::exists(input) ? "" : ": file not found");
    if (output.empty() && !list) THROW_USER_ERROR("convert: OUT is required (or pass --list)");
  }
};

std::optional<ModelConfig> ConfigFromFlag(const std::string& flag) {
  if (flag.empty()) return std::nullopt;
  if (std::filesystem::exists(flag)) return ModelConfig::FromJson(ReadJsonFile(flag));
  return ModelConfig::Preset(flag);  // throws listing the presets
}

int Run(const ConvertOptions& o) {
  o.Check();
  if (o.list) {
    const PytorchCheckpoint c = ReadPytorchCheckpoint(o.input);
    for (const auto& [name, t] : c.tensors) {
      std::string shape;
      for (size_t i = 0; i < t.sizes.size(); ++i)
        shape += (i ? "," : "") + std::to_string(t.sizes[i]);
      std::printf("%-70s %-8s [%s]\n", name.c_str(), CheckpointDtypeName(t.dtype()).c_str(),
                  shape.c_str());
    }
    for (const auto& [name, v] : c.others) std::printf("%-70s %s\n", name.c_str(), v.c_str());
    std::printf("%zu tensors, %zu storages, stem '%s'\n", c.tensors.size(), c.num_storages,
                c.archive_stem.c_str());
    return 0;
  }
  NameMapReport report;
  TraqPoint model = LoadReferenceCheckpoint(o.input, ConfigFromFlag(o.config), &report);
  Json meta = {{"converted_from", std::filesystem::absolute(o.input).string()},
               {"stripped_prefix", report.stripped_prefix},
               {"filled_aliases", report.filled},
               {"dropped", report.dropped},
               {"ignored_entries", report.ignored_others},
               {"bare_dinov3_backbone", report.bare_dinov3_backbone}};
  SaveModel(o.output, model, meta);
  LogInfo("convert: " + o.input + " -> " + o.output + " (config " + model->config().name + ", " +
          std::to_string(CountParameters(*model)) + " parameters)");
  return 0;
}

TRAQPOINT_COMMAND("convert", "Convert a reference PyTorch checkpoint (.pth) to a model file",
                  [](CLI::App& app) {
  auto o = std::make_shared<ConvertOptions>();
  app.add_option("IN", o->input, "torch.save checkpoint (e.g. traqpoint_best.pth)")->required();
  app.add_option("OUT", o->output, "TraqPoint model file to write");
  app.add_option("--config", o->config,
                 "Architecture: preset name or config JSON (default: inferred from the shapes)");
  app.add_flag("--list", o->list, "Only list the checkpoint's tensors (name, dtype, shape)");
  return [o]() { return Run(*o); };
});

struct DeepenOptions {
  std::string input;   // TraqPoint model file
  std::string output;  // the deeper model file (atomically)
  std::vector<int> depths;
  uint64_t seed = 0;
};

// Largest |difference| of the dense descriptors of `a` and `b` on a fixed random image.
double DescriptorGap(TraqPoint& a, TraqPoint& b) {
  torch::NoGradGuard no_grad;
  a->eval();
  b->eval();
  torch::manual_seed(1);
  const torch::Tensor x = torch::rand({1, 3, 128, 160});
  const torch::Tensor da = a->Describe(x, false).descriptors;
  return (da - b->Describe(x, false).descriptors).abs().max().item<double>() /
         std::max(1e-12, da.abs().max().item<double>());
}

int RunDeepen(const DeepenOptions& o) {
  CheckFileExists(o.input, "deepen: MODEL");
  TraqPoint from = LoadModel(o.input);
  TraqPoint grown = DeepenBackbone(from, o.depths, o.seed);
  const double gap = DescriptorGap(from, grown);
  Json meta = {{"deepened_from", std::filesystem::absolute(o.input).string()},
               {"depths", o.depths},
               {"seed", o.seed}};
  SaveModel(o.output, grown, meta);
  std::printf("deepen: %s -> %s: %lld -> %lld parameters; descriptors differ by %.2g of their "
              "largest value\n",
              o.input.c_str(), o.output.c_str(), static_cast<long long>(CountParameters(*from)),
              static_cast<long long>(CountParameters(*grown)), gap);
  return 0;
}

TRAQPOINT_COMMAND("deepen",
                  "Add identity-initialised ConvNeXt blocks to a model's backbone (then train "
                  "it with train-descriptor --init)",
                  [](CLI::App& app) {
  auto o = std::make_shared<DeepenOptions>();
  app.add_option("MODEL", o->input, "TraqPoint model file")->required();
  app.add_option("--depths", o->depths, "New blocks per backbone stage, e.g. 1,1,2,1")
      ->required()
      ->delimiter(',');
  app.add_option("--seed", o->seed, "Random weights of the new blocks")->capture_default_str();
  app.add_option("-o,--output", o->output, "Model file to write")->required();
  return [o]() { return RunDeepen(*o); };
});

struct SetDetectorOptions {
  std::string input;          // TraqPoint model file
  std::string output;         // the model file with the new detector settings (atomically)
  std::string shift_average;  // "on" | "off" | "" (unchanged)
  float edge_ratio = -1;      // DetectorConfig::edge_ratio; < 0 = unchanged
  int edge_step = 0;          // DetectorConfig::edge_step; 0 = unchanged
  static constexpr int kUnchanged = std::numeric_limits<int>::min();
  int corner_window = kUnchanged;  // DetectorConfig::corner_window
};

// The same weights under other detector inference settings (DetectorConfig::shift_average,
// DetectorConfig::edge_ratio); a setting not given stays as the input file has it.
int RunSetDetector(const SetDetectorOptions& o) {
  CheckFileExists(o.input, "set-detector: MODEL");
  if (!o.shift_average.empty() && o.shift_average != "on" && o.shift_average != "off")
    THROW_USER_ERROR("set-detector: --shift-average must be on or off, got '", o.shift_average,
                     "'");
  if (o.shift_average.empty() && o.edge_ratio < 0 && o.edge_step == 0 &&
      o.corner_window == SetDetectorOptions::kUnchanged)
    THROW_USER_ERROR("set-detector: give --shift-average, --edge-ratio, --edge-step and/or "
                     "--corner-window");
  const bool corner_given = o.corner_window != SetDetectorOptions::kUnchanged;
  if (corner_given && (o.corner_window < 0 || o.corner_window > kMaxCornerWindow))
    THROW_USER_ERROR("set-detector: --corner-window must be in [0, ", kMaxCornerWindow,
                     "] px, got ", o.corner_window);
  if (o.edge_step < 0) THROW_USER_ERROR("set-detector: --edge-step must be >= 1, got ", o.edge_step);
  if (o.edge_ratio >= 0 && !(o.edge_ratio == 0 || (o.edge_ratio >= 1 && std::isfinite(o.edge_ratio))))
    THROW_USER_ERROR("set-detector: --edge-ratio must be 0 (off) or a finite value >= 1, got ",
                     o.edge_ratio);
  const ModelFileHeader header = ReadModelFileHeader(o.input);
  ModelConfig cfg = LoadModel(o.input)->config();
  if (!o.shift_average.empty()) cfg.detector.shift_average = o.shift_average == "on";
  if (o.edge_ratio >= 0) cfg.detector.edge_ratio = o.edge_ratio;
  if (o.edge_step > 0) cfg.detector.edge_step = o.edge_step;
  if (corner_given) cfg.detector.corner_window = o.corner_window;
  TraqPoint model(cfg);
  LoadWeights(model, o.input);
  Json meta = header.metadata.is_object() ? header.metadata : Json::object();
  meta["set_detector"] = {{"from", std::filesystem::absolute(o.input).string()},
                          {"shift_average", cfg.detector.shift_average},
                          {"edge_ratio", cfg.detector.edge_ratio},
                          {"edge_step", cfg.detector.edge_step},
                          {"corner_window", cfg.detector.corner_window}};
  SaveModel(o.output, model, meta);
  std::printf(
      "set-detector: %s -> %s: shift_average %s, edge_ratio %g, edge_step %d, corner_window %d\n",
      o.input.c_str(), o.output.c_str(), cfg.detector.shift_average ? "on" : "off",
      double(cfg.detector.edge_ratio), cfg.detector.edge_step, cfg.detector.corner_window);
  return 0;
}

TRAQPOINT_COMMAND("set-detector",
                  "Write a model file with the same weights and other detector settings",
                  [](CLI::App& app) {
  auto o = std::make_shared<SetDetectorOptions>();
  app.add_option("MODEL", o->input, "TraqPoint model file")->required();
  app.add_option("--shift-average", o->shift_average,
                 "on: the detector's logits are the mean over the image and its copies moved "
                 "1 px right, down and both (four passes; ours, removes the stride-2 pooling's "
                 "dependence on pixel parity); off: one pass (the reference). Unchanged if not "
                 "given");
  app.add_option("--edge-ratio", o->edge_ratio,
                 "Extraction drops keypoints on edges of the score map (SIFT's test on the 3x3 "
                 "Hessian of the logit: kept when tr^2/det < (r+1)^2/r; SIFT's r is 10; ours). "
                 "0 = off (the reference). Unchanged if not given");
  app.add_option("--edge-step", o->edge_step,
                 "px between the taps of --edge-ratio's central differences (>= 1; the "
                 "detector's map is smooth over a few px). Unchanged if not given");
  app.add_option("--corner-window", o->corner_window,
                 "Extraction moves each keypoint to the corner point of the image gradients "
                 "in the (2w+1)^2 px window around it (cv::cornerSubPix) and samples its "
                 "descriptor there (ours). 0 = off (the reference). Unchanged if not given");
  app.add_option("-o,--output", o->output, "Model file to write")->required();
  return [o]() { return RunSetDetector(*o); };
});

}  // namespace
}  // namespace traqpoint::cli
