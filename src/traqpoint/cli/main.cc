// Entry point of the `traqpoint` binary: dispatches to the registered subcommands.
#include <algorithm>
#include <cstdio>
#include <iostream>
#include <map>

#include "traqpoint/cli/command.h"
#include "traqpoint/features/matcher.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"
#include "traqpoint/util/log.h"
#include "traqpoint/util/progress.h"
#include "traqpoint/util/runtime.h"

namespace traqpoint::cli {

std::vector<Command>& Registry() {
  static std::vector<Command> commands;
  return commands;
}

namespace {
int g_threads = 0;
bool g_quiet = false;
std::string g_device = "cpu";
float g_min_probability = kDefaultMinProbability;
}  // namespace

void AddMinProbabilityOption(CLI::App& app) {
  app.add_option("--min-probability", g_min_probability,
                 "Dual-softmax matcher: keep mutual nearest neighbours with P >= this (the "
                 "reference's 0.01; higher = fewer, more precise matches)")
      ->capture_default_str();
}

void AddFlowOptions(CLI::App& app, RefineOptions* refine) {
  app.add_option("--flow-window", refine->flow_window,
                 "Photometric match refinement (any method, after --refine-radius): move each "
                 "matched keypoint of the second image to where pyramidal Lucas-Kanade tracks "
                 "its match, in a window this many px wide (odd; 0 = off)")
      ->capture_default_str();
  app.add_option("--flow-levels", refine->flow_levels,
                 "Pyramid levels of --flow-window above the full image")
      ->capture_default_str();
  app.add_option("--flow-max-shift", refine->flow_max_shift,
                 "--flow-window: a keypoint that Lucas-Kanade moves further than this (px) "
                 "keeps its place")
      ->capture_default_str();
  app.add_option("--flow-fb-max", refine->flow_fb_max,
                 "--flow-window: track each moved point back into the first image; a keypoint "
                 "whose round trip ends further than this (px) from its match keeps its place "
                 "(0 = no check)")
      ->capture_default_str();
  app.add_flag("--flow-normalize", refine->flow_normalize,
               "--flow-window: run Lucas-Kanade on locally normalised images (robust to "
               "exposure and gain changes between the two)");
}

void AddRefineOptions(CLI::App& app, RefineOptions* refine) {
  app.add_option("--refine-radius", refine->radius,
                 "Match refinement (TraqPoint): move each matched keypoint of the second image "
                 "to the most similar descriptor within this many px (0 = off)")
      ->capture_default_str();
  app.add_option("--refine-step", refine->step, "Grid step of --refine-radius, px")
      ->capture_default_str();
  AddFlowOptions(app, refine);
  AddSubpixelOption(app, &refine->subpixel);
  AddNmsRadiusOption(app, &refine->nms_radius);
}

void AddNmsRadiusOption(CLI::App& app, int* radius) {
  app.add_option("--nms-radius", *radius,
                 "TraqPoint keypoints: NMS window radius in px (the window is 2r+1 wide; the "
                 "reference's 2). Larger = keypoints further apart")
      ->capture_default_str();
}

void AddSubpixelOption(CLI::App& app, std::string* subpixel) {
  app.add_option("--subpixel", *subpixel,
                 "TraqPoint keypoints below the pixel: softargmax (the reference's 5x5 "
                 "soft-argmax of the scores) | parabola (a parabola per axis on the logits)")
      ->capture_default_str();
}

void AddDeviceOption(CLI::App& app) {
  app.add_option("--device", g_device,
                 "Where the network runs: cpu, cuda or cuda:N (needs a CUDA libtorch)")
      ->capture_default_str();
}

void AddCommonOptions(CLI::App& app) {
  app.add_option("--threads", g_threads,
                 "Intra-op threads for libtorch and OpenCV (default: all cores)");
  app.add_flag("--quiet", g_quiet, "Only print warnings and errors");
}

namespace {

void PrintUsage(const std::vector<Command>& cmds) {
  std::printf(
      "traqpoint: learned keypoints trained with track-aware policy gradients\n\n"
      "Usage: traqpoint <command> [options]   (traqpoint <command> --help for details)\n\n"
      "Commands:\n");
  for (const auto& c : cmds) std::printf("  %-22s %s\n", c.name.c_str(), c.summary.c_str());
}

}  // namespace
}  // namespace traqpoint::cli

int main(int argc, char** argv) {
  using namespace traqpoint;
  using namespace traqpoint::cli;
  InstallCleanupOnSignals();  // Ctrl-C / kill: no temporary file is left behind
  std::vector<Command> cmds = Registry();
  std::sort(cmds.begin(), cmds.end(),
            [](const Command& a, const Command& b) { return a.name < b.name; });
  if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h" ||
      std::string(argv[1]) == "help") {
    PrintUsage(cmds);
    return argc < 2 ? 1 : 0;
  }
  if (std::string(argv[1]) == "--version") {
    std::printf("traqpoint 0.1.0\n");
    return 0;
  }
  // Longest match first: "eval pose" before "eval".
  const Command* chosen = nullptr;
  int consumed = 0;
  for (const auto& c : cmds) {
    std::vector<std::string> words;
    size_t start = 0, pos;
    while ((pos = c.name.find(' ', start)) != std::string::npos) {
      words.push_back(c.name.substr(start, pos - start));
      start = pos + 1;
    }
    words.push_back(c.name.substr(start));
    if (int(words.size()) >= argc) continue;
    bool ok = true;
    for (size_t i = 0; i < words.size(); ++i) ok = ok && words[i] == argv[1 + i];
    if (ok && int(words.size()) > consumed) {
      chosen = &c;
      consumed = int(words.size());
    }
  }
  if (!chosen) {
    // A group name alone ("eval") lists its members.
    const std::string group = argv[1];
    bool any = false;
    for (const auto& c : cmds) {
      if (c.name.rfind(group + " ", 0) == 0) {
        if (!any) std::printf("Commands of 'traqpoint %s':\n", group.c_str());
        std::printf("  %-22s %s\n", c.name.c_str(), c.summary.c_str());
        any = true;
      }
    }
    if (any) return 0;
    std::fprintf(stderr, "error: unknown command '%s' (see traqpoint --help)\n", argv[1]);
    return 2;
  }
  CLI::App app(chosen->summary, "traqpoint " + chosen->name);
  AddCommonOptions(app);
  std::function<int()> run;
  try {
    run = chosen->setup(app);
    std::vector<std::string> args;
    for (int i = argc - 1; i > consumed; --i) args.emplace_back(argv[i]);
    app.parse(args);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  try {
    if (g_quiet) {
      SetLogLevel(LogLevel::kWarn);
      SetProgressQuiet(true);
    }
    SetNumThreads(g_threads);
    ReuseFreedMemory();
    SetDefaultDevice(g_device);
    SetDefaultMinProbability(g_min_probability);
    return run();
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}
