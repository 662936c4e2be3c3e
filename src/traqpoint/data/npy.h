// NumPy .npy / .npz reading and writing without Python (torch-free), for dataset index files,
// depth maps and the reference fixtures.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace traqpoint {

struct PickleValue;  // util/pickle.h (object arrays: data/pickle.h)

// Element types we understand. Object arrays ('|O') are unpickled by data/pickle.h (strings,
// None, tuples, nested arrays, NumPy scalars).
enum class NpyDtype {
  kFloat32,  // '<f4'
  kFloat64,  // '<f8'
  kInt64,    // '<i8'
  kInt32,    // '<i4'
  kUInt8,    // '|u1'
  kBool,     // '|b1'
  kUnicode,  // '<U<n>': n UCS-4 code points per element, zero padded
  kBytes,    // '|S<n>': n bytes per element, zero padded
  kObject,   // '|O': pickled Python objects, in `objects`
};

// Short name ("float32", "<U12", ...) for messages.
std::string NpyDtypeName(NpyDtype dtype, int64_t itemsize);

// An n-d array in C order, stored as little-endian raw bytes.
struct NpyArray {
  NpyDtype dtype = NpyDtype::kFloat64;
  int64_t itemsize = 8;        // bytes per element (4 * n for kUnicode, n for kBytes)
  std::vector<int64_t> shape;  // empty = 0-d scalar (one element)
  std::vector<uint8_t> bytes;  // numel() * itemsize bytes (empty for kObject)
  std::vector<std::shared_ptr<PickleValue>> objects;  // kObject: numel() elements, C order

  int64_t numel() const;
  int ndim() const { return static_cast<int>(shape.size()); }
  bool is_numeric() const {
    return dtype != NpyDtype::kUnicode && dtype != NpyDtype::kBytes && dtype != NpyDtype::kObject;
  }
  bool is_object() const { return dtype == NpyDtype::kObject; }
  std::string describe() const;  // "float32 [3, 4]"

  // Element i (flat C-order index) converted to double; throws for string arrays.
  double at(int64_t i) const;
  // All elements converted to T (any numeric dtype).
  template <typename T>
  std::vector<T> as() const {
    std::vector<T> out(static_cast<size_t>(numel()));
    for (int64_t i = 0; i < numel(); ++i) out[i] = static_cast<T>(at(i));
    return out;
  }
  // String elements (kUnicode decoded to UTF-8, kBytes as is), trailing zeros stripped; for
  // object arrays each element must be a str, bytes or None (-> "").
  std::vector<std::string> strings() const;

  // 2-d array (or 1-d as a column) as a double matrix; throws for ndim > 2.
  Eigen::MatrixXd matrix() const;
  // Sub-matrix i of a 3-d array [N, R, C] (e.g. a stack of poses) as R x C.
  Eigen::MatrixXd matrix(int64_t i) const;
  // 2-d [H,W] or 3-d [H,W,C] (C <= 4) as a cv::Mat of the matching depth (copy).
  // float64/int64/bool arrays become CV_64F / CV_64F / CV_8U.
  cv::Mat mat() const;

  // Construction helpers.
  static NpyArray FromMat(const cv::Mat& m);  // CV_32F/64F/8U/32S, 1-4 channels
  static NpyArray FromMatrix(const Eigen::MatrixXd& m);  // float64 [rows, cols]
  static NpyArray FromDoubles(const std::vector<double>& v, std::vector<int64_t> shape);
  static NpyArray FromInt64(const std::vector<int64_t>& v, std::vector<int64_t> shape);
  static NpyArray FromStrings(const std::vector<std::string>& v);  // '<U<max len>' 1-d
};

// An array from a dtype string ("<f8", "|u1", ...), a shape and raw C-order bytes (the pickle
// reader's ndarrays). Throws naming `what` on an unsupported dtype or a size mismatch.
NpyArray NpyFromRaw(const std::string& descr, std::vector<int64_t> shape, const std::string& raw,
                    const std::string& what);

// Parses .npy bytes (format versions 1.0, 2.0 and 3.0). `what` names the source in errors.
NpyArray ParseNpy(const std::string& data, const std::string& what);
// Serialises as a version 1.0 .npy (2.0 when the header needs it).
std::string SerializeNpy(const NpyArray& a);

NpyArray ReadNpy(const std::filesystem::path& path);
void WriteNpy(const std::filesystem::path& path, const NpyArray& a);  // atomic

// All members of an .npz archive (stored or deflated), keyed by name without ".npy".
// Throws naming the file when it is missing, truncated or not a zip archive.
std::map<std::string, NpyArray> ReadNpz(const std::filesystem::path& path);
// Writes an .npz archive (atomic); compress = deflate members, as numpy.savez_compressed.
void WriteNpz(const std::filesystem::path& path, const std::map<std::string, NpyArray>& arrays,
              bool compress = false);

// Throws "<file>: missing array '<key>' (has: a, b, c)" when `key` is absent.
const NpyArray& NpzGet(const std::map<std::string, NpyArray>& npz, const std::string& key,
                       const std::filesystem::path& file);

}  // namespace traqpoint
