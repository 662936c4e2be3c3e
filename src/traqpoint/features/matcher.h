// Descriptor matchers (torch-free interface). Descriptors are [N,D] rows as in Features.
#pragma once

#include <string>

#include "traqpoint/features/types.h"

namespace traqpoint {

struct MatcherOptions {
  std::string method = "dual-softmax";  // "dual-softmax" | "mnn" | "ratio"
  float temperature = 20.0f;            // dual-softmax inverse temperature (S = t * d0 d1^T)
  float min_probability = 0.01f;        // dual-softmax: keep mutual NN with P >= this
  float ratio = 0.8f;                   // Lowe ratio (on distances)
  bool mutual = true;                   // ratio: also require a mutual nearest neighbour
  bool Check() const;
};

// Dispatches on options.method; binary (CV_8U) descriptors use Hamming distance (mnn/ratio).
Matches MatchDescriptors(const cv::Mat& desc0, const cv::Mat& desc1,
                         const MatcherOptions& options);

}  // namespace traqpoint
