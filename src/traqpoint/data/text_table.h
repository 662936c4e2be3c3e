// Reading whitespace-separated numeric text files (pose lists, calibration, pair lists) with
// errors that name the file and line.
#pragma once

#include <cstdint>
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

// An integer in [lo, hi]: throws naming the file and line for a non-number, a fraction or a
// value out of range (a plain cast of an out-of-range double is undefined behaviour).
int64_t ParseInteger(const std::string& tok, const std::filesystem::path& path, int line,
                     int64_t lo, int64_t hi);
// The same check for a value already parsed.
int64_t CheckedInteger(double v, const std::filesystem::path& path, int line, int64_t lo,
                       int64_t hi, const char* what);

}  // namespace traqpoint
