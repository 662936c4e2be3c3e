// Subcommand registry of the `traqpoint` binary. Each cmd_*.cc registers its commands with
// TRAQPOINT_COMMAND; a command only parses and checks options, then calls the library.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <string>
#include <vector>

#include "traqpoint/features/refine.h"

namespace traqpoint::cli {

struct Command {
  std::string name;     // "extract", "eval pose", "bench extract" (space = nested group)
  std::string summary;  // one line for `traqpoint --help`
  // Fills `app` with the command's options and returns the function to run after parsing.
  std::function<std::function<int()>(CLI::App& app)> setup;
};

std::vector<Command>& Registry();

struct Registrar {
  explicit Registrar(Command c) { Registry().push_back(std::move(c)); }
};

// Options every command has (--threads, --quiet); applied before the command runs.
void AddCommonOptions(CLI::App& app);

// --device cpu|cuda|cuda:N for a command that runs the network: sets DefaultDevice()
// (util/runtime.h) before the command runs, so every extractor it creates uses it.
void AddDeviceOption(CLI::App& app);

// --min-probability P for a command that matches TraqPoint descriptors with the dual-softmax
// matcher: sets DefaultMinProbability() (features/matcher.h) before the command runs.
void AddMinProbabilityOption(CLI::App& app);

// --flow-window, --flow-levels, --flow-max-shift, --flow-fb-max (features/refine.h) into
// *refine: part of AddRefineOptions, alone for `eval sfm` (one position per keypoint there).
void AddFlowOptions(CLI::App& app, RefineOptions* refine);
// --refine-radius R and --refine-step S (features/refine.h) into *refine, for a command that
// matches pairs of images: TraqPoint's matched keypoints of the second image move to the most
// similar descriptor within R px. Also the flow options above.
void AddRefineOptions(CLI::App& app, RefineOptions* refine);  // + --subpixel, --nms-radius
// --subpixel: ExtractorOptions::subpixel.
void AddSubpixelOption(CLI::App& app, std::string* subpixel);
// --nms-radius: ExtractorOptions::nms_radius.
void AddNmsRadiusOption(CLI::App& app, int* radius);

}  // namespace traqpoint::cli

#define TRAQPOINT_CONCAT_INNER_(a, b) a##b
#define TRAQPOINT_CONCAT_(a, b) TRAQPOINT_CONCAT_INNER_(a, b)
// TRAQPOINT_COMMAND("extract", "Detect and describe keypoints", [](CLI::App& app) {...});
#define TRAQPOINT_COMMAND(name, summary, setup)                           \
  static ::traqpoint::cli::Registrar TRAQPOINT_CONCAT_(kRegistrar_, __LINE__)( \
      ::traqpoint::cli::Command{name, summary, setup})
