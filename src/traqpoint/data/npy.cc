// .npy parsing/serialisation and .npz archives through libzip.
#include "traqpoint/data/npy.h"

#include <zip.h>

#include <algorithm>
#include <cstring>
#include <fstream>
#include <sstream>

#include "traqpoint/data/pickle.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"
#include "traqpoint/util/limits.h"

namespace traqpoint {
namespace fs = std::filesystem;
namespace {

constexpr char kMagic[] = "\x93NUMPY";

// Parses the dtype string of a header ("<f4", "|u1", "<U12", ">f8", ...). Sets *swap for
// big-endian multi-byte types so the caller can swap the bytes in place.
void ParseDescr(const std::string& descr, const std::string& what, NpyArray* a, bool* swap) {
  *swap = false;
  if (descr.size() >= 2 && descr[1] == 'O') {
    a->dtype = NpyDtype::kObject;
    a->itemsize = 8;
    return;
  }
  if (descr.size() < 3) THROW_USER_ERROR(what, ": unsupported .npy dtype '", descr, "'");
  const char order = descr[0];
  const char kind = descr[1];
  const std::string size_str = descr.substr(2);
  int64_t n = 0;
  try {
    n = std::stoll(size_str);
  } catch (...) {
    THROW_USER_ERROR(what, ": unsupported .npy dtype '", descr, "'");
  }
  const bool big = order == '>';
  if (kind == 'f' && n == 4) {
    a->dtype = NpyDtype::kFloat32;
  } else if (kind == 'f' && n == 8) {
    a->dtype = NpyDtype::kFloat64;
  } else if (kind == 'i' && n == 8) {
    a->dtype = NpyDtype::kInt64;
  } else if (kind == 'i' && n == 4) {
    a->dtype = NpyDtype::kInt32;
  } else if (kind == 'u' && n == 1) {
    a->dtype = NpyDtype::kUInt8;
  } else if (kind == 'b' && n == 1) {
    a->dtype = NpyDtype::kBool;
  } else if (kind == 'U') {
    a->dtype = NpyDtype::kUnicode;
    a->itemsize = 4 * n;
    *swap = big;
    return;
  } else if (kind == 'S') {
    a->dtype = NpyDtype::kBytes;
    a->itemsize = n;
    return;
  } else {
    THROW_USER_ERROR(what, ": unsupported .npy dtype '", descr,
                     "' (supported: <f4 <f8 <i8 <i4 |u1 |b1 <U.. |S..)");
  }
  a->itemsize = n;
  *swap = big && n > 1;
}

// Value of `key` in the Python dict literal of a .npy header, as raw text.
std::string HeaderField(const std::string& header, const std::string& key,
                        const std::string& what) {
  const std::string quoted = "'" + key + "'";
  auto pos = header.find(quoted);
  if (pos == std::string::npos) THROW_USER_ERROR(what, ": .npy header lacks '", key, "'");
  pos = header.find(':', pos + quoted.size());
  if (pos == std::string::npos) THROW_USER_ERROR(what, ": malformed .npy header");
  ++pos;
  while (pos < header.size() && header[pos] == ' ') ++pos;
  if (pos >= header.size()) THROW_USER_ERROR(what, ": malformed .npy header");
  if (header[pos] == '\'') {
    const auto end = header.find('\'', pos + 1);
    if (end == std::string::npos) THROW_USER_ERROR(what, ": malformed .npy header");
    return header.substr(pos + 1, end - pos - 1);
  }
  if (header[pos] == '(') {
    const auto end = header.find(')', pos);
    if (end == std::string::npos) THROW_USER_ERROR(what, ": malformed .npy header");
    return header.substr(pos, end - pos + 1);
  }
  auto end = header.find_first_of(",}", pos);
  return header.substr(pos, end - pos);
}

std::vector<int64_t> ParseShape(const std::string& tuple, const std::string& what) {
  std::vector<int64_t> shape;
  std::string inner = tuple.substr(1, tuple.size() - 2);
  std::replace(inner.begin(), inner.end(), ',', ' ');
  std::istringstream is(inner);
  std::string tok;
  while (is >> tok) {
    try {
      shape.push_back(std::stoll(tok));
    } catch (...) {
      THROW_USER_ERROR(what, ": malformed .npy shape ", tuple);
    }
    if (shape.back() < 0) THROW_USER_ERROR(what, ": negative .npy shape ", tuple);
  }
  // The element count (times up to 8 bytes) must fit in int64: every size computed from the
  // shape later relies on it.
  int64_t n = 1;
  for (int64_t d : shape) {
    if (__builtin_mul_overflow(n, d, &n) || n > (int64_t(1) << 59))
      THROW_USER_ERROR(what, ": .npy shape ", tuple, " has more elements than any file can hold");
  }
  return shape;
}

std::string DescrOf(const NpyArray& a) {
  switch (a.dtype) {
    case NpyDtype::kFloat32: return "<f4";
    case NpyDtype::kFloat64: return "<f8";
    case NpyDtype::kInt64: return "<i8";
    case NpyDtype::kInt32: return "<i4";
    case NpyDtype::kUInt8: return "|u1";
    case NpyDtype::kBool: return "|b1";
    case NpyDtype::kUnicode: return "<U" + std::to_string(a.itemsize / 4);
    case NpyDtype::kBytes: return "|S" + std::to_string(a.itemsize);
    case NpyDtype::kObject:
      THROW_USER_ERROR("writing object arrays (pickles) is not supported");
  }
  return "";
}

void AppendUtf8(uint32_t c, std::string* out) {
  if (c < 0x80) {
    out->push_back(static_cast<char>(c));
  } else if (c < 0x800) {
    out->push_back(static_cast<char>(0xC0 | (c >> 6)));
    out->push_back(static_cast<char>(0x80 | (c & 0x3F)));
  } else if (c < 0x10000) {
    out->push_back(static_cast<char>(0xE0 | (c >> 12)));
    out->push_back(static_cast<char>(0x80 | ((c >> 6) & 0x3F)));
    out->push_back(static_cast<char>(0x80 | (c & 0x3F)));
  } else {
    out->push_back(static_cast<char>(0xF0 | (c >> 18)));
    out->push_back(static_cast<char>(0x80 | ((c >> 12) & 0x3F)));
    out->push_back(static_cast<char>(0x80 | ((c >> 6) & 0x3F)));
    out->push_back(static_cast<char>(0x80 | (c & 0x3F)));
  }
}

// Decodes UTF-8 into code points (invalid bytes pass through as Latin-1).
std::vector<uint32_t> DecodeUtf8(const std::string& s) {
  std::vector<uint32_t> cps;
  for (size_t i = 0; i < s.size();) {
    const auto c = static_cast<unsigned char>(s[i]);
    int len = c < 0x80 ? 1 : (c >> 5) == 6 ? 2 : (c >> 4) == 14 ? 3 : (c >> 3) == 30 ? 4 : 1;
    if (i + len > s.size()) len = 1;
    uint32_t cp = len == 1 ? c : len == 2 ? (c & 0x1F) : len == 3 ? (c & 0x0F) : (c & 0x07);
    for (int k = 1; k < len; ++k) cp = (cp << 6) | (static_cast<unsigned char>(s[i + k]) & 0x3F);
    cps.push_back(cp);
    i += len;
  }
  return cps;
}

int CvDepthOf(NpyDtype d) {
  switch (d) {
    case NpyDtype::kFloat32: return CV_32F;
    case NpyDtype::kInt32: return CV_32S;
    case NpyDtype::kUInt8:
    case NpyDtype::kBool: return CV_8U;
    default: return CV_64F;
  }
}

std::string ZipErrorString(int code) {
  zip_error_t err;
  zip_error_init_with_code(&err, code);
  std::string s = zip_error_strerror(&err);
  zip_error_fini(&err);
  return s;
}

}  // namespace

namespace {
std::string describe_shape(const std::vector<int64_t>& shape) {
  std::string s = "[";
  for (size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
  return s + "]";
}
}  // namespace

std::string NpyDtypeName(NpyDtype dtype, int64_t itemsize) {
  switch (dtype) {
    case NpyDtype::kFloat32: return "float32";
    case NpyDtype::kFloat64: return "float64";
    case NpyDtype::kInt64: return "int64";
    case NpyDtype::kInt32: return "int32";
    case NpyDtype::kUInt8: return "uint8";
    case NpyDtype::kBool: return "bool";
    case NpyDtype::kUnicode: return "<U" + std::to_string(itemsize / 4);
    case NpyDtype::kBytes: return "|S" + std::to_string(itemsize);
    case NpyDtype::kObject: return "object";
  }
  return "?";
}

int64_t NpyArray::numel() const {
  int64_t n = 1;
  for (int64_t s : shape) {
    if (s < 0 || __builtin_mul_overflow(n, s, &n))
      THROW_USER_ERROR("array shape ", describe_shape(shape), " overflows the element count");
  }
  return n;
}

std::string NpyArray::describe() const {
  std::string s = NpyDtypeName(dtype, itemsize) + " [";
  for (size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
  return s + "]";
}

double NpyArray::at(int64_t i) const {
  THROW_CHECK(is_numeric(), "string array ", describe(), " has no numeric value");
  THROW_CHECK(i >= 0 && i < numel(), "index ", i, " out of range for ", describe());
  const uint8_t* p = bytes.data() + i * itemsize;
  switch (dtype) {
    case NpyDtype::kFloat32: {
      float v;
      std::memcpy(&v, p, 4);
      return v;
    }
    case NpyDtype::kFloat64: {
      double v;
      std::memcpy(&v, p, 8);
      return v;
    }
    case NpyDtype::kInt64: {
      int64_t v;
      std::memcpy(&v, p, 8);
      return static_cast<double>(v);
    }
    case NpyDtype::kInt32: {
      int32_t v;
      std::memcpy(&v, p, 4);
      return v;
    }
    case NpyDtype::kUInt8: return *p;
    case NpyDtype::kBool: return *p ? 1.0 : 0.0;
    default: return 0.0;
  }
}

std::vector<std::string> NpyArray::strings() const {
  THROW_CHECK(!is_numeric(), "array ", describe(), " is not a string array");
  std::vector<std::string> out;
  if (is_object()) {
    for (const auto& o : objects) {
      if (!o || o->is_none()) {
        out.emplace_back();
      } else if (o->kind == PyValue::Kind::kStr || o->kind == PyValue::Kind::kBytes) {
        out.push_back(o->s);
      } else {
        THROW_USER_ERROR("object array element is a ", o->TypeName(), ", not a string");
      }
    }
    return out;
  }
  out.reserve(numel());
  for (int64_t i = 0; i < numel(); ++i) {
    const uint8_t* p = bytes.data() + i * itemsize;
    std::string s;
    if (dtype == NpyDtype::kBytes) {
      s.assign(reinterpret_cast<const char*>(p), itemsize);
      s.erase(s.find_last_not_of('\0') + 1);
    } else {
      for (int64_t k = 0; k < itemsize / 4; ++k) {
        uint32_t c;
        std::memcpy(&c, p + 4 * k, 4);
        if (c == 0) break;
        AppendUtf8(c, &s);
      }
    }
    out.push_back(std::move(s));
  }
  return out;
}

Eigen::MatrixXd NpyArray::matrix() const {
  THROW_CHECK(ndim() <= 2, "array ", describe(), " is not 2-d");
  const int64_t rows = ndim() == 0 ? 1 : shape[0];
  const int64_t cols = ndim() == 2 ? shape[1] : 1;
  Eigen::MatrixXd m(rows, cols);
  for (int64_t r = 0; r < rows; ++r)
    for (int64_t c = 0; c < cols; ++c) m(r, c) = at(r * cols + c);
  return m;
}

Eigen::MatrixXd NpyArray::matrix(int64_t i) const {
  THROW_CHECK(ndim() == 3, "array ", describe(), " is not 3-d");
  THROW_CHECK(i >= 0 && i < shape[0], "index ", i, " out of range for ", describe());
  const int64_t rows = shape[1], cols = shape[2];
  Eigen::MatrixXd m(rows, cols);
  for (int64_t r = 0; r < rows; ++r)
    for (int64_t c = 0; c < cols; ++c) m(r, c) = at((i * rows + r) * cols + c);
  return m;
}

cv::Mat NpyArray::mat() const {
  THROW_CHECK(is_numeric(), "string array ", describe(), " has no cv::Mat form");
  THROW_CHECK(ndim() == 2 || (ndim() == 3 && shape[2] <= 4), "array ", describe(),
              " is not [H,W] or [H,W,C<=4]");
  const int channels = ndim() == 3 ? static_cast<int>(shape[2]) : 1;
  const int depth = CvDepthOf(dtype);
  cv::Mat m(static_cast<int>(shape[0]), static_cast<int>(shape[1]), CV_MAKETYPE(depth, channels));
  if (dtype == NpyDtype::kInt64) {
    double* dst = m.ptr<double>();
    for (int64_t i = 0; i < numel(); ++i) dst[i] = at(i);
  } else if (dtype == NpyDtype::kBool) {
    uint8_t* dst = m.ptr<uint8_t>();
    for (int64_t i = 0; i < numel(); ++i) dst[i] = bytes[i] ? 1 : 0;
  } else {
    std::memcpy(m.data, bytes.data(), bytes.size());
  }
  return m;
}

NpyArray NpyArray::FromMat(const cv::Mat& m_in) {
  cv::Mat m = m_in.isContinuous() ? m_in : m_in.clone();
  NpyArray a;
  switch (m.depth()) {
    case CV_32F: a.dtype = NpyDtype::kFloat32; a.itemsize = 4; break;
    case CV_64F: a.dtype = NpyDtype::kFloat64; a.itemsize = 8; break;
    case CV_32S: a.dtype = NpyDtype::kInt32; a.itemsize = 4; break;
    case CV_8U: a.dtype = NpyDtype::kUInt8; a.itemsize = 1; break;
    default: THROW_CHECK(false, "unsupported cv::Mat depth ", m.depth());
  }
  a.shape = {m.rows, m.cols};
  if (m.channels() > 1) a.shape.push_back(m.channels());
  a.bytes.assign(m.data, m.data + m.total() * m.elemSize());
  return a;
}

NpyArray NpyArray::FromMatrix(const Eigen::MatrixXd& m) {
  std::vector<double> v(m.size());
  for (int r = 0; r < m.rows(); ++r)
    for (int c = 0; c < m.cols(); ++c) v[r * m.cols() + c] = m(r, c);
  return FromDoubles(v, {m.rows(), m.cols()});
}

NpyArray NpyArray::FromDoubles(const std::vector<double>& v, std::vector<int64_t> shape) {
  NpyArray a;
  a.dtype = NpyDtype::kFloat64;
  a.itemsize = 8;
  a.shape = std::move(shape);
  THROW_CHECK_EQ(a.numel(), static_cast<int64_t>(v.size()));
  a.bytes.resize(v.size() * 8);
  std::memcpy(a.bytes.data(), v.data(), a.bytes.size());
  return a;
}

NpyArray NpyArray::FromInt64(const std::vector<int64_t>& v, std::vector<int64_t> shape) {
  NpyArray a;
  a.dtype = NpyDtype::kInt64;
  a.itemsize = 8;
  a.shape = std::move(shape);
  THROW_CHECK_EQ(a.numel(), static_cast<int64_t>(v.size()));
  a.bytes.resize(v.size() * 8);
  std::memcpy(a.bytes.data(), v.data(), a.bytes.size());
  return a;
}

NpyArray NpyArray::FromStrings(const std::vector<std::string>& v) {
  std::vector<std::vector<uint32_t>> cps;
  size_t width = 1;
  for (const auto& s : v) {
    cps.push_back(DecodeUtf8(s));
    width = std::max(width, cps.back().size());
  }
  NpyArray a;
  a.dtype = NpyDtype::kUnicode;
  a.itemsize = static_cast<int64_t>(4 * width);
  a.shape = {static_cast<int64_t>(v.size())};
  a.bytes.assign(v.size() * a.itemsize, 0);
  for (size_t i = 0; i < v.size(); ++i) {
    // An empty string has no code points and may have no buffer: memcpy from null is UB.
    if (!cps[i].empty())
      std::memcpy(a.bytes.data() + i * a.itemsize, cps[i].data(), 4 * cps[i].size());
  }
  return a;
}

NpyArray NpyFromRaw(const std::string& descr, std::vector<int64_t> shape, const std::string& raw,
                    const std::string& what) {
  NpyArray a;
  bool swap = false;
  ParseDescr(descr, what, &a, &swap);
  THROW_CHECK(!a.is_object(), what, ": raw bytes for an object dtype");
  a.shape = std::move(shape);
  const size_t nbytes = static_cast<size_t>(a.numel() * a.itemsize);
  if (raw.size() != nbytes)
    THROW_USER_ERROR(what, ": array data of ", raw.size(), " bytes for ", a.describe(), " (",
                     nbytes, " expected)");
  a.bytes.assign(raw.begin(), raw.end());
  if (swap) {
    const int64_t w = a.dtype == NpyDtype::kUnicode ? 4 : a.itemsize;
    for (size_t i = 0; i + w <= a.bytes.size(); i += w)
      std::reverse(a.bytes.begin() + i, a.bytes.begin() + i + w);
  }
  return a;
}

NpyArray ParseNpy(const std::string& data, const std::string& what) {
  if (data.size() < 10 || data.compare(0, 6, kMagic, 6) != 0)
    THROW_USER_ERROR(what, ": not a .npy file (bad magic)");
  const int major = static_cast<unsigned char>(data[6]);
  size_t header_len = 0, offset = 0;
  if (major == 1) {
    header_len = static_cast<unsigned char>(data[8]) | (static_cast<unsigned char>(data[9]) << 8);
    offset = 10;
  } else if (major == 2 || major == 3) {
    if (data.size() < 12) THROW_USER_ERROR(what, ": truncated .npy header");
    for (int k = 0; k < 4; ++k)
      header_len |= static_cast<size_t>(static_cast<unsigned char>(data[8 + k])) << (8 * k);
    offset = 12;
  } else {
    THROW_USER_ERROR(what, ": unsupported .npy format version ", major);
  }
  if (data.size() < offset + header_len) THROW_USER_ERROR(what, ": truncated .npy header");
  const std::string header = data.substr(offset, header_len);
  NpyArray a;
  bool swap = false;
  ParseDescr(HeaderField(header, "descr", what), what, &a, &swap);
  const std::string fortran = HeaderField(header, "fortran_order", what);
  a.shape = ParseShape(HeaderField(header, "shape", what), what);
  if (fortran.find("True") != std::string::npos && a.ndim() > 1)
    THROW_USER_ERROR(what, ": Fortran-order arrays are not supported (save with C order)");
  if (a.is_object()) {
    // numpy.save pickles the whole object array after the header.
    const PyRef v = Unpickle(data, offset + header_len, what);
    const NpyArray* held = AsNpyArray(v);
    if (!held || !held->is_object() || held->numel() != a.numel())
      THROW_USER_ERROR(what, ": the pickle of an object array holds a ", v->TypeName(),
                       ", not an object array of ", a.numel(), " elements");
    NpyArray out = *held;
    out.shape = a.shape;
    return out;
  }
  const size_t nbytes = static_cast<size_t>(a.numel() * a.itemsize);
  const size_t begin = offset + header_len;
  if (data.size() < begin + nbytes)
    THROW_USER_ERROR(what, ": truncated .npy data (", data.size() - begin, " of ", nbytes,
                     " bytes for ", a.describe(), ")");
  a.bytes.assign(data.begin() + begin, data.begin() + begin + nbytes);
  if (swap) {
    const int64_t w = a.dtype == NpyDtype::kUnicode ? 4 : a.itemsize;
    for (size_t i = 0; i + w <= a.bytes.size(); i += w)
      std::reverse(a.bytes.begin() + i, a.bytes.begin() + i + w);
  }
  return a;
}

std::string SerializeNpy(const NpyArray& a) {
  THROW_CHECK_EQ(static_cast<int64_t>(a.bytes.size()), a.numel() * a.itemsize,
                 "byte count does not match ", a.describe());
  std::string shape = "(";
  for (size_t i = 0; i < a.shape.size(); ++i) shape += std::to_string(a.shape[i]) + ", ";
  if (a.shape.size() > 1) shape.resize(shape.size() - 2);
  if (a.shape.size() == 1) shape.resize(shape.size() - 1);
  shape += ")";
  std::string header = "{'descr': '" + DescrOf(a) + "', 'fortran_order': False, 'shape': " +
                       shape + ", }";
  // Pad with spaces + '\n' so that data starts 64-byte aligned, as numpy does.
  const bool v2 = header.size() + 11 > 65535;
  const size_t prefix = v2 ? 12 : 10;
  const size_t total = ((prefix + header.size() + 1 + 63) / 64) * 64;
  header.append(total - prefix - header.size() - 1, ' ');
  header.push_back('\n');
  std::string out(kMagic, 6);
  out.push_back(static_cast<char>(v2 ? 2 : 1));
  out.push_back(0);
  const size_t len = header.size();
  for (size_t k = 0; k < (v2 ? 4u : 2u); ++k) out.push_back(static_cast<char>((len >> (8 * k)) & 0xFF));
  out += header;
  out.append(reinterpret_cast<const char*>(a.bytes.data()), a.bytes.size());
  return out;
}

NpyArray ReadNpy(const fs::path& path) {
  CheckFileExists(path, ".npy file");
  return ParseNpy(ReadFile(path), path.string());
}

void WriteNpy(const fs::path& path, const NpyArray& a) {
  WriteTextAtomically(path, SerializeNpy(a));
}

std::map<std::string, NpyArray> ReadNpz(const fs::path& path) {
  CheckFileExists(path, ".npz file");
  int code = 0;
  zip_t* z = zip_open(path.c_str(), ZIP_RDONLY | ZIP_CHECKCONS, &code);
  if (!z) {
    THROW_USER_ERROR(path.string(), ": cannot open .npz archive (truncated or not a zip file: ",
                     ZipErrorString(code), ")");
  }
  std::map<std::string, NpyArray> out;
  try {
    const zip_int64_t n = zip_get_num_entries(z, 0);
    for (zip_int64_t i = 0; i < n; ++i) {
      zip_stat_t st;
      zip_stat_init(&st);
      if (zip_stat_index(z, i, 0, &st) != 0)
        THROW_USER_ERROR(path.string(), ": corrupt .npz entry ", i, ": ", zip_strerror(z));
      std::string name = st.name;
      if (!name.empty() && name.back() == '/') continue;
      // The buffer below is allocated from this header field: bound it first.
      CheckArchiveMemberSize(
          st.size, (st.valid & ZIP_STAT_COMP_SIZE) ? static_cast<int64_t>(st.comp_size) : -1,
          (st.valid & ZIP_STAT_COMP_METHOD) && st.comp_method != ZIP_CM_STORE,
          path.string() + ": member " + name);
      zip_file_t* f = zip_fopen_index(z, i, 0);
      if (!f) THROW_USER_ERROR(path.string(), ": cannot read member ", name, ": ", zip_strerror(z));
      std::string data(static_cast<size_t>(st.size), '\0');
      zip_int64_t got = 0;
      while (got < static_cast<zip_int64_t>(st.size)) {
        const zip_int64_t r = zip_fread(f, data.data() + got, st.size - got);
        if (r <= 0) break;
        got += r;
      }
      const std::string err = got < static_cast<zip_int64_t>(st.size) ? zip_file_strerror(f) : "";
      zip_fclose(f);
      if (got < static_cast<zip_int64_t>(st.size))
        THROW_USER_ERROR(path.string(), ": truncated or corrupt member ", name, " (", err, ")");
      const std::string key = name.size() > 4 && name.substr(name.size() - 4) == ".npy"
                                  ? name.substr(0, name.size() - 4)
                                  : name;
      out[key] = ParseNpy(data, path.string() + ":" + name);
    }
  } catch (...) {
    zip_discard(z);
    throw;
  }
  zip_discard(z);
  return out;
}

void WriteNpz(const fs::path& path, const std::map<std::string, NpyArray>& arrays,
              bool compress) {
  WriteFileAtomically(path, [&](const fs::path& tmp) {
    int code = 0;
    zip_t* z = zip_open(tmp.c_str(), ZIP_CREATE | ZIP_TRUNCATE, &code);
    if (!z) THROW_USER_ERROR("cannot create ", tmp.string(), ": ", ZipErrorString(code));
    // libzip reads the buffers at zip_close, so they must outlive it.
    std::vector<std::string> buffers;
    buffers.reserve(arrays.size());
    for (const auto& [key, arr] : arrays) {
      buffers.push_back(SerializeNpy(arr));
      zip_source_t* src = zip_source_buffer(z, buffers.back().data(), buffers.back().size(), 0);
      const zip_int64_t idx =
          src ? zip_file_add(z, (key + ".npy").c_str(), src, ZIP_FL_OVERWRITE) : -1;
      if (idx < 0) {
        if (src) zip_source_free(src);
        const std::string err = zip_strerror(z);
        zip_discard(z);
        THROW_USER_ERROR("cannot add ", key, " to ", path.string(), ": ", err);
      }
      zip_set_file_compression(z, idx, compress ? ZIP_CM_DEFLATE : ZIP_CM_STORE, 0);
    }
    if (zip_close(z) != 0) {
      const std::string err = zip_strerror(z);
      zip_discard(z);
      THROW_USER_ERROR("cannot write ", path.string(), ": ", err);
    }
  });
}

const NpyArray& NpzGet(const std::map<std::string, NpyArray>& npz, const std::string& key,
                       const fs::path& file) {
  auto it = npz.find(key);
  if (it == npz.end()) {
    std::string keys;
    for (const auto& kv : npz) keys += (keys.empty() ? "" : ", ") + kv.first;
    THROW_USER_ERROR(file.string(), ": missing array '", key, "' (has: ", keys, ")");
  }
  return it->second;
}

}  // namespace traqpoint
