// Out-of-line part of the check macros.
#include "traqpoint/util/check.h"

#include <filesystem>

namespace traqpoint::internal {

void ThrowCheck(const char* file, int line, const std::string& msg) {
  throw Error(Concat(std::filesystem::path(file).filename().string(), ":", line, ": ", msg));
}

}  // namespace traqpoint::internal
