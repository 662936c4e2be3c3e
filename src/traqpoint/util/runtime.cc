// Thread settings. Includes only ATen's parallel header, not torch/torch.h (cheap to compile).
#include "traqpoint/util/runtime.h"

#include <ATen/Parallel.h>

#include <opencv2/core.hpp>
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

}  // namespace traqpoint
