// Extractor factory: OpenCV baselines by name, anything else is a TraqPoint model spec.
#include "traqpoint/features/extractor.h"

#include <algorithm>
#include <filesystem>

#include "traqpoint/features/baselines.h"
#include "traqpoint/model/config.h"
#include "traqpoint/model/model_file.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/limits.h"

namespace traqpoint {

bool ExtractorOptions::Check() const {
  if (model.empty()) THROW_USER_ERROR("--model must not be empty");
  if (max_keypoints <= 0)
    THROW_USER_ERROR("--max-keypoints must be > 0, got ", max_keypoints);
  if (resize < 0) THROW_USER_ERROR("--resize must be >= 0 (0 = keep size), got ", resize);
  if (resize > 0 && resize < 32) THROW_USER_ERROR("--resize must be >= 32, got ", resize);
  if (subpixel != "softargmax" && subpixel != "parabola")
    THROW_USER_ERROR("--subpixel must be softargmax or parabola, got '", subpixel, "'");
  if (nms_radius < 1 || nms_radius > kMaxNmsRadius)
    THROW_USER_ERROR("--nms-radius must be in [1, ", kMaxNmsRadius, "] px, got ", nms_radius);
  const InputLimits limits = CurrentLimits();
  if (resize > limits.max_image_side)
    THROW_USER_ERROR("--resize ", resize, " exceeds the limit of ", limits.max_image_side,
                     " px on the long side (set TRAQPOINT_MAX_IMAGE_SIDE to raise it)");
  if (max_keypoints > limits.max_keypoints)
    THROW_USER_ERROR("--max-keypoints ", max_keypoints, " exceeds the limit of ",
                     limits.max_keypoints, " (set TRAQPOINT_MAX_KEYPOINTS to raise it)");
  if (!device.empty() && device != "cpu" && device != "cuda" && device.rfind("cuda:", 0) != 0)
    THROW_USER_ERROR("--device must be cpu, cuda or cuda:N, got '", device, "'");
  return true;
}

cv::Mat Extractor::DescribeAt(const cv::Mat&, const cv::Mat&) {
  THROW_USER_ERROR(name(), " has no dense descriptor map: descriptors at given points (and "
                   "--refine-radius) need a TraqPoint model");
}

bool IsBaselineName(const std::string& name) {
  return name == "sift" || name == "rootsift" || name == "orb" || name == "akaze";
}

std::unique_ptr<Extractor> CreateExtractor(const ExtractorOptions& options_in) {
  options_in.Check();
  ExtractorOptions options = options_in;
  options.model = ResolveAutoModel(options.model);
  if (IsBaselineName(options.model)) return CreateBaselineExtractor(options.model, options);
  const auto presets = ModelConfig::PresetNames();
  const bool preset =
      std::find(presets.begin(), presets.end(), options.model) != presets.end();
  const bool combined = options.model.find(':') != std::string::npos;
  if (!preset && !combined && !std::filesystem::exists(options.model)) {
    std::string known;
    for (const auto& p : presets) known += p + ", ";
    THROW_USER_ERROR("--model '", options.model, "': no such model file, and not a preset (",
                     known, "or a baseline: sift, rootsift, orb, akaze)");
  }
  return CreateTraqPointExtractor(options);
}

}  // namespace traqpoint
