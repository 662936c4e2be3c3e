// Zip archive parsing and the pickle virtual machine behind ReadPytorchCheckpoint (torch-free).
#include "traqpoint/model/pytorch_checkpoint.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <functional>
#include <iomanip>
#include <sstream>
#include <unordered_map>
#include <unordered_set>

#include "traqpoint/util/check.h"
#include "traqpoint/util/pickle.h"

namespace traqpoint {

int CheckpointDtypeSize(CheckpointDtype dtype) {
  switch (dtype) {
    case CheckpointDtype::kFloat64:
    case CheckpointDtype::kInt64:
      return 8;
    case CheckpointDtype::kFloat32:
    case CheckpointDtype::kInt32:
      return 4;
    case CheckpointDtype::kFloat16:
    case CheckpointDtype::kBFloat16:
    case CheckpointDtype::kInt16:
      return 2;
    case CheckpointDtype::kInt8:
    case CheckpointDtype::kUInt8:
    case CheckpointDtype::kBool:
      return 1;
  }
  return 1;
}

std::string CheckpointDtypeName(CheckpointDtype dtype) {
  switch (dtype) {
    case CheckpointDtype::kFloat32: return "float32";
    case CheckpointDtype::kFloat64: return "float64";
    case CheckpointDtype::kFloat16: return "float16";
    case CheckpointDtype::kBFloat16: return "bfloat16";
    case CheckpointDtype::kInt64: return "int64";
    case CheckpointDtype::kInt32: return "int32";
    case CheckpointDtype::kInt16: return "int16";
    case CheckpointDtype::kInt8: return "int8";
    case CheckpointDtype::kUInt8: return "uint8";
    case CheckpointDtype::kBool: return "bool";
  }
  return "?";
}

// ---------------------------------------------------------------------------------------------
// CheckpointTensor

int64_t CheckpointTensor::numel() const {
  int64_t n = 1;
  for (int64_t s : sizes) n *= s;
  return n;
}

bool CheckpointTensor::IsContiguous() const {
  int64_t expected = 1;
  for (int i = static_cast<int>(sizes.size()) - 1; i >= 0; --i) {
    if (sizes[i] != 1 && strides[i] != expected) return false;
    expected *= sizes[i];
  }
  return true;
}

std::vector<uint8_t> CheckpointTensor::ContiguousBytes() const {
  const int es = CheckpointDtypeSize(dtype());
  const int64_t n = numel();
  std::vector<uint8_t> out(static_cast<size_t>(n * es));
  if (n == 0) return out;
  if (IsContiguous()) {
    std::memcpy(out.data(), storage->data + storage_offset * es, out.size());
    return out;
  }
  // Odometer over the index space; strides may be anything the view allowed.
  const int dims = static_cast<int>(sizes.size());
  std::vector<int64_t> idx(dims, 0);
  for (int64_t k = 0; k < n; ++k) {
    int64_t off = storage_offset;
    for (int d = 0; d < dims; ++d) off += idx[d] * strides[d];
    std::memcpy(out.data() + k * es, storage->data + off * es, es);
    for (int d = dims - 1; d >= 0; --d) {
      if (++idx[d] < sizes[d]) break;
      idx[d] = 0;
    }
  }
  return out;
}

namespace {

float HalfToFloat(uint16_t h) {
  const int sign = (h >> 15) & 1, exp = (h >> 10) & 0x1f, mant = h & 0x3ff;
  float v;
  if (exp == 0) {
    v = std::ldexp(static_cast<float>(mant), -24);
  } else if (exp == 31) {
    v = mant ? NAN : INFINITY;
  } else {
    v = std::ldexp(static_cast<float>(mant | 0x400), exp - 25);
  }
  return sign ? -v : v;
}

template <typename T>
T LoadLE(const uint8_t* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  return v;
}

}  // namespace

std::vector<double> CheckpointTensor::ToDoubles() const {
  const std::vector<uint8_t> bytes = ContiguousBytes();
  const int es = CheckpointDtypeSize(dtype());
  const int64_t n = numel();
  std::vector<double> out(n);
  for (int64_t i = 0; i < n; ++i) {
    const uint8_t* p = bytes.data() + i * es;
    switch (dtype()) {
      case CheckpointDtype::kFloat32: out[i] = LoadLE<float>(p); break;
      case CheckpointDtype::kFloat64: out[i] = LoadLE<double>(p); break;
      case CheckpointDtype::kFloat16: out[i] = HalfToFloat(LoadLE<uint16_t>(p)); break;
      case CheckpointDtype::kBFloat16: {
        const uint32_t bits = static_cast<uint32_t>(LoadLE<uint16_t>(p)) << 16;
        out[i] = LoadLE<float>(reinterpret_cast<const uint8_t*>(&bits));
        break;
      }
      case CheckpointDtype::kInt64: out[i] = static_cast<double>(LoadLE<int64_t>(p)); break;
      case CheckpointDtype::kInt32: out[i] = LoadLE<int32_t>(p); break;
      case CheckpointDtype::kInt16: out[i] = LoadLE<int16_t>(p); break;
      case CheckpointDtype::kInt8: out[i] = static_cast<int8_t>(*p); break;
      case CheckpointDtype::kUInt8: out[i] = *p; break;
      case CheckpointDtype::kBool: out[i] = *p ? 1.0 : 0.0; break;
    }
  }
  return out;
}

const CheckpointTensor* PytorchCheckpoint::Find(const std::string& name) const {
  for (const auto& [k, t] : tensors)
    if (k == name) return &t;
  return nullptr;
}

// ---------------------------------------------------------------------------------------------
// Zip

uint32_t Crc32(const uint8_t* data, size_t size) {
  static const std::array<uint32_t, 256> table = [] {
    std::array<uint32_t, 256> t{};
    for (uint32_t i = 0; i < 256; ++i) {
      uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
      t[i] = c;
    }
    return t;
  }();
  uint32_t c = 0xFFFFFFFFu;
  for (size_t i = 0; i < size; ++i) c = table[(c ^ data[i]) & 0xff] ^ (c >> 8);
  return c ^ 0xFFFFFFFFu;
}

namespace {

constexpr uint32_t kLocalSig = 0x04034b50, kCentralSig = 0x02014b50, kEocdSig = 0x06054b50,
                   kZip64LocatorSig = 0x07064b50, kZip64EocdSig = 0x06064b50;

std::shared_ptr<const void> MapFile(const std::filesystem::path& path, uint64_t* size) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd < 0) THROW_USER_ERROR("cannot open ", path.string(), ": ", std::strerror(errno));
  struct stat st;
  if (::fstat(fd, &st) != 0) {
    ::close(fd);
    THROW_USER_ERROR("cannot stat ", path.string());
  }
  *size = static_cast<uint64_t>(st.st_size);
  if (*size == 0) {
    ::close(fd);
    THROW_USER_ERROR(path.string(), ": empty file, not a PyTorch checkpoint");
  }
  void* p = ::mmap(nullptr, *size, PROT_READ, MAP_PRIVATE, fd, 0);
  ::close(fd);
  if (p == MAP_FAILED) THROW_USER_ERROR("cannot map ", path.string(), ": ", std::strerror(errno));
  const uint64_t n = *size;
  return std::shared_ptr<const void>(p, [n](const void* q) { ::munmap(const_cast<void*>(q), n); });
}

}  // namespace

