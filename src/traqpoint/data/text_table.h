// Reading whitespace-separated numeric text files (pose lists, calibration, pair lists) with
// errors that name the file and line.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace traqpoint {

// One non-empty, non-comment ('#') line split into tokens, with its 1-based line number.
struct TextRow {
  int line = 0;
  std::vector<std::string> tokens;
};

// All data rows of a text file. Throws naming the file when it is missing.
std::vector<TextRow> ReadTextRows(const std::filesystem::path& path);

// Rows of exactly `cols` numbers. Throws "<file>:<line>: expected <cols> numbers, got <n>"
// (or "... not a number '<tok>'").
std::vector<std::vector<double>> ReadNumberRows(const std::filesystem::path& path, int cols);

// Parses a token as a double; throws "<file>:<line>: not a number '<tok>'".
double ParseNumber(const std::string& tok, const std::filesystem::path& path, int line);

}  // namespace traqpoint
