// JSON file I/O.
#include "traqpoint/util/json.h"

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

}  // namespace traqpoint