ZipReader::ZipReader(const std::filesystem::path& path) : path_(path) {
  mapping_ = MapFile(path, &file_size_);
  base_ = static_cast<const uint8_t*>(mapping_.get());
  const std::string where = path.string();
  auto u16 = [&](uint64_t off) { return LoadLE<uint16_t>(base_ + off); };
  auto u32 = [&](uint64_t off) { return LoadLE<uint32_t>(base_ + off); };
  auto u64 = [&](uint64_t off) { return LoadLE<uint64_t>(base_ + off); };
  auto need = [&](uint64_t off, uint64_t len, const char* what) {
    if (off > file_size_ || len > file_size_ - off)
      THROW_USER_ERROR(where, ": truncated or corrupt zip archive (", what, " at byte ", off,
                       " runs past the end of the ", file_size_, "-byte file)");
  };

  const bool starts_like_zip = file_size_ >= 4 && u32(0) == kLocalSig;
  if (!starts_like_zip && file_size_ >= 2 && base_[0] == 0x80 && base_[1] <= 5) {
    THROW_USER_ERROR(where, ": legacy torch.save format (a raw pickle, written by torch < 1.6 or "
                     "with _use_new_zipfile_serialization=False) is not supported; re-save it "
                     "with torch >= 1.6");
  }
  // The end-of-central-directory record is in the last 22 + 65535 bytes.
  int64_t eocd = -1;
  if (file_size_ >= 22) {
    const uint64_t lowest = file_size_ > 22 + 65535 ? file_size_ - 22 - 65535 : 0;
    for (uint64_t off = file_size_ - 22 + 1; off-- > lowest;) {
      if (u32(off) == kEocdSig && off + 22 + u16(off + 20) <= file_size_) {
        eocd = static_cast<int64_t>(off);
        break;
      }
    }
  }
  if (eocd < 0) {
    if (starts_like_zip)
      THROW_USER_ERROR(where, ": truncated zip archive (no end-of-central-directory record)");
    THROW_USER_ERROR(where, ": not a zip archive (not a torch.save >= 1.6 checkpoint)");
  }
  uint64_t num_entries = u16(eocd + 10);
  uint64_t cd_size = u32(eocd + 12);
  uint64_t cd_offset = u32(eocd + 16);
  if (num_entries == 0xFFFF || cd_size == 0xFFFFFFFFu || cd_offset == 0xFFFFFFFFu) {
    // zip64: torch writes it for archives beyond 4 GiB.
    if (eocd < 20 || u32(eocd - 20) != kZip64LocatorSig)
      THROW_USER_ERROR(where, ": corrupt zip archive (zip64 locator missing)");
    const uint64_t z64 = u64(eocd - 20 + 8);
    need(z64, 56, "zip64 end record");
    if (u32(z64) != kZip64EocdSig)
      THROW_USER_ERROR(where, ": corrupt zip archive (bad zip64 end record signature)");
    num_entries = u64(z64 + 32);
    cd_size = u64(z64 + 40);
    cd_offset = u64(z64 + 48);
  }
  need(cd_offset, cd_size, "central directory");

  uint64_t p = cd_offset;
  for (uint64_t i = 0; i < num_entries; ++i) {
    need(p, 46, "central directory entry");
    if (u32(p) != kCentralSig)
      THROW_USER_ERROR(where, ": corrupt zip archive (bad central directory signature at byte ",
                       p, ")");
    Entry e;
    e.method = u16(p + 10);
    e.crc32 = u32(p + 16);
    uint64_t csize = u32(p + 20);
    e.size = u32(p + 24);
    const uint16_t name_len = u16(p + 28), extra_len = u16(p + 30), comment_len = u16(p + 32);
    uint64_t local = u32(p + 42);
    need(p + 46, name_len + extra_len + comment_len, "central directory entry");
    e.name.assign(reinterpret_cast<const char*>(base_ + p + 46), name_len);
    // zip64 extra field: the 64-bit values of the fields saturated above, in this order.
    for (uint64_t x = p + 46 + name_len; x + 4 <= p + 46 + name_len + extra_len;) {
      const uint16_t id = u16(x), len = u16(x + 2);
      if (id == 0x0001) {
        uint64_t y = x + 4;
        if (e.size == 0xFFFFFFFFu && y + 8 <= x + 4 + len) e.size = u64(y), y += 8;
        if (csize == 0xFFFFFFFFu && y + 8 <= x + 4 + len) csize = u64(y), y += 8;
        if (local == 0xFFFFFFFFu && y + 8 <= x + 4 + len) local = u64(y), y += 8;
      }
      x += 4 + len;
    }
    p += 46 + name_len + extra_len + comment_len;
    need(local, 30, "local file header");
    if (u32(local) != kLocalSig)
      THROW_USER_ERROR(where, ": corrupt zip archive (bad local header signature for '", e.name,
                       "')");
    e.data_offset = local + 30 + u16(local + 26) + u16(local + 28);
    if (e.method == 0 && csize != e.size)
      THROW_USER_ERROR(where, ": corrupt zip archive (stored member '", e.name,
                       "' has different compressed and uncompressed sizes)");
    need(e.data_offset, csize, ("data of '" + e.name + "'").c_str());
    index_[e.name] = entries_.size();
    entries_.push_back(std::move(e));
  }
}

