// Thread settings. Includes only ATen's parallel header, not torch/torch.h (cheap to compile).
#include "traqpoint/util/runtime.h"

#include <ATen/Parallel.h>

#include <malloc.h>

#include <cstdlib>
#include <cstring>
#include <opencv2/core.hpp>
#include <mutex>
#include <limits>
#include <thread>

namespace traqpoint {

int HardwareThreads() {
  const unsigned n = std::thread::hardware_concurrency();
  return n == 0 ? 1 : int(n);
}

void SetNumThreads(int n) {
  if (n <= 0) n = HardwareThreads();
  at::set_num_threads(n);
  cv::setNumThreads(n);
}

int NumThreads() { return at::get_num_threads(); }

bool ReuseFreedMemory() {
  const char* env = std::getenv("TRAQPOINT_MALLOC");
  if (env != nullptr && std::strcmp(env, "system") == 0) return false;
  // mallopt returns 1 on success. The trim threshold is a signed int: INT_MAX (2 GiB) keeps
  // every freed top of the heap below that, i.e. all of it in practice.
  const bool mmap_off = mallopt(M_MMAP_MAX, 0) == 1;
  const bool trim_off = mallopt(M_TRIM_THRESHOLD, std::numeric_limits<int>::max()) == 1;
  return mmap_off && trim_off;
}

namespace {
std::mutex g_device_mutex;
std::string g_device = "cpu";
}  // namespace

void SetDefaultDevice(const std::string& device) {
  std::lock_guard<std::mutex> lock(g_device_mutex);
  g_device = device.empty() ? "cpu" : device;
}

std::string DefaultDevice() {
  std::lock_guard<std::mutex> lock(g_device_mutex);
  return g_device;
}

}  // namespace traqpoint
