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
  l.max_archive_member_bytes =
      FromEnv("TRAQPOINT_MAX_ARCHIVE_MEMBER_BYTES", l.max_archive_member_bytes);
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

void CheckArchiveMemberSize(uint64_t declared_bytes, int64_t compressed_bytes, bool deflated,
                            const std::string& what) {
  const InputLimits l = CurrentLimits();
  if (declared_bytes > uint64_t(l.max_archive_member_bytes))
    THROW_USER_ERROR(what, ": declares ", declared_bytes, " bytes uncompressed, more than the "
                     "limit of ", l.max_archive_member_bytes,
                     " (set TRAQPOINT_MAX_ARCHIVE_MEMBER_BYTES to raise it)");
  if (compressed_bytes < 0) return;
  // A stored member holds its bytes as they are; deflate's best ratio is 1032:1 (a run of
  // 258-byte matches, 2 bits each), plus a few bytes of block headers.
  const uint64_t most = deflated ? uint64_t(compressed_bytes) * 1032 + 1024
                                 : uint64_t(compressed_bytes);
  if (declared_bytes > most)
    THROW_USER_ERROR(what, ": corrupt archive header: declares ", declared_bytes,
                     " bytes uncompressed from ", compressed_bytes, " compressed bytes, more "
                     "than ", deflated ? "deflate can expand to" : "a stored member holds");
}

}  // namespace traqpoint
