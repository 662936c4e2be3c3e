// OpenCV baseline extractors (SIFT, RootSIFT, ORB, AKAZE) behind the Extractor interface.
#pragma once

#include <memory>
#include <string>

#include "traqpoint/features/extractor.h"

namespace traqpoint {

// `name` is "sift", "rootsift", "orb" or "akaze" (see IsBaselineName). Keeps the
// options.max_keypoints strongest keypoints by detector response.
std::unique_ptr<Extractor> CreateBaselineExtractor(const std::string& name,
                                                   const ExtractorOptions& options);

// Keypoints of `image` resized so its long side is `long_side` (0: unchanged) map back to
// the original with this factor: x_orig = (x + 0.5) * scale - 0.5. Returns the resized
// image (or `image` itself) and sets *scale_x, *scale_y.
cv::Mat ResizeLongSide(const cv::Mat& image, int long_side, float* scale_x, float* scale_y);

// Throws a user error for an empty image, and converts BGR/BGRA/gray 8-bit to gray.
cv::Mat ToGray(const cv::Mat& image);

}  // namespace traqpoint
