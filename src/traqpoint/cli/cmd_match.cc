// `traqpoint match`: two images -> matches drawn into a PNG; or a pair list + features.h5
// -> matches.h5 (hloc layout).
#include <cstdio>
#include <filesystem>
#include <memory>

#include "traqpoint/cli/command.h"
#include "traqpoint/features/extractor.h"
#include "traqpoint/features/h5io.h"
#include "traqpoint/features/pipeline.h"
#include "traqpoint/features/refine.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"

namespace traqpoint::cli {
namespace {

struct MatchArgs {
  std::vector<std::string> images;
  std::string pairs, features, output;
  std::string matcher = "auto";
  ExtractorOptions extractor;
  MatcherOptions options;
  RefineOptions refine;
};

TRAQPOINT_COMMAND(
    "match", "Match two images (PNG drawing) or a pair list of features.h5 (matches.h5)",
    [](CLI::App& app) {
      auto a = std::make_shared<MatchArgs>();
      app.add_option("images", a->images, "Two images to extract and match")->expected(0, 2);
      app.add_option("--pairs", a->pairs, "Pair list ('name0 name1' per line); needs --features");
      app.add_option("--features", a->features, "features.h5 written by `traqpoint extract`");
      app.add_option("--output,-o", a->output,
                     "Output: PNG for two images (default matches.png), matches.h5 for "
                     "--pairs (default matches.h5)");
      app.add_option("--matcher", a->matcher,
                     "auto (the method's default), dual-softmax, mnn, ratio, hamming-ratio, "
                     "hamming-mnn")
          ->capture_default_str();
      app.add_option("--ratio", a->options.ratio, "Lowe ratio")->capture_default_str();
      app.add_option("--min-probability", a->options.min_probability,
                     "Dual-softmax probability threshold")
          ->capture_default_str();
      app.add_option("--model", a->extractor.model,
                     "Two-image mode: extractor (as for `traqpoint extract`)")
          ->capture_default_str();
      app.add_option("--max-keypoints", a->extractor.max_keypoints, "Two-image mode: top-k")
          ->capture_default_str();
      app.add_option("--resize", a->extractor.resize, "Two-image mode: long side (0: keep)")
          ->capture_default_str();
      AddRefineOptions(app, &a->refine);
      return [a]() {
        a->refine.Check();
        a->refine.CopyDetectionOptionsTo(&a->extractor);
        if (!a->pairs.empty()) {
          if (!a->images.empty()) THROW_USER_ERROR("give either two images or --pairs, not both");
          if (a->refine.radius > 0 || a->refine.flow_window > 0)
            THROW_USER_ERROR("--refine-radius and --flow-window need the images (two-image "
                             "mode), not --pairs");
          if (a->refine.subpixel != "softargmax")
            THROW_USER_ERROR("--subpixel acts at extraction: give it to `traqpoint extract`, "
                             "not to match --pairs");
          if (a->refine.nms_radius != RefineOptions().nms_radius)
            THROW_USER_ERROR("--nms-radius acts at extraction: give it to `traqpoint extract`, "
                             "not to match --pairs");
          if (a->features.empty()) THROW_USER_ERROR("--pairs needs --features FEATURES.h5");
          const auto pairs = ReadPairs(a->pairs);
          CheckFileExists(a->features, "--features file");
          if (a->matcher == "auto") {
            const Features f = ReadFeatures(a->features, pairs.front().first);
            a->matcher = f.binary() ? "hamming-ratio" : "dual-softmax";
          }
          a->options.method = a->matcher;
          a->options.Check();
          const std::string out = a->output.empty() ? "matches.h5" : a->output;
          const int64_t n = MatchPairsToFile(pairs, a->features, a->options, out);
          std::printf("%zu pair(s), %lld matches (%s) -> %s\n", pairs.size(),
                      static_cast<long long>(n), a->matcher.c_str(), out.c_str());
          return 0;
        }
        if (a->images.size() != 2)
          THROW_USER_ERROR("give two images, or --pairs LIST --features FEATURES.h5");
        a->extractor.Check();
        if (a->matcher != "auto") {
          a->options.method = a->matcher;
          a->options.Check();
        }
        const cv::Mat img0 = ReadImage(a->images[0]);
        const cv::Mat img1 = ReadImage(a->images[1]);
        const auto extractor = CreateExtractor(a->extractor);
        if (a->matcher == "auto") a->options.method = extractor->default_matcher();
        const Features f0 = extractor->Extract(img0);
        Features f1 = extractor->Extract(img1);
        const Matches m = MatchDescriptors(f0.descriptors, f1.descriptors, a->options);
        if (a->refine.radius > 0 && !extractor->dense())
          THROW_USER_ERROR("--refine-radius needs a TraqPoint model; ", extractor->name(),
                           " has no dense descriptor map (--flow-window works for any method)");
        if (a->refine.radius > 0 || a->refine.flow_window > 0)
          f1.keypoints = RefineMatches(*extractor, img0, img1, f0, f1, m, a->refine);
        const std::string out = a->output.empty() ? "matches.png" : a->output;
        WriteImageAtomically(out, DrawMatches(img0, f0, img1, f1, m));
        std::printf("%s: %d and %d keypoints, %d matches (%s) -> %s\n",
                    extractor->name().c_str(), f0.size(), f1.size(), m.num_matches(),
                    a->options.method.c_str(), out.c_str());
        return 0;
      };
    });

}  // namespace
}  // namespace traqpoint::cli
