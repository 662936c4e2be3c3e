// Whitespace-separated text tables with file:line errors.
#include "traqpoint/data/text_table.h"

#include <cmath>

#include <fstream>
#include <sstream>

#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"

namespace traqpoint {

std::vector<TextRow> ReadTextRows(const std::filesystem::path& path) {
  CheckFileExists(path);
  std::ifstream in(path);
  if (!in) THROW_USER_ERROR("cannot open ", path.string());
  std::vector<TextRow> rows;
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    TextRow row;
    row.line = n;
    std::istringstream is(line);
    std::string tok;
    while (is >> tok) row.tokens.push_back(tok);
    rows.push_back(std::move(row));
  }
  return rows;
}

double ParseNumber(const std::string& tok, const std::filesystem::path& path, int line) {
  try {
    size_t used = 0;
    const double v = std::stod(tok, &used);
    if (used != tok.size()) throw std::invalid_argument(tok);
    return v;
  } catch (...) {
    THROW_USER_ERROR(path.string(), ":", line, ": not a number '", tok, "'");
  }
}

int64_t CheckedInteger(double v, const std::filesystem::path& path, int line, int64_t lo,
                       int64_t hi, const char* what) {
  if (!(v >= double(lo) && v <= double(hi)) || v != std::floor(v))
    THROW_USER_ERROR(path.string(), ":", line, ": ", what, " must be an integer in [", lo, ", ",
                     hi, "], got ", v);
  return static_cast<int64_t>(v);
}

int64_t ParseInteger(const std::string& tok, const std::filesystem::path& path, int line,
                     int64_t lo, int64_t hi) {
  return CheckedInteger(ParseNumber(tok, path, line), path, line, lo, hi,
                        ("'" + tok + "'").c_str());
}

std::vector<std::vector<double>> ReadNumberRows(const std::filesystem::path& path, int cols) {
  std::vector<std::vector<double>> out;
  for (const auto& row : ReadTextRows(path)) {
    if (static_cast<int>(row.tokens.size()) != cols)
      THROW_USER_ERROR(path.string(), ":", row.line, ": expected ", cols, " numbers, got ",
                       row.tokens.size());
    std::vector<double> v;
    v.reserve(cols);
    for (const auto& t : row.tokens) v.push_back(ParseNumber(t, path, row.line));
    out.push_back(std::move(v));
  }
  return out;
}

}  // namespace traqpoint
