// `traqpoint info`: versions, thread count and BLAS in use (for bug reports).
#include <ATen/Parallel.h>
#include <torch/cuda.h>

#include <cstdio>
#include <fstream>
#include <opencv2/core.hpp>

#include "traqpoint/cli/command.h"
#include "traqpoint/model/model_file.h"
#include "traqpoint/util/runtime.h"

namespace traqpoint::cli {
namespace {

std::string BlasLibrary() {
  std::ifstream maps("/proc/self/maps");
  std::string line;
  while (std::getline(maps, line)) {
    const auto pos = line.find("libblas");
    const auto pos2 = line.find("openblas");
    if (pos != std::string::npos || pos2 != std::string::npos) return line.substr(line.find('/'));
  }
  return "unknown";
}

TRAQPOINT_COMMAND("info", "Print versions, threads and the BLAS in use", [](CLI::App& app) {
  return []() {
    std::printf("traqpoint 0.1.0\n");
    const auto model = FindShippedModel();
    std::printf("model auto: %s\n", model.empty() ? "(none found)" : model.c_str());
    std::printf("model search path:");
    for (const auto& d : ShippedModelDirs()) std::printf(" %s", d.c_str());
    std::printf("\n");
    std::printf("threads: %d (hardware %d)\n", NumThreads(), HardwareThreads());
    std::printf("opencv: %s\n", CV_VERSION);
    std::printf("aten parallel: %s\n", at::get_parallel_info().c_str());
    std::printf("blas: %s\n", BlasLibrary().c_str());
    if (torch::cuda::is_available())
      std::printf("cuda: available, %d device(s)\n", int(torch::cuda::device_count()));
    else
      std::printf("cuda: not available (--device cpu only)\n");
    return 0;
  };
});

}  // namespace
}  // namespace traqpoint::cli