const ZipReader::Entry* ZipReader::Find(const std::string& name) const {
  const auto it = index_.find(name);
  return it == index_.end() ? nullptr : &entries_[it->second];
}

const uint8_t* ZipReader::Data(const Entry& e, bool verify_crc) const {
  if (e.method != 0)
    THROW_USER_ERROR(path_.string(), ": zip member '", e.name, "' is compressed (method ",
                     e.method, "); torch.save stores members uncompressed, re-save the file");
  const uint8_t* d = base_ + e.data_offset;
  if (verify_crc && Crc32(d, e.size) != e.crc32)
    THROW_USER_ERROR(path_.string(), ": corrupt zip archive (CRC-32 mismatch in '", e.name, "')");
  return d;
}

// ---------------------------------------------------------------------------------------------
// Pickle

namespace {

using Kind = PickleValue::Kind;

// What the checkpoint hooks build (PickleValue::Kind::kNative).
class StorageValue : public PickleNative {
 public:
  explicit StorageValue(std::shared_ptr<const CheckpointStorage> s) : storage(std::move(s)) {}
  std::string TypeName() const override { return "storage"; }
  std::shared_ptr<const CheckpointStorage> storage;
};
class TensorValue : public PickleNative {
 public:
  std::string TypeName() const override { return "tensor"; }
  CheckpointTensor tensor;
};

PickleRef MakeTensor(CheckpointTensor t) {
  auto v = MakePickleValue(Kind::kNative);
  auto tv = std::make_shared<TensorValue>();
  tv->tensor = std::move(t);
  v->native = std::move(tv);
  return v;
}

bool StorageDtype(const std::string& global, CheckpointDtype* dtype) {
  static const std::map<std::string, CheckpointDtype> kTypes = {
      {"torch.FloatStorage", CheckpointDtype::kFloat32},
      {"torch.DoubleStorage", CheckpointDtype::kFloat64},
      {"torch.HalfStorage", CheckpointDtype::kFloat16},
      {"torch.BFloat16Storage", CheckpointDtype::kBFloat16},
      {"torch.LongStorage", CheckpointDtype::kInt64},
      {"torch.IntStorage", CheckpointDtype::kInt32},
      {"torch.ShortStorage", CheckpointDtype::kInt16},
      {"torch.CharStorage", CheckpointDtype::kInt8},
      {"torch.ByteStorage", CheckpointDtype::kUInt8},
      {"torch.BoolStorage", CheckpointDtype::kBool},
  };
  const auto it = kTypes.find(global);
  if (it == kTypes.end()) return false;
  *dtype = it->second;
  return true;
}

// The torch side of a state-dict pickle: OrderedDict, tensor views of storages, parameters.
// The storages themselves come from `load_storage` (persistent ids).
class TorchHooks {
 public:
  TorchHooks(std::string where,
             std::function<std::shared_ptr<const CheckpointStorage>(const PickleRef&)> load)
      : where_(std::move(where)), load_storage_(std::move(load)) {}

