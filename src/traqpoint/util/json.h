// JSON helpers: nlohmann::json plus file I/O with errors that name the file.
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>

namespace traqpoint {

using Json = nlohmann::json;

Json ReadJsonFile(const std::filesystem::path& path);
void WriteJsonFile(const std::filesystem::path& path, const Json& j);  // atomic, indented

// Appends one compact JSON line to a JSONL file (metrics logs).
void AppendJsonLine(const std::filesystem::path& path, const Json& j);

}  // namespace traqpoint
