// Descriptor matchers (torch-free interface). Descriptors are [N,D] rows as in Features.
#pragma once

#include <string>

#include "traqpoint/features/types.h"

namespace traqpoint {

// The dual-softmax threshold of the reference implementation (its pose and VO benchmarks),
// and our default. A higher one trades matches for precision: docs/features.md, "The match
// threshold", has the measured trade-off for the shipped model.
inline constexpr float kDefaultMinProbability = 0.01f;
// Process-wide default of MatcherOptions::min_probability; starts at kDefaultMinProbability.
// The CLI's --min-probability sets it before a command runs. Throws outside [0,1].
void SetDefaultMinProbability(float p);
float DefaultMinProbability();

struct MatcherOptions {
  std::string method = "dual-softmax";  // "dual-softmax" | "mnn" | "ratio"
  float temperature = 20.0f;            // dual-softmax inverse temperature (S = t * d0 d1^T)
  // dual-softmax: keep mutual nearest neighbours with P >= this
  float min_probability = DefaultMinProbability();
  float ratio = 0.8f;                   // Lowe ratio (on distances)
  bool mutual = true;                   // ratio: also require a mutual nearest neighbour
  bool Check() const;
};

// Dispatches on options.method; binary (CV_8U) descriptors use Hamming distance (mnn/ratio).
Matches MatchDescriptors(const cv::Mat& desc0, const cv::Mat& desc1,
                         const MatcherOptions& options);

}  // namespace traqpoint