  PickleHooks Hooks() {
    PickleHooks h;
    h.profile = PickleProfile::kTorchCheckpoint;
    h.call = [this](const std::string& g, const PickleRef& args, bool newobj) {
      return Call(g, args, newobj);
    };
    h.build = [this](const PickleRef& obj, const PickleRef& state) { Build(obj, state); };
    h.persistent_load = [this](const PickleRef& pid) {
      auto v = MakePickleValue(Kind::kNative);
      v->native = std::make_shared<StorageValue>(load_storage_(pid));
      return v;
    };
    return h;
  }

 private:
  [[noreturn]] void Fail(const std::string& message) const { PickleFail(where_, message); }
  int64_t AsInt(const PickleRef& v, const char* what) const {
    if (v->is_int()) return v->i;
    Fail(std::string(what) + " must be an int, got " + v->TypeName());
  }
  std::vector<int64_t> AsInts(const PickleRef& v, const char* what) const {
    if (v->kind != Kind::kTuple && v->kind != Kind::kList)
      Fail(std::string(what) + " must be a tuple, got " + v->TypeName());
    std::vector<int64_t> out;
    for (const auto& x : v->items) out.push_back(AsInt(x, what));
    return out;
  }

  PickleRef Call(const std::string& g, const PickleRef& args, bool newobj) {
    const auto& a = args->items;
    if (g == "collections.OrderedDict") {
      auto d = MakePickleValue(Kind::kDict);
      if (!newobj && !a.empty() && a[0]->kind == Kind::kList) {
        for (const auto& pair : a[0]->items) {
          if (pair->items.size() != 2) Fail("OrderedDict item is not a pair");
          PickleDictSet(d, pair->items[0], pair->items[1]);
        }
      }
      return d;
    }
    if (newobj) Fail("NEWOBJ of unsupported class '" + g + "'");
    if (g == "torch._utils._rebuild_tensor_v2") {
      // (storage, storage_offset, size, stride, requires_grad, backward_hooks[, metadata])
      if (a.size() < 4) Fail("_rebuild_tensor_v2 needs at least 4 arguments");
      const auto* storage = a[0]->As<StorageValue>();
      if (!storage) Fail("_rebuild_tensor_v2: first argument is not a storage");
      CheckpointTensor ct;
      ct.storage = storage->storage;
      ct.storage_offset = AsInt(a[1], "storage offset");
      ct.sizes = AsInts(a[2], "tensor size");
      ct.strides = AsInts(a[3], "tensor stride");
      ct.requires_grad = a.size() > 4 && a[4]->kind == Kind::kBool && a[4]->b;
      if (ct.sizes.size() != ct.strides.size()) Fail("tensor size and stride differ in length");
      int64_t last = ct.storage_offset;
      bool empty = false;
      for (size_t d = 0; d < ct.sizes.size(); ++d) {
        if (ct.sizes[d] < 0 || ct.strides[d] < 0) Fail("negative tensor size or stride");
        if (ct.sizes[d] == 0) empty = true;
        else last += (ct.sizes[d] - 1) * ct.strides[d];
      }
      if (ct.storage_offset < 0 || (!empty && last >= ct.storage->numel))
        Fail("tensor view reaches element " + std::to_string(last) + " of storage '" +
             ct.storage->key + "' which has " + std::to_string(ct.storage->numel));
      return MakeTensor(std::move(ct));
    }
    if (g == "torch._utils._rebuild_parameter") {
      // (tensor, requires_grad, backward_hooks)
      const auto* t = a.empty() ? nullptr : a[0]->As<TensorValue>();
      if (!t) Fail("_rebuild_parameter: first argument is not a tensor");
      CheckpointTensor ct = t->tensor;
      ct.is_parameter = true;
      ct.requires_grad = a.size() > 1 && a[1]->kind == Kind::kBool && a[1]->b;
      return MakeTensor(std::move(ct));
    }
    Fail("cannot call '" + g + "'");
  }

