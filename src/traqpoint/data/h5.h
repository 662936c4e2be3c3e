// Minimal HDF5 (C API) access for 2-d float datasets, e.g. MegaDepth's depth .h5 files.
#pragma once

#include <filesystem>
#include <opencv2/core.hpp>
#include <string>

namespace traqpoint {

// Reads a 2-d numeric dataset (any float/int type) as CV_32F. Throws naming the file and the
// dataset when the file is missing, not HDF5, lacks the dataset or it is not 2-d.
cv::Mat ReadH5Matrix(const std::filesystem::path& path, const std::string& dataset = "/depth");

// Writes a CV_32F matrix as a float32 dataset (atomic; used by tests and converters).
void WriteH5Matrix(const std::filesystem::path& path, const cv::Mat& m,
                   const std::string& dataset = "/depth");

}  // namespace traqpoint
