// Minimal HDF5 (C API) access for 2-d float datasets, e.g. MegaDepth's depth .h5 files.
#pragma once

#include <filesystem>
#include <mutex>
#include <opencv2/core.hpp>
#include <string>

namespace traqpoint {

// Reads a 2-d numeric dataset (any float/int type) as CV_32F. Throws naming the file and the
// dataset when the file is missing, not HDF5, lacks the dataset or it is not 2-d.
cv::Mat ReadH5Matrix(const std::filesystem::path& path, const std::string& dataset = "/depth");

// libhdf5 1.10.8 (Debian 12) itself crashes on some corrupt files: a NULL dereference in its
// metadata cache, reached from H5Gopen2 (docs/robustness.md). So before the first read of a
// file, a forked child opens it and visits every object's metadata; if the child dies (a
// signal, or a sanitizer's exit code), the file is refused with a clear error instead of
// taking the process down. Done once per (path, size, mtime) per process; a clean HDF5 error
// in the child is left to the real reader to report. Off with TRAQPOINT_HDF5_PROBE=0.
// Throws a user error naming the file when the probe crashed.
void ProbeHdf5File(const std::filesystem::path& path);

// The process-wide lock of every HDF5 call in this project (Debian's libhdf5 is not
// thread-safe; the probe forks under it so that no other thread is inside libhdf5).
std::mutex& Hdf5Mutex();

// Writes a CV_32F matrix as a float32 dataset (atomic; used by tests and converters).
void WriteH5Matrix(const std::filesystem::path& path, const cv::Mat& m,
                   const std::string& dataset = "/depth");

}  // namespace traqpoint
