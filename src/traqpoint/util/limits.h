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
  // TRAQPOINT_MAX_ARCHIVE_MEMBER_BYTES: the uncompressed size an archive member (an .npz
  // member) may declare; the buffer is allocated from that header field.
  int64_t max_archive_member_bytes = int64_t(4) << 30;
};

// The defaults above, each replaced by its environment variable when that is set to a
// positive integer (a malformed value is an error naming the variable).
InputLimits CurrentLimits();

// Throws a user error "<what>: WxH exceeds the limit of ... (set TRAQPOINT_MAX_... to raise
// it)" when either image limit is exceeded.
void CheckImageLimits(int64_t width, int64_t height, const std::string& what);

// Checks the sizes an archive member declares before its buffer is allocated: the limit
// above, and (compressed_bytes >= 0 and deflated) the most that deflate can expand to, about
// 1032 x the compressed size (a larger claim is a corrupt or hostile header). `what` names the
// archive and the member.
void CheckArchiveMemberSize(uint64_t declared_bytes, int64_t compressed_bytes, bool deflated,
                            const std::string& what);

}  // namespace traqpoint
