// `traqpoint extract`: an image, a folder or a list file -> features.h5 (hloc layout).
#include <cstdio>
#include <memory>

#include "traqpoint/cli/command.h"
#include "traqpoint/features/extractor.h"
#include "traqpoint/features/pipeline.h"

namespace traqpoint::cli {
namespace {

struct ExtractArgs {
  std::string input, image_dir, output = "features.h5";
  ExtractorOptions extractor;
};

TRAQPOINT_COMMAND(
    "extract", "Detect and describe keypoints of images into features.h5", [](CLI::App& app) {
      auto a = std::make_shared<ExtractArgs>();
      AddDeviceOption(app);
      app.add_option("input", a->input,
                     "An image, a folder of images (recursive), or a list file (one image "
                     "per line)")
          ->required();
      app.add_option("--model", a->extractor.model,
                     "auto (the shipped trained model), preset (traqpoint-s, ...; random "
                     "weights), TraqPoint model file, PRESET:weights.pth, or a baseline: sift, "
                     "rootsift, orb, akaze")
          ->capture_default_str();
      app.add_option("--max-keypoints", a->extractor.max_keypoints, "Keypoints per image (top-k)")
          ->capture_default_str();
      app.add_option("--resize", a->extractor.resize,
                     "Resize so the long side has this many pixels (0: keep); keypoints are "
                     "given in the original image")
          ->capture_default_str();
      app.add_option("--score-threshold", a->extractor.score_threshold,
                     "TraqPoint: drop keypoints with score <= this (after top-k)")
          ->capture_default_str();
      AddSubpixelOption(app, &a->extractor.subpixel);
      AddNmsRadiusOption(app, &a->extractor.nms_radius);
      app.add_flag("--reference-quirk", a->extractor.reference_coordinate_quirk,
                   "Reproduce the reference code's (w-1)/w keypoint scaling (parity only)");
      app.add_option("--image-dir", a->image_dir,
                     "Folder the names of a list file are relative to (default: the list's "
                     "folder)");
      app.add_option("--output,-o", a->output, "features.h5 to write")->capture_default_str();
      return [a]() {
        a->extractor.Check();
        const auto images = CollectImages(a->input, a->image_dir);
        const auto extractor = CreateExtractor(a->extractor);
        ExtractToFile(images, *extractor, a->output);
        std::printf("%s: %zu image(s), %s -> %s\n", extractor->name().c_str(), images.size(),
                    a->input.c_str(), a->output.c_str());
        return 0;
      };
    });

}  // namespace
}  // namespace traqpoint::cli
