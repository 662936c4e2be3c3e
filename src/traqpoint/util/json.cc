// JSON file I/O.
#include "traqpoint/util/json.h"

#include <cmath>

#include <fstream>

#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"

namespace traqpoint {

Json ReadJsonFile(const std::filesystem::path& path) {
  const std::string text = ReadFile(path);
  try {
    return Json::parse(text);
  } catch (const std::exception& e) {
    THROW_USER_ERROR("invalid JSON in ", path.string(), ": ", e.what());
  }
}

void WriteJsonFile(const std::filesystem::path& path, const Json& j) {
  WriteTextAtomically(path, j.dump(2) + "\n");
}

void AppendJsonLine(const std::filesystem::path& path, const Json& j) {
  std::ofstream out(path, std::ios::app);
  if (!out) THROW_USER_ERROR("cannot append to ", path.string());
  out << j.dump() << "\n";
}

int64_t JsonInteger(const Json& v, int64_t lo, int64_t hi, const std::string& what) {
  double d = 0;
  if (v.is_number_integer()) {
    if (v.is_number_unsigned() && v.get<uint64_t>() > uint64_t(INT64_MAX))
      THROW_USER_ERROR(what, ": ", v.dump(), " is out of range [", lo, ", ", hi, "]");
    const int64_t i = v.get<int64_t>();
    if (i < lo || i > hi)
      THROW_USER_ERROR(what, ": ", i, " is out of range [", lo, ", ", hi, "]");
    return i;
  }
  if (!v.is_number()) THROW_USER_ERROR(what, ": expected an integer, got ", v.type_name());
  d = v.get<double>();
  if (!(d >= double(lo) && d <= double(hi)) || d != std::floor(d))
    THROW_USER_ERROR(what, ": expected an integer in [", lo, ", ", hi, "], got ", v.dump());
  return static_cast<int64_t>(d);
}

std::vector<int> JsonIntegers(const Json& v, int64_t lo, int64_t hi, const std::string& what) {
  if (!v.is_array()) THROW_USER_ERROR(what, ": expected a list of integers");
  std::vector<int> out;
  for (const auto& x : v) out.push_back(static_cast<int>(JsonInteger(x, lo, hi, what)));
  return out;
}

}  // namespace traqpoint
