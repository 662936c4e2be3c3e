// Process-wide runtime settings: intra-op threads for libtorch and OpenCV, and how glibc's
// malloc treats the large blocks tensors live in.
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

// Makes glibc's malloc keep freed memory for reuse instead of handing it back to the kernel.
// By default every block above 32 MiB is a fresh mmap and every freed heap top above 128 KiB
// is trimmed, so each large tensor of a forward pass (a 640x480 map of 64 channels is 75 MiB)
// page-faults all of its pages again; on our 2-core VMs that was two thirds of the shipped
// model's forward time (`traqpoint model-info`, docs/model.md). This turns off mmap for
// allocations (M_MMAP_MAX 0) and heap trimming (M_TRIM_THRESHOLD): the resident size then
// stays at its high-water mark, which a process that runs the network reaches anyway.
// The CLI and the Python module call it at start-up; TRAQPOINT_MALLOC=system (environment)
// makes this a no-op. Returns whether the settings were applied.
bool ReuseFreedMemory();

// The device an ExtractorOptions with an empty `device` runs on ("cpu" unless set; the CLI's
// --device sets it). The text is checked where a model is placed (model/model_io.h ParseDevice).
void SetDefaultDevice(const std::string& device);
std::string DefaultDevice();

}  // namespace traqpoint
