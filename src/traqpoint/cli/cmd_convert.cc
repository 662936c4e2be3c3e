// `traqpoint convert`: a reference PyTorch checkpoint (.pth) -> a TraqPoint model file.
#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>

#include "traqpoint/cli/command.h"
#include "traqpoint/model/model_io.h"
#include "traqpoint/model/name_map.h"
#include "traqpoint/model/pytorch_checkpoint.h"
#include "traqpoint/util/check.h"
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

}  // namespace
}  // namespace traqpoint::cli
