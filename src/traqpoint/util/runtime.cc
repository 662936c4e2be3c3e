// Thread settings. Includes only ATen's parallel header, not torch/torch.h (cheap to compile).
#include "traqpoint/util/runtime.h"

#include <ATen/Parallel.h>

#include <opencv2/core.hpp>
#include <mutex>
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
