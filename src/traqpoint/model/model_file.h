// Torch-free view of the TraqPoint model file format (see docs/model.md): magic, version,
// JSON header, raw little-endian tensor data.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "traqpoint/util/json.h"

namespace traqpoint {

inline constexpr char kModelFileMagic[9] = "TRQPMODL";  // 8 bytes on disk
inline constexpr uint32_t kModelFileVersion = 1;

struct ModelFileTensor {
  std::string name;
  std::string dtype;           // "float32" | "int64"
  std::vector<int64_t> shape;
  uint64_t offset = 0;         // byte offset from the start of the data section
  uint64_t nbytes = 0;
};

struct ModelFileHeader {
  Json config;                 // ModelConfig::ToJson()
  Json metadata;               // free-form (training info)
  std::vector<ModelFileTensor> tensors;
  uint64_t data_offset = 0;    // absolute file offset of the data section
  uint64_t file_size = 0;
};

// True when the file starts with the model-file magic.
bool IsModelFile(const std::filesystem::path& path);

// The shipped trained model (`traqpoint-s.tqp`), searched in ShippedModelDirs() order.
// Empty when none.
std::filesystem::path FindShippedModel();

// Where FindShippedModel looks, in order: $TRAQPOINT_MODEL_DIR; ./models; next to the file
// this code was loaded from (libtraqpoint.so, the Python module or the executable):
// ../share/traqpoint/models and ../../share/traqpoint/models (an install prefix),
// ../../models (build/bin in a source checkout); the build's source checkout's models/.
std::vector<std::filesystem::path> ShippedModelDirs();

// "auto" -> FindShippedModel(), or "traqpoint-s" (random weights, warns) without one; any
// other spec unchanged.
std::string ResolveAutoModel(const std::string& spec);


// Parses and validates the header (throws naming the file on a bad magic, version, JSON or
// a tensor extending past the end of the file).
ModelFileHeader ReadModelFileHeader(const std::filesystem::path& path);

}  // namespace traqpoint
