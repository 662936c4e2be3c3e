// Native (Python- and torch-free) reader of PyTorch zip checkpoints written by torch.save >= 1.6.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

namespace traqpoint {

// Element type of a storage, named after the torch.*Storage class that pickles it.
enum class CheckpointDtype {
  kFloat32,   // FloatStorage
  kFloat64,   // DoubleStorage
  kFloat16,   // HalfStorage
  kBFloat16,  // BFloat16Storage
  kInt64,     // LongStorage
  kInt32,     // IntStorage
  kInt16,     // ShortStorage
  kInt8,      // CharStorage
  kUInt8,     // ByteStorage
  kBool,      // BoolStorage
};

int CheckpointDtypeSize(CheckpointDtype dtype);
std::string CheckpointDtypeName(CheckpointDtype dtype);  // "float32", "bfloat16", ...

// One raw storage of the archive (`<stem>/data/<key>`), already in host (little-endian) order.
// Several tensors may point at the same storage (views, tied weights).
struct CheckpointStorage {
  std::string key;  // archive record name below <stem>/data/
  CheckpointDtype dtype = CheckpointDtype::kFloat32;
  int64_t numel = 0;
  const uint8_t* data = nullptr;  // numel * element size bytes, owned by `owner`
  std::shared_ptr<const void> owner;
};

// A tensor as torch._utils._rebuild_tensor_v2 describes it: a strided view of a storage.
struct CheckpointTensor {
  std::shared_ptr<const CheckpointStorage> storage;
  int64_t storage_offset = 0;  // in elements
  std::vector<int64_t> sizes;
  std::vector<int64_t> strides;  // in elements
  bool requires_grad = false;
  bool is_parameter = false;  // came through torch._utils._rebuild_parameter

  int64_t numel() const;
  CheckpointDtype dtype() const { return storage->dtype; }
  bool IsContiguous() const;
  // Copies the elements in row-major order into a fresh buffer (numel * element size bytes).
  std::vector<uint8_t> ContiguousBytes() const;
  // Converts every element to double (for tests and diagnostics; exact for all dtypes but int64
  // beyond 2^53).
  std::vector<double> ToDoubles() const;
};

struct PytorchCheckpointOptions {
  bool verify_crc = true;  // check the CRC-32 of every record that is read
};

// Everything torch.save wrote. Nested dicts are flattened with '.' between key levels
// (`{"state_dict": {"a.b": t}}` gives "state_dict.a.b"), in file order.
struct PytorchCheckpoint {
  std::filesystem::path path;
  std::string archive_stem;  // folder name inside the zip ("archive", "<file stem>", ...)
  std::string byteorder;     // content of <stem>/byteorder, "little" when the record is absent
  std::string version;       // content of <stem>/version ("3" for torch 1.13)
  std::vector<std::pair<std::string, CheckpointTensor>> tensors;
  // Non-tensor leaves (epoch counters, names, ...): flattened key -> Python-like repr.
  std::vector<std::pair<std::string, std::string>> others;
  size_t num_storages = 0;

  const CheckpointTensor* Find(const std::string& name) const;  // nullptr when absent
};

// True when `path` is a zip archive holding a `<stem>/data.pkl` record (the torch.save format),
// whatever its extension. Never throws for unreadable or non-zip files: returns false.
bool IsPytorchCheckpoint(const std::filesystem::path& path);

// Reads a torch.save zip checkpoint. Throws traqpoint::Error naming the file for corrupt or
// truncated archives, the legacy (pre-1.6, non-zip) format, unsupported pickle opcodes (in hex)
// and unsupported Python globals.
PytorchCheckpoint ReadPytorchCheckpoint(const std::filesystem::path& path,
                                        const PytorchCheckpointOptions& options = {});

// Minimal read-only zip archive (stored members only; zip64 aware), memory-mapped. Exposed so
// tests and other readers (npz) can reuse it.
class ZipReader {
 public:
  struct Entry {
    std::string name;
    uint64_t data_offset = 0;  // of the member's bytes inside the file
    uint64_t size = 0;
    uint32_t crc32 = 0;
    uint16_t method = 0;
  };

  explicit ZipReader(const std::filesystem::path& path);  // throws on corrupt/truncated zip
  const std::vector<Entry>& entries() const { return entries_; }
  const Entry* Find(const std::string& name) const;
  // Pointer to a stored member's bytes (valid while any copy of owner() lives).
  const uint8_t* Data(const Entry& e, bool verify_crc) const;
  std::shared_ptr<const void> owner() const { return mapping_; }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
  std::shared_ptr<const void> mapping_;
  const uint8_t* base_ = nullptr;
  uint64_t file_size_ = 0;
  std::vector<Entry> entries_;
  std::map<std::string, size_t> index_;
};

uint32_t Crc32(const uint8_t* data, size_t size);

}  // namespace traqpoint
