// The public header's few functions; the rest of libtraqpoint is the layers themselves.
#include "traqpoint/traqpoint.h"

#include "traqpoint/model/model_file.h"

namespace traqpoint {

const char* Version() { return TRAQPOINT_VERSION_STRING; }

std::filesystem::path ShippedModelPath() { return FindShippedModel(); }

}  // namespace traqpoint
