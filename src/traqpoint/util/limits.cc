// Input size limits with environment overrides.
#include "traqpoint/util/limits.h"

#include <cstdlib>

#include "traqpoint/util/check.h"

namespace traqpoint {
namespace {

int64_t FromEnv(const char* name, int64_t fallback) {
  const char* v = std::getenv(name);
  if (!v || !*v) return fallback;
  char* end = nullptr;
  const long long n = std::strtoll(v, &end, 10);
  if (*end != '\0' || n <= 0)
    THROW_USER_ERROR("environment variable ", name, "='", v, "' must be a positive integer");
  return n;
}

}  // namespace

InputLimits CurrentLimits() {
  InputLimits l;
  l.max_image_side = FromEnv("TRAQPOINT_MAX_IMAGE_SIDE", l.max_image_side);
  l.max_image_pixels = FromEnv("TRAQPOINT_MAX_IMAGE_PIXELS", l.max_image_pixels);
  l.max_keypoints = FromEnv("TRAQPOINT_MAX_KEYPOINTS", l.max_keypoints);
  return l;
}

void CheckImageLimits(int64_t width, int64_t height, const std::string& what) {
  const InputLimits l = CurrentLimits();
  if (std::max(width, height) > l.max_image_side)
    THROW_USER_ERROR(what, ": ", width, "x", height, " exceeds the limit of ", l.max_image_side,
                     " px on the long side (set TRAQPOINT_MAX_IMAGE_SIDE to raise it)");
  if (width * height > l.max_image_pixels)
    THROW_USER_ERROR(what, ": ", width, "x", height, " = ", width * height,
                     " pixels exceeds the limit of ", l.max_image_pixels,
                     " (set TRAQPOINT_MAX_IMAGE_PIXELS to raise it)");
}

}  // namespace traqpoint
