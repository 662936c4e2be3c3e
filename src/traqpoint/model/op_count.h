// Where a forward pass spends its time, and how many floating-point operations it does there.
// OpCounter hooks libtorch's RecordFunction on the calling thread while it is alive. Every
// outermost op that thread dispatches is timed (the ops it calls inside are part of its time,
// never counted twice), and the arithmetic of the ops that dominate a CNN / transformer is
// counted from their input shapes and arguments:
//   convolution (conv2d/convolution): 2 * N * Cout * Hout * Wout * Cin/groups * kh * kw
//   linear, mm, addmm, matmul, bmm, baddbmm: 2 * (batch) * M * K * N
//   traqpoint::ms_deform_attn (the fused CPU kernel): 8 * D per (query, head, level, point),
//     4 bilinear corners of one multiply-add over D channels
// Element-wise ops, normalisation and activations count as 0 FLOP: they show up as time.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace traqpoint {

struct OpStat {
  std::string name;       // the op ("aten::conv2d"), with " (depthwise)" for groups == Cin > 1
                          // and, when counted by shape, the input tensors' shapes
  int64_t calls = 0;
  double flops = 0;       // counted floating-point operations, 0 when not counted
  double ms = 0;          // wall time inside the op (its nested ops included)
};

class OpCounter {
 public:
  // Starts counting on this thread. by_shape: one row per op and input shapes
  // ("aten::matmul [1,30,40,512] [512,2048]", tensor lists as "aten::cat {[2,3][2,3]}")
  // instead of one per op.
  explicit OpCounter(bool by_shape = false);
  ~OpCounter();  // stops
  OpCounter(const OpCounter&) = delete;
  OpCounter& operator=(const OpCounter&) = delete;

  // One row per op name, most time first.
  std::vector<OpStat> Stats() const;
  double TotalFlops() const;

  struct State;

 private:
  std::shared_ptr<State> state_;
  uint64_t handle_ = 0;
};

// The floating-point operations of one 2-d convolution: input [N,Cin,H,W], weight
// [Cout,Cin/groups,kh,kw]; stride, padding and dilation as conv2d takes them (1 or 2 values).
double ConvolutionFlops(const std::vector<int64_t>& input, const std::vector<int64_t>& weight,
                        const std::vector<int64_t>& stride, const std::vector<int64_t>& padding,
                        const std::vector<int64_t>& dilation);

// The plain matrix product's rate on this machine: the best of `repeats` timed n x n x n
// torch::mm products (after one warm-up), in GFLOP/s.
double MatmulGflops(int n, int repeats);

}  // namespace traqpoint
