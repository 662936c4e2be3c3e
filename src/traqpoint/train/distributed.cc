// c10d process group for data-parallel training (see distributed.h).
#include "traqpoint/train/distributed.h"

#include <cstdlib>

#ifndef USE_C10D_GLOO
#define USE_C10D_GLOO 1
#endif
#include <torch/csrc/distributed/c10d/FileStore.hpp>
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>

#include "traqpoint/util/check.h"

namespace traqpoint {

namespace {

int EnvInt(const char* name, int fallback) {
  const char* v = std::getenv(name);
  return v && *v ? std::atoi(v) : fallback;
}

}  // namespace

void DistributedOptions::FromEnvironment() {
  if (world_size == 1) world_size = EnvInt("WORLD_SIZE", 1);
  if (rank == 0) rank = EnvInt("RANK", 0);
  if (init_method.empty() && world_size > 1) {
    const char* addr = std::getenv("MASTER_ADDR");
    const char* port = std::getenv("MASTER_PORT");
    if (addr && port) init_method = std::string("tcp://") + addr + ":" + port;
  }
}

bool DistributedOptions::Check() const {
  if (world_size < 1) THROW_USER_ERROR("--world-size must be >= 1, got ", world_size);
  if (rank < 0 || rank >= world_size) {
    THROW_USER_ERROR("--rank must be in [0, --world-size), got ", rank, " of ", world_size);
  }
  if (world_size > 1) {
    if (init_method.empty()) {
      THROW_USER_ERROR("--world-size ", world_size,
                       " needs --init-method file:///path or tcp://host:port (or MASTER_ADDR "
                       "and MASTER_PORT)");
    }
    if (init_method.rfind("file://", 0) != 0 && init_method.rfind("tcp://", 0) != 0) {
      THROW_USER_ERROR("--init-method must start with file:// or tcp://, got ", init_method);
    }
  }
  THROW_CHECK_GT(timeout_seconds, 0, "timeout_seconds");
  return true;
}

struct Distributed::Impl {
  c10::intrusive_ptr<::c10d::Store> store;
  c10::intrusive_ptr<::c10d::ProcessGroup> group;
};

Distributed::Distributed(const DistributedOptions& options) : options_(options) {
  options_.Check();
  if (options_.world_size == 1) return;
  impl_ = std::make_unique<Impl>();
  const auto timeout = std::chrono::milliseconds(1000LL * options_.timeout_seconds);
  const std::string& m = options_.init_method;
  if (m.rfind("file://", 0) == 0) {
    impl_->store = c10::make_intrusive<::c10d::FileStore>(m.substr(7), options_.world_size);
  } else {
    const std::string hostport = m.substr(6);
    const size_t colon = hostport.rfind(':');
    if (colon == std::string::npos) THROW_USER_ERROR("--init-method tcp:// needs HOST:PORT: ", m);
    ::c10d::TCPStoreOptions o;
    o.port = static_cast<uint16_t>(std::atoi(hostport.substr(colon + 1).c_str()));
    o.isServer = options_.rank == 0;
    o.numWorkers = options_.world_size;
    o.timeout = timeout;
    impl_->store = c10::make_intrusive<::c10d::TCPStore>(hostport.substr(0, colon), o);
  }
  // A CUDA build would construct ::c10d::ProcessGroupNCCL here with the same store; every
  // collective below goes through the ProcessGroup base class and stays unchanged.
  auto opts = ::c10d::ProcessGroupGloo::Options::create();
  opts->timeout = timeout;
  opts->devices.push_back(::c10d::ProcessGroupGloo::createDefaultDevice());
  impl_->group = c10::make_intrusive<::c10d::ProcessGroupGloo>(impl_->store, options_.rank,
                                                               options_.world_size, opts);
}

Distributed::~Distributed() = default;

std::string Distributed::backend() const { return impl_ ? "gloo" : "none"; }

void Distributed::SumGradients(const std::vector<torch::Tensor>& params) {
  if (!impl_) return;
  torch::NoGradGuard no_grad;
  std::vector<torch::Tensor> grads;
  // Every rank runs the same graph, so the same parameters have gradients everywhere;
  // the ones without (unused) stay without, as in a single process (AdamW skips them).
  std::vector<torch::Tensor> with_grad;
  for (const auto& p : params) {
    if (!p.grad().defined()) continue;
    with_grad.push_back(p);
    grads.push_back(p.grad().reshape(-1));
  }
  if (grads.empty()) return;
  std::vector<torch::Tensor> flat{torch::cat(grads)};
  impl_->group->allreduce(flat)->wait();
  int64_t offset = 0;
  for (const auto& p : with_grad) {
    const int64_t n = p.numel();
    p.grad().view(-1).copy_(flat[0].slice(0, offset, offset + n));
    offset += n;
  }
}

void Distributed::AverageBuffers(torch::nn::Module& module) {
  if (!impl_) return;
  torch::NoGradGuard no_grad;
  for (auto& b : module.buffers()) {
    if (!b.is_floating_point()) continue;  // num_batches_tracked counts the same everywhere
    std::vector<torch::Tensor> t{b};
    impl_->group->allreduce(t)->wait();
    b.div_(options_.world_size);
  }
}

std::vector<double> Distributed::SumScalars(const std::vector<double>& values) {
  if (!impl_ || values.empty()) return values;
  std::vector<torch::Tensor> t{torch::tensor(values, torch::kFloat64)};
  impl_->group->allreduce(t)->wait();
  const auto acc = t[0].contiguous();
  return std::vector<double>(acc.data_ptr<double>(), acc.data_ptr<double>() + acc.numel());
}

void Distributed::Broadcast(torch::nn::Module& module) {
  if (!impl_) return;
  torch::NoGradGuard no_grad;
  std::vector<torch::Tensor> all;
  for (auto& p : module.parameters()) all.push_back(p);
  for (auto& b : module.buffers()) all.push_back(b);
  for (auto& t : all) {
    std::vector<torch::Tensor> one{t};
    impl_->group->broadcast(one)->wait();
  }
}

void Distributed::Barrier() {
  if (!impl_) return;
  impl_->group->barrier()->wait();
}

}  // namespace traqpoint
