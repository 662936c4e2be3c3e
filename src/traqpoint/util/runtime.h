// Process-wide runtime settings: intra-op threads for libtorch and OpenCV.
#pragma once

#include <string>

namespace traqpoint {

// Number of hardware threads (at least 1).
int HardwareThreads();

// Sets libtorch's intra-op and OpenCV's thread counts. n <= 0 means HardwareThreads().
// libtorch defaults to 1 thread on our machines, so the CLI calls this at start-up.
void SetNumThreads(int n);

// Current libtorch intra-op thread count.
int NumThreads();

// The device an ExtractorOptions with an empty `device` runs on ("cpu" unless set; the CLI's
// --device sets it). The text is checked where a model is placed (model/model_io.h ParseDevice).
void SetDefaultDevice(const std::string& device);
std::string DefaultDevice();

}  // namespace traqpoint