  // BUILD: an OrderedDict's state is more items; tensors carry only Python attributes here.
  void Build(const PickleRef& obj, const PickleRef& state) {
    if (obj->kind == Kind::kDict && state->kind == Kind::kDict) {
      for (size_t k = 0; k + 1 < state->items.size(); k += 2)
        PickleDictSet(obj, state->items[k], state->items[k + 1]);
    } else if (!obj->As<TensorValue>() && obj->kind != Kind::kDict) {
      Fail("BUILD on a " + obj->TypeName());
    }
  }

  std::string where_;
  std::function<std::shared_ptr<const CheckpointStorage>(const PickleRef&)> load_storage_;
};

// The walks below recurse over nested containers; a pickle can nest them as deep as it has
// bytes, so the depth is bounded (a state dict nests a few levels).
constexpr int kMaxNesting = 512;

std::string Repr(const PickleRef& v, int depth = 0) {
  if (depth > 32) return "...";  // for messages and `others` only
  std::ostringstream os;
  switch (v->kind) {
    case Kind::kNone: return "None";
    case Kind::kBool: return v->b ? "True" : "False";
    case Kind::kInt: return std::to_string(v->i);
    case Kind::kFloat: os << std::setprecision(17) << v->f; return os.str();
    case Kind::kStr: return "'" + v->s + "'";
    case Kind::kBytes: return "b<" + std::to_string(v->s.size()) + " bytes>";
    case Kind::kTuple:
    case Kind::kList: {
      os << (v->kind == Kind::kTuple ? "(" : "[");
      for (size_t k = 0; k < v->items.size(); ++k)
        os << (k ? ", " : "") << Repr(v->items[k], depth + 1);
      if (v->kind == Kind::kTuple && v->items.size() == 1) os << ",";
      os << (v->kind == Kind::kTuple ? ")" : "]");
      return os.str();
    }
    case Kind::kDict: return "{" + std::to_string(v->dict_size()) + " items}";
    case Kind::kGlobal: return "<" + v->s + ">";
    default: return "<" + v->TypeName() + ">";
  }
}

bool HoldsTensors(const PickleRef& v, int depth = 0) {
  if (depth > kMaxNesting) return false;  // Flatten refuses such nesting
  if (v->As<TensorValue>() || v->kind == Kind::kDict) return true;
  if (v->kind == Kind::kList || v->kind == Kind::kTuple)
    for (const auto& x : v->items)
      if (HoldsTensors(x, depth + 1)) return true;
  return false;
}

void Flatten(const PickleRef& v, const std::string& name, PytorchCheckpoint* out, int depth = 0) {
  if (depth > kMaxNesting)
    THROW_USER_ERROR(out->path.string(), ": containers nested deeper than ", kMaxNesting,
                     " levels at '", name.substr(0, 200), "'");
  const std::string prefix = name.empty() ? "" : name + ".";
  if (const auto* t = v->As<TensorValue>()) {
    out->tensors.emplace_back(name, t->tensor);
  } else if (v->kind == Kind::kDict) {
    for (size_t k = 0; k + 1 < v->items.size(); k += 2) {
      const PickleRef& key = v->items[k];
      Flatten(v->items[k + 1], prefix + (key->kind == Kind::kStr ? key->s : Repr(key)), out,
              depth + 1);
    }
  } else if ((v->kind == Kind::kList || v->kind == Kind::kTuple) && HoldsTensors(v)) {
    for (size_t k = 0; k < v->items.size(); ++k)
      Flatten(v->items[k], prefix + std::to_string(k), out, depth + 1);
  } else {
    out->others.emplace_back(name, Repr(v));
  }
}

}  // namespace

