// Tensor-level matchers (dual-softmax, mutual NN) shared by the Matcher API, the trainers,
// the benchmarks and the parity tests.
#pragma once

#include <torch/types.h>

namespace traqpoint {

struct DenseMatches {
  torch::Tensor matches0;  // [N] int64, index into desc1 or -1
  torch::Tensor scores0;   // [N] float, confidence (0 where unmatched)
};

// Dual-softmax ("soft MNN"): S = temperature * d0 d1^T, P = softmax_rows(S) * softmax_cols(S);
// keeps i -> j when P[i,j] is the maximum of row i and of column j and P[i,j] >= min_prob.
// scores0 = P. Computed in the log domain with one matrix product and two log-sum-exps, so
// the cost stays close to the product itself. d0: [N,D], d1: [M,D] float.
DenseMatches DualSoftmaxMatch(const torch::Tensor& d0, const torch::Tensor& d1,
                              float temperature, float min_prob);

// The dual-softmax probability matrix P itself ([N,M]); for tests and training losses.
torch::Tensor DualSoftmaxProbabilities(const torch::Tensor& d0, const torch::Tensor& d1,
                                       float temperature);

// Mutual nearest neighbours by dot-product similarity; scores0 = similarity.
DenseMatches MutualNearestMatch(const torch::Tensor& d0, const torch::Tensor& d1);

// Lowe's ratio test on L2 distances (nearest < ratio * second nearest), optionally with a
// mutual-NN check; scores0 = 1 - nearest/second. With fewer than two candidates the ratio
// test passes.
DenseMatches RatioMatch(const torch::Tensor& d0, const torch::Tensor& d1, float ratio,
                        bool mutual);

}  // namespace traqpoint
