// Data parallelism for the training loops: a c10d process group (Gloo on CPU; the same calls
// take NCCL in a CUDA build) that sums gradients, averages buffers and agrees on scalars.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace traqpoint {

struct DistributedOptions {
  int world_size = 1;       // number of processes; 1 = no process group at all
  int rank = 0;             // this process, 0 .. world_size-1
  // "file:///shared/path" (FileStore; the file must not exist before the run) or
  // "tcp://HOST:PORT" (TCPStore served by rank 0). Empty: env MASTER_ADDR / MASTER_PORT
  // (tcp) when world_size > 1.
  std::string init_method;
  int timeout_seconds = 300;  // how long collectives wait for the other ranks
  // Fills world_size / rank / init_method from RANK, WORLD_SIZE, MASTER_ADDR, MASTER_PORT
  // when the flags were left at their defaults.
  void FromEnvironment();
  bool Check() const;        // throws naming the bad flag
};

// One process group for the whole run. With world_size 1 every call is a no-op, so the
// training loop has a single code path.
class Distributed {
 public:
  explicit Distributed(const DistributedOptions& options);
  ~Distributed();
  Distributed(const Distributed&) = delete;
  Distributed& operator=(const Distributed&) = delete;

  int rank() const { return options_.rank; }
  int world_size() const { return options_.world_size; }
  bool is_main() const { return options_.rank == 0; }
  std::string backend() const;  // "none" | "gloo" | "nccl"

  // In-place sum over ranks of every defined gradient of `params` (flattened into one
  // buffer: one collective per step).
  void SumGradients(const std::vector<torch::Tensor>& params);
  // In-place mean over ranks of floating-point buffers (BatchNorm running statistics), so
  // every rank keeps identical model state.
  void AverageBuffers(torch::nn::Module& module);
  // Sum over ranks of a few doubles (NaN flags, counters, metric sums).
  std::vector<double> SumScalars(const std::vector<double>& values);
  // Copies rank 0's parameters and buffers to every rank (start of a run).
  void Broadcast(torch::nn::Module& module);
  void Barrier();

 private:
  struct Impl;
  DistributedOptions options_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace traqpoint
