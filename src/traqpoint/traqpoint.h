// TraqPoint's public C++ API: the one header a project that links TraqPoint::traqpoint needs.
// Torch-free: it pulls in OpenCV's core and features2d headers only.
//
//   #include <traqpoint/traqpoint.h>
//   auto extractor = traqpoint::CreateExtractor({});          // the shipped model ("auto")
//   traqpoint::Features f0 = extractor->Extract(cv::imread("a.png"));
//   traqpoint::Features f1 = extractor->Extract(cv::imread("b.png"));
//   traqpoint::Matches m = traqpoint::MatchDescriptors(f0.descriptors, f1.descriptors, {});
//
// Also here: traqpoint::TraqPointFeature2D (a cv::Feature2D for code written for cv::SIFT),
// image lists and features.h5 / matches.h5 files (hloc's layout), and the thread count.
#pragma once

#include <filesystem>
#include <string>

#include "traqpoint/features/extractor.h"
#include "traqpoint/features/feature2d.h"
#include "traqpoint/features/h5io.h"
#include "traqpoint/features/matcher.h"
#include "traqpoint/features/pipeline.h"
#include "traqpoint/features/refine.h"
#include "traqpoint/features/types.h"
#include "traqpoint/util/runtime.h"

namespace traqpoint {

// "0.1.0".
const char* Version();

// The file `--model auto` loads: the installed or checked-out traqpoint-s.tqp. Empty when
// none is found (then "auto" falls back to random weights and warns).
std::filesystem::path ShippedModelPath();

}  // namespace traqpoint
