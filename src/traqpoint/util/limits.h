// Bounds on input sizes, so that a hostile or mistaken input is refused at once with a message
// naming the limit, instead of allocating without bound. Each limit can be raised with an
// environment variable (read at every check).
#pragma once

#include <cstdint>
#include <string>

namespace traqpoint {

struct InputLimits {
  int64_t max_image_side = 16384;         // TRAQPOINT_MAX_IMAGE_SIDE: longest side (px)
  int64_t max_image_pixels = 50'000'000;  // TRAQPOINT_MAX_IMAGE_PIXELS: width x height
  int64_t max_keypoints = 1'000'000;      // TRAQPOINT_MAX_KEYPOINTS: --max-keypoints
};

// The defaults above, each replaced by its environment variable when that is set to a
// positive integer (a malformed value is an error naming the variable).
InputLimits CurrentLimits();

// Throws a user error "<what>: WxH exceeds the limit of ... (set TRAQPOINT_MAX_... to raise
// it)" when either image limit is exceeded.
void CheckImageLimits(int64_t width, int64_t height, const std::string& what);

}  // namespace traqpoint