bool IsPytorchCheckpoint(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return false;
  try {
    ZipReader zip(path);
    for (const auto& e : zip.entries()) {
      const auto& n = e.name;
      if (n == "data.pkl" || (n.size() > 9 && n.compare(n.size() - 9, 9, "/data.pkl") == 0))
        return true;
    }
  } catch (const std::exception&) {
  }
  return false;
}

PytorchCheckpoint ReadPytorchCheckpoint(const std::filesystem::path& path,
                                        const PytorchCheckpointOptions& options) {
  if (!std::filesystem::exists(path)) THROW_USER_ERROR("checkpoint not found: ", path.string());
  ZipReader zip(path);
  const std::string where = path.string();
  // The data.pkl closest to the root names the record folder (torch uses one folder).
  const ZipReader::Entry* pkl = nullptr;
  for (const auto& e : zip.entries()) {
    const auto& n = e.name;
    const bool is_pkl =
        n == "data.pkl" || (n.size() > 9 && n.compare(n.size() - 9, 9, "/data.pkl") == 0);
    if (is_pkl && (!pkl || n.size() < pkl->name.size())) pkl = &e;
  }
  if (!pkl)
    THROW_USER_ERROR(where, ": zip archive without a data.pkl record (not a torch.save file)");
  PytorchCheckpoint ckpt;
  ckpt.path = path;
  const std::string dir = pkl->name.substr(0, pkl->name.size() - 8);  // "<stem>/" or ""
  ckpt.archive_stem = dir.empty() ? "" : dir.substr(0, dir.size() - 1);
  auto record = [&](const std::string& name) -> std::string {
    const ZipReader::Entry* e = zip.Find(dir + name);
    if (!e) return "";
    const uint8_t* d = zip.Data(*e, options.verify_crc);
    std::string s(reinterpret_cast<const char*>(d), e->size);
    while (!s.empty() && (s.back() == '\n' || s.back() == '\r' || s.back() == ' ')) s.pop_back();
    return s;
  };
  ckpt.byteorder = record("byteorder");
  if (ckpt.byteorder.empty()) ckpt.byteorder = "little";  // torch < 1.12 wrote no record
  ckpt.version = record("version");
  if (ckpt.byteorder != "little" && ckpt.byteorder != "big")
    THROW_USER_ERROR(where, ": unknown byteorder record '", ckpt.byteorder, "'");
  const bool swap = ckpt.byteorder == "big";

  std::map<std::string, std::shared_ptr<const CheckpointStorage>> storages;
  auto load_storage = [&](const PickleRef& pid) -> std::shared_ptr<const CheckpointStorage> {
    // ('storage', torch.<Type>Storage, key, location, numel)
    if (pid->kind != Kind::kTuple || pid->items.size() < 5 || pid->items[0]->s != "storage" ||
        pid->items[1]->kind != Kind::kGlobal || pid->items[2]->kind != Kind::kStr ||
        !pid->items[4]->is_int())
      THROW_USER_ERROR(where, ": unsupported persistent id ", Repr(pid));
    const std::string& key = pid->items[2]->s;
    if (auto it = storages.find(key); it != storages.end()) return it->second;
    CheckpointDtype dtype;
    if (!StorageDtype(pid->items[1]->s, &dtype))
      THROW_USER_ERROR(where, ": unsupported storage type '", pid->items[1]->s, "'");
    auto s = std::make_shared<CheckpointStorage>();
    s->key = key;
    s->dtype = dtype;
    s->numel = pid->items[4]->i;
    const ZipReader::Entry* e = zip.Find(dir + "data/" + key);
    if (!e) THROW_USER_ERROR(where, ": storage record '", dir, "data/", key, "' is missing");
    const int es = CheckpointDtypeSize(dtype);
    if (s->numel < 0 || e->size < static_cast<uint64_t>(s->numel) * es)
      THROW_USER_ERROR(where, ": storage record '", e->name, "' has ", e->size, " bytes, ",
                       s->numel, " ", CheckpointDtypeName(dtype), " elements need ",
                       s->numel * es);
    const uint8_t* d = zip.Data(*e, options.verify_crc);
    if (swap && es > 1) {
      auto buf = std::make_shared<std::vector<uint8_t>>(d, d + s->numel * es);
      for (int64_t k = 0; k < s->numel; ++k)
        std::reverse(buf->begin() + k * es, buf->begin() + (k + 1) * es);
      s->data = buf->data();
      s->owner = buf;
    } else {
      s->data = d;
      s->owner = zip.owner();
    }
    storages[key] = s;
    return s;
  };
  TorchHooks hooks(where + ":" + pkl->name, load_storage);
  const PickleRef root =
      Unpickle(zip.Data(*pkl, options.verify_crc), pkl->size, where + ":" + pkl->name, hooks.Hooks());
  if (root->kind != Kind::kDict)
    THROW_USER_ERROR(where, ": the checkpoint holds a ", root->TypeName(),
                     ", not a dict of tensors (state dict)");
  Flatten(root, "", &ckpt);
  ckpt.num_storages = storages.size();
  return ckpt;
}

}  // namespace traqpoint
