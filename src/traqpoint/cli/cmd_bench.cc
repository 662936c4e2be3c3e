// `traqpoint bench extract` / `bench match`: extraction and matching speed, all methods
// measured in the same run.
#include <cstdio>
#include <memory>

#include "traqpoint/cli/command.h"
#include "traqpoint/features/bench.h"
#include "traqpoint/util/runtime.h"

namespace traqpoint::cli {
namespace {

struct BenchExtractArgs {
  BenchExtractOptions options;
  bool include_base = false;
};

TRAQPOINT_COMMAND(
    "bench extract", "Median extraction time per image: TraqPoint presets vs SIFT and ORB",
    [](CLI::App& app) {
      auto a = std::make_shared<BenchExtractArgs>();
      AddDeviceOption(app);
      app.add_flag("--include-base", a->include_base, "Also time traqpoint-b (slow)");
      app.add_option("--width", a->options.width, "Image width")->capture_default_str();
      app.add_option("--height", a->options.height, "Image height")->capture_default_str();
      app.add_option("--max-keypoints", a->options.max_keypoints, "Keypoints per image")
          ->capture_default_str();
      app.add_option("--repeats", a->options.repeats, "Timed runs per method")
          ->capture_default_str();
      app.add_option("--image", a->options.images,
                     "Photo(s) to time on, resized to WxH (default: the installed Debian "
                     "photographs, up to --max-photos)")
          ->delimiter(',');
      app.add_option("--ops", a->options.ops,
                     "Also print the N libtorch ops with the most time in one more "
                     "extraction per method (model/op_count.h)")
          ->capture_default_str();
      app.add_flag("--ops-by-shape", a->options.ops_by_shape,
                   "One --ops row per op and input shapes");
      app.add_option("--max-photos", a->options.max_photos, "Installed photos used by default")
          ->capture_default_str();
      app.add_flag("--procedural", a->options.procedural,
                   "Time the demo's procedural image instead of photos");
      app.add_option("--methods", a->options.methods,
                     "Methods (comma-separated): presets, model files, sift, rootsift, orb, akaze")
          ->delimiter(',')
          ->capture_default_str();
      return [a]() {
        if (a->include_base)
          a->options.methods.insert(a->options.methods.begin() + 2, "traqpoint-b");
        std::fputs(FormatBenchExtract(BenchExtract(a->options)).c_str(), stdout);
        return 0;
      };
    });

int RunBenchFolder(const BenchFolderOptions& o) {
  const BenchFolderResult r = BenchFolder(o);
  std::fputs(FormatBenchFolder(o, r).c_str(), stdout);
  return r.outputs_equal ? 0 : 1;
}

TRAQPOINT_COMMAND(
    "bench folder",
    "Images per second over a folder: one process per image vs one process, serial and overlapped",
    [](CLI::App& app) {
      auto o = std::make_shared<BenchFolderOptions>();
      AddDeviceOption(app);
      app.add_option("folder", o->folder, "Folder (or list file) of images")->required();
      app.add_option("--model", o->model, "Extractor (as for `traqpoint extract`)")
          ->capture_default_str();
      app.add_option("--max-images", o->max_images, "First N images")->capture_default_str();
      app.add_option("--max-keypoints", o->max_keypoints, "Keypoints per image")
          ->capture_default_str();
      app.add_option("--resize", o->resize, "Long side in pixels (0 = keep)")->capture_default_str();
      app.add_option("--repeats", o->repeats, "In-process runs per mode (best kept)")
          ->capture_default_str();
      app.add_flag("!--no-processes", o->processes, "Skip the one-process-per-image timing");
      return [o]() {
        o->threads = NumThreads();
        return RunBenchFolder(*o);
      };
    });

TRAQPOINT_COMMAND(
    "bench match", "Dual-softmax matching speed vs a plain matrix multiply", [](CLI::App& app) {
      auto o = std::make_shared<BenchMatchOptions>();
      app.add_option("--num", o->num0, "Descriptors per image")->capture_default_str();
      app.add_option("--dim", o->dim, "Descriptor dimension")->capture_default_str();
      app.add_option("--repeats", o->repeats, "Timed runs")->capture_default_str();
      return [o]() {
        o->num1 = o->num0;
        std::fputs(FormatBenchMatch(*o, BenchMatch(*o)).c_str(), stdout);
        return 0;
      };
    });

}  // namespace
}  // namespace traqpoint::cli
