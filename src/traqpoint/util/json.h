// JSON helpers: nlohmann::json plus file I/O with errors that name the file.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>
#include <nlohmann/json.hpp>

namespace traqpoint {

using Json = nlohmann::json;

Json ReadJsonFile(const std::filesystem::path& path);
void WriteJsonFile(const std::filesystem::path& path, const Json& j);  // atomic, indented

// An integer in [lo, hi] from a JSON number: throws a user error naming `what` for another
// type, a fraction or a value out of range (nlohmann's get<int>() of a too large number is
// undefined behaviour).
int64_t JsonInteger(const Json& v, int64_t lo, int64_t hi, const std::string& what);
// The same for a list of integers.
std::vector<int> JsonIntegers(const Json& v, int64_t lo, int64_t hi, const std::string& what);

// Appends one compact JSON line to a JSONL file (metrics logs).
void AppendJsonLine(const std::filesystem::path& path, const Json& j);

}  // namespace traqpoint
