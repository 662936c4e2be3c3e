// Process-wide runtime settings: intra-op threads for libtorch and OpenCV.
#pragma once

namespace traqpoint {

// Number of hardware threads (at least 1).
int HardwareThreads();

// Sets libtorch's intra-op and OpenCV's thread counts. n <= 0 means HardwareThreads().
// libtorch defaults to 1 thread on our machines, so the CLI calls this at start-up.
void SetNumThreads(int n);

// Current libtorch intra-op thread count.
int NumThreads();

}  // namespace traqpoint
