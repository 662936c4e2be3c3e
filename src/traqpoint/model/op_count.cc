#include "traqpoint/model/op_count.h"

#include <ATen/record_function.h>
#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <map>

#include "traqpoint/util/check.h"

namespace traqpoint {

using Clock = std::chrono::steady_clock;

struct OpCounter::State {
  int depth = 0;  // RecordFunction nesting on the owner thread
  bool by_shape = false;
  std::map<std::string, OpStat> rows;
};

namespace {

// The counter of this thread, if one is alive; other threads see none, so ops run from
// intra-op worker threads are never mixed in.
thread_local OpCounter::State* t_state = nullptr;

struct OpContext : at::ObserverContext {
  std::string name;
  double flops = 0;
  Clock::time_point start;
};

std::vector<int64_t> Shape(const c10::IValue& v) {
  return v.isTensor() ? v.toTensor().sizes().vec() : std::vector<int64_t>{};
}
std::vector<int64_t> Ints(const c10::IValue& v, std::vector<int64_t> fallback) {
  return v.isIntList() ? v.toIntVector() : fallback;
}
double Numel(const std::vector<int64_t>& s, size_t drop_last = 0) {
  double n = 1;
  for (size_t i = 0; i + drop_last < s.size(); ++i) n *= double(s[i]);
  return n;
}

// 2 * batch * M * K * N for a [..., M, K] x [..., K, N] product (1-D operands as in matmul).
double ProductFlops(const std::vector<int64_t>& a, const std::vector<int64_t>& b) {
  if (a.empty() || b.empty()) return 0;
  const double k = double(a.back());
  const double m = a.size() >= 2 ? double(a[a.size() - 2]) : 1;
  const double n = b.size() >= 2 ? double(b.back()) : 1;
  // Broadcast batch: the larger of the two batch sizes per trailing-aligned dimension.
  const size_t ba = a.size() > 2 ? a.size() - 2 : 0, bb = b.size() > 2 ? b.size() - 2 : 0;
  double batch = 1;
  for (size_t i = 0; i < std::max(ba, bb); ++i) {
    const int64_t da = i < ba ? a[ba - 1 - i] : 1, db = i < bb ? b[bb - 1 - i] : 1;
    batch *= double(std::max(da, db));
  }
  return 2 * batch * m * k * n;
}

// The op's FLOP count from its inputs; appends a qualifier to the name where useful.
double CountFlops(const at::RecordFunction& fn, std::string& name) {
  const auto in = fn.inputs();
  const auto n = in.size();
  if ((name == "aten::conv2d" || name == "aten::convolution") && n >= 7) {
    if (name == "aten::convolution" && in[6].isBool() && in[6].toBool()) return 0;  // transposed
    const auto x = Shape(in[0]), w = Shape(in[1]);
    if (x.size() != 4 || w.size() != 4) return 0;
    const int64_t groups = in[n - 1].isInt() ? in[n - 1].toInt() : 1;
    std::vector<int64_t> padding{0, 0};
    if (in[4].isIntList()) {
      padding = in[4].toIntVector();
    } else if (in[4].isString() && in[4].toStringRef() == "same") {
      padding = {(w[2] - 1) / 2, (w[3] - 1) / 2};  // stride 1 only, odd kernels
    }
    if (groups > 1 && groups == x[1]) name += " (depthwise)";
    return ConvolutionFlops(x, w, Ints(in[3], {1, 1}), padding, Ints(in[5], {1, 1}));
  }
  if (name == "aten::linear" && n >= 2) {
    const auto x = Shape(in[0]), w = Shape(in[1]);
    if (x.empty() || w.size() != 2) return 0;
    return 2 * Numel(x) * double(w[0]);
  }
  if ((name == "aten::mm" || name == "aten::bmm" || name == "aten::matmul") && n >= 2)
    return ProductFlops(Shape(in[0]), Shape(in[1]));
  if ((name == "aten::addmm" || name == "aten::baddbmm") && n >= 3)
    return ProductFlops(Shape(in[1]), Shape(in[2]));
  if (name == "traqpoint::ms_deform_attn" && n >= 2) {
    const auto value = Shape(in[0]), loc = Shape(in[1]);  // [B,Lin,M,D], [B,Lq,M,L,P,2]
    if (value.size() != 4 || loc.size() != 6) return 0;
    return 8.0 * double(value[3]) * Numel(loc, 1);
  }
  return 0;
}

std::unique_ptr<at::ObserverContext> OnStart(const at::RecordFunction& fn) {
  OpCounter::State* s = t_state;
  if (s == nullptr || s->depth++ > 0) return nullptr;
  auto ctx = std::make_unique<OpContext>();
  ctx->name = fn.name();
  ctx->flops = CountFlops(fn, ctx->name);
  if (s->by_shape) {
    const auto shape = [](const at::Tensor& t) {
      std::string out = "[";
      const auto sizes = t.sizes();
      for (size_t i = 0; i < sizes.size(); ++i) out += (i ? "," : "") + std::to_string(sizes[i]);
      return out + "]";
    };
    for (const auto& v : fn.inputs()) {
      if (v.isTensor()) {
        ctx->name += " " + shape(v.toTensor());
      } else if (v.isTensorList()) {  // cat, stack: {[..][..]}
        ctx->name += " {";
        for (const at::Tensor& t : v.toTensorVector()) ctx->name += shape(t);
        ctx->name += "}";
      }
    }
  }
  ctx->start = Clock::now();
  return ctx;
}

void OnEnd(const at::RecordFunction&, at::ObserverContext* base) {
  OpCounter::State* s = t_state;
  if (s == nullptr) return;
  --s->depth;
  auto* ctx = static_cast<OpContext*>(base);
  if (ctx == nullptr) return;
  OpStat& row = s->rows[ctx->name];
  row.name = ctx->name;
  row.calls += 1;
  row.flops += ctx->flops;
  row.ms += std::chrono::duration<double, std::milli>(Clock::now() - ctx->start).count();
}

}  // namespace

double ConvolutionFlops(const std::vector<int64_t>& input, const std::vector<int64_t>& weight,
                        const std::vector<int64_t>& stride, const std::vector<int64_t>& padding,
                        const std::vector<int64_t>& dilation) {
  THROW_CHECK(input.size() == 4 && weight.size() == 4, "convolution FLOPs: 4-d shapes only");
  const auto pick = [](const std::vector<int64_t>& v, size_t i) {
    return v.empty() ? int64_t(1) : v[std::min(i, v.size() - 1)];
  };
  double out = 1;
  for (size_t i = 0; i < 2; ++i) {
    const int64_t k = weight[2 + i];
    const int64_t pad = padding.empty() ? 0 : padding[std::min(i, padding.size() - 1)];
    const int64_t o =
        (input[2 + i] + 2 * pad - pick(dilation, i) * (k - 1) - 1) / pick(stride, i) + 1;
    if (o <= 0) return 0;
    out *= double(o);
  }
  // weight[1] is already Cin / groups.
  return 2 * double(input[0]) * double(weight[0]) * out * double(weight[1]) * double(weight[2]) *
         double(weight[3]);
}

OpCounter::OpCounter(bool by_shape) : state_(std::make_shared<State>()) {
  THROW_CHECK(t_state == nullptr, "only one OpCounter per thread at a time");
  state_->by_shape = by_shape;
  t_state = state_.get();
  handle_ = at::addThreadLocalCallback(
      at::RecordFunctionCallback(&OnStart, &OnEnd).needsInputs(true));
}

OpCounter::~OpCounter() {
  at::removeCallback(handle_);
  t_state = nullptr;
}

std::vector<OpStat> OpCounter::Stats() const {
  std::vector<OpStat> rows;
  for (const auto& [name, row] : state_->rows) rows.push_back(row);
  std::sort(rows.begin(), rows.end(), [](const OpStat& a, const OpStat& b) { return a.ms > b.ms; });
  return rows;
}

double OpCounter::TotalFlops() const {
  double f = 0;
  for (const auto& [name, row] : state_->rows) f += row.flops;
  return f;
}

double MatmulGflops(int n, int repeats) {
  THROW_CHECK(n > 0 && repeats > 0, "MatmulGflops: n and repeats must be positive");
  torch::NoGradGuard no_grad;
  const auto a = torch::rand({n, n}), b = torch::rand({n, n});
  auto c = torch::mm(a, b);  // warm-up
  double best = 1e30;
  for (int i = 0; i < repeats; ++i) {
    const auto t0 = Clock::now();
    c = torch::mm(a, b);
    best = std::min(best, std::chrono::duration<double>(Clock::now() - t0).count());
  }
  return 2.0 * n * n * double(n) / best / 1e9;
}

}  // namespace traqpoint
