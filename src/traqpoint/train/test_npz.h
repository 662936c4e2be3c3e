// Test helper: loads the members of an uncompressed-or-deflated .npz as torch tensors (libzip),
// and locates the shared parity fixtures. Test-only; not part of the library API.
#pragma once

#include <torch/torch.h>
#include <zip.h>

#include <cstdlib>
#include <filesystem>
#include <map>
#include <stdexcept>
#include <string>

namespace traqpoint::testing {

// $TRAQPOINT_SHARED/parity, else TRAQPOINT_SOURCE_DIR/../shared/parity; empty if absent.
inline std::filesystem::path ParityDir() {
  if (const char* s = std::getenv("TRAQPOINT_SHARED")) {
    const auto p = std::filesystem::path(s) / "parity";
    if (std::filesystem::exists(p)) return p;
  }
#ifdef TRAQPOINT_SOURCE_DIR
  const auto p = std::filesystem::path(TRAQPOINT_SOURCE_DIR) / ".." / "shared" / "parity";
  if (std::filesystem::exists(p)) return p;
#endif
  return {};
}

inline torch::Tensor ParseNpyTensor(const std::string& data, const std::string& name) {
  if (data.size() < 10 || data.compare(1, 5, "NUMPY") != 0)
    throw std::runtime_error("not an npy member: " + name);
  const int major = static_cast<unsigned char>(data[6]);
  size_t hlen, off;
  if (major == 1) {
    hlen = static_cast<unsigned char>(data[8]) | (static_cast<unsigned char>(data[9]) << 8);
    off = 10;
  } else {
    hlen = 0;
    for (int i = 0; i < 4; ++i) hlen |= static_cast<size_t>(static_cast<unsigned char>(data[8 + i])) << (8 * i);
    off = 12;
  }
  const std::string header = data.substr(off, hlen);
  auto field = [&](const std::string& key) {
    const auto k = header.find("'" + key + "'");
    if (k == std::string::npos) throw std::runtime_error("npy header lacks " + key);
    return header.substr(header.find(':', k) + 1);
  };
  std::string descr = field("descr");
  descr = descr.substr(descr.find('\'') + 1);
  descr = descr.substr(0, descr.find('\''));
  std::string shape_s = field("shape");
  shape_s = shape_s.substr(shape_s.find('(') + 1, shape_s.find(')') - shape_s.find('(') - 1);
  std::vector<int64_t> shape;
  size_t pos = 0;
  while (pos < shape_s.size()) {
    const auto comma = shape_s.find(',', pos);
    const auto tok = shape_s.substr(pos, comma == std::string::npos ? std::string::npos : comma - pos);
    if (tok.find_first_of("0123456789") != std::string::npos) shape.push_back(std::stoll(tok));
    if (comma == std::string::npos) break;
    pos = comma + 1;
  }
  torch::ScalarType st;
  if (descr == "<f4") st = torch::kFloat;
  else if (descr == "<f8") st = torch::kDouble;
  else if (descr == "<i8") st = torch::kLong;
  else if (descr == "<i4") st = torch::kInt;
  else if (descr == "|u1") st = torch::kUInt8;
  else if (descr == "|b1") st = torch::kBool;
  else throw std::runtime_error("unsupported dtype " + descr + " in " + name);
  auto t = torch::empty(shape, st);
  const size_t nbytes = t.numel() * t.element_size();
  if (data.size() < off + hlen + nbytes) throw std::runtime_error("truncated npy " + name);
  std::memcpy(t.data_ptr(), data.data() + off + hlen, nbytes);
  return t;
}

inline std::map<std::string, torch::Tensor> LoadNpz(const std::filesystem::path& path) {
  int err = 0;
  zip_t* z = zip_open(path.c_str(), ZIP_RDONLY, &err);
  if (!z) throw std::runtime_error("cannot open " + path.string());
  std::map<std::string, torch::Tensor> out;
  const auto n = zip_get_num_entries(z, 0);
  for (zip_int64_t i = 0; i < n; ++i) {
    zip_stat_t st;
    zip_stat_index(z, i, 0, &st);
    std::string name = st.name;
    std::string data(st.size, '\0');
    zip_file_t* f = zip_fopen_index(z, i, 0);
    zip_fread(f, data.data(), st.size);
    zip_fclose(f);
    if (name.size() > 4 && name.substr(name.size() - 4) == ".npy")
      name = name.substr(0, name.size() - 4);
    out[name] = ParseNpyTensor(data, name);
  }
  zip_close(z);
  return out;
}

}  // namespace traqpoint::testing
