// Mean and standard deviation over training seeds (see seeds.h).
#include "traqpoint/eval/seeds.h"

#include <cmath>
#include <cstdio>
#include <set>

#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"

namespace traqpoint {
namespace fs = std::filesystem;

std::string SeedGroupName(const std::string& method) {
  const size_t pos = method.rfind("_s");
  if (pos == std::string::npos || pos + 2 == method.size()) return method;
  for (size_t i = pos + 2; i < method.size(); ++i) {
    if (method[i] < '0' || method[i] > '9') return method;
  }
  return method.substr(0, pos);
}

Json AggregateSeeds(const std::vector<Json>& summaries) {
  // method -> metric -> value, methods in first-seen order.
  std::vector<std::string> methods;
  std::map<std::string, std::map<std::string, double>> values;
  std::map<std::string, std::string> labels;
  for (const Json& s : summaries) {
    THROW_CHECK(s.is_object(), "a summary must be an object {method: {metric: value}}");
    for (auto it = s.begin(); it != s.end(); ++it) {
      if (!it.value().is_object()) continue;
      if (!values.count(it.key())) methods.push_back(it.key());
      auto& row = values[it.key()];
      for (auto m = it.value().begin(); m != it.value().end(); ++m) {
        if (m.value().is_number()) row[m.key()] = m.value().get<double>();
        if (m.key() == "label" && m.value().is_string()) labels[it.key()] = m.value();
      }
    }
  }
  Json out = Json::object();
  std::vector<std::string> groups;
  std::map<std::string, std::vector<std::string>> members;
  for (const auto& m : methods) {
    const std::string g = SeedGroupName(m);
    if (!members.count(g)) groups.push_back(g);
    members[g].push_back(m);
  }
  for (const auto& g : groups) {
    Json row = {{"n", members[g].size()}, {"members", members[g]}};
    if (labels.count(members[g].front())) row["label"] = labels[members[g].front()];
    std::set<std::string> metrics;
    for (const auto& m : members[g])
      for (const auto& [k, v] : values[m]) metrics.insert(k);
    for (const auto& k : metrics) {
      std::vector<double> xs;
      for (const auto& m : members[g]) {
        const auto it = values[m].find(k);
        if (it != values[m].end() && std::isfinite(it->second)) xs.push_back(it->second);
      }
      if (xs.empty()) continue;
      double mean = 0;
      for (double x : xs) mean += x;
      mean /= xs.size();
      double var = 0;
      for (double x : xs) var += (x - mean) * (x - mean);
      const double sd = xs.size() > 1 ? std::sqrt(var / (xs.size() - 1)) : 0.0;
      row[k] = {{"mean", mean}, {"std", sd}, {"values", xs}};
    }
    out[g] = row;
  }
  return out;
}

std::string SeedTable(const Json& agg, const std::vector<std::string>& metrics) {
  std::string s = "| method | seeds |";
  for (const auto& k : metrics) s += " " + k + " |";
  s += "\n|---|---:|";
  for (size_t i = 0; i < metrics.size(); ++i) s += "---:|";
  s += "\n";
  for (auto it = agg.begin(); it != agg.end(); ++it) {
    s += "| " + it.key() + " | " + std::to_string(it.value().value("n", 0)) + " |";
    for (const auto& k : metrics) {
      if (!it.value().contains(k)) {
        s += " - |";
        continue;
      }
      const Json& v = it.value()[k];
      const int digits = k.rfind("auc", 0) == 0 ? 1 : 2;
      char buf[64];
      if (it.value().value("n", 0) > 1) {
        std::snprintf(buf, sizeof(buf), " %.*f ± %.*f |", digits, v["mean"].get<double>(),
                      digits, v["std"].get<double>());
      } else {
        std::snprintf(buf, sizeof(buf), " %.*f |", digits, v["mean"].get<double>());
      }
      s += buf;
    }
    s += "\n";
  }
  return s;
}

double PooledStd(const Json& agg, const std::string& a, const std::string& b,
                 const std::string& metric) {
  for (const auto& g : {a, b}) {
    if (!agg.contains(g) || !agg[g].contains(metric))
      THROW_USER_ERROR("no metric '", metric, "' for '", g, "' in the seed summary");
  }
  const double n1 = agg[a][metric]["values"].size(), n2 = agg[b][metric]["values"].size();
  if (n1 + n2 <= 2) return 0.0;
  const double s1 = agg[a][metric]["std"].get<double>(), s2 = agg[b][metric]["std"].get<double>();
  return std::sqrt(((n1 - 1) * s1 * s1 + (n2 - 1) * s2 * s2) / (n1 + n2 - 2));
}

SeedComparison CompareSeeds(const Json& agg, const std::string& a, const std::string& b,
                            const std::string& metric) {
  SeedComparison c;
  c.a = a;
  c.b = b;
  c.metric = metric;
  c.pooled_std = PooledStd(agg, a, b, metric);  // checks that both groups have the metric
  c.n_a = int(agg[a][metric]["values"].size());
  c.n_b = int(agg[b][metric]["values"].size());
  c.mean_a = agg[a][metric]["mean"].get<double>();
  c.mean_b = agg[b][metric]["mean"].get<double>();
  c.difference = c.mean_a - c.mean_b;
  const double nan = std::nan("");
  c.in_pooled_std = c.pooled_std > 0 ? c.difference / c.pooled_std : nan;
  c.ratio = c.mean_b != 0 ? c.mean_a / c.mean_b : nan;
  return c;
}

std::string ComparisonTable(const std::vector<SeedComparison>& cs) {
  std::string s =
      "| a − b | metric | a (seeds) | b (seeds) | a − b | pooled std | (a − b) / pooled std | a / b |\n"
      "|---|---|---:|---:|---:|---:|---:|---:|\n";
  const auto number = [](double x, int digits, const char* suffix = "") {
    if (!std::isfinite(x)) return std::string("-");
    char buf[64];
    std::snprintf(buf, sizeof(buf), "%.*f%s", digits, x, suffix);
    return std::string(buf);
  };
  for (const auto& c : cs) {
    const int digits = c.metric.rfind("auc", 0) == 0 ? 1 : 2;
    char diff[64];
    std::snprintf(diff, sizeof(diff), "%+.*f", digits, c.difference);
    s += "| " + c.a + " − " + c.b + " | " + c.metric + " | " + number(c.mean_a, digits) + " (" +
         std::to_string(c.n_a) + ") | " + number(c.mean_b, digits) + " (" +
         std::to_string(c.n_b) + ") | " + diff + " | " + number(c.pooled_std, digits) + " | " +
         number(c.in_pooled_std, 2) + " | " + number(c.ratio, 3, "x") + " |\n";
  }
  return s;
}

Json ComparisonsJson(const std::vector<SeedComparison>& cs) {
  Json out = Json::array();
  const auto finite = [](double x) { return std::isfinite(x) ? Json(x) : Json(nullptr); };
  for (const auto& c : cs) {
    out.push_back({{"a", c.a}, {"b", c.b}, {"metric", c.metric}, {"n_a", c.n_a},
                   {"n_b", c.n_b}, {"mean_a", c.mean_a}, {"mean_b", c.mean_b},
                   {"difference", c.difference}, {"pooled_std", c.pooled_std},
                   {"difference_in_pooled_std", finite(c.in_pooled_std)},
                   {"ratio", finite(c.ratio)}});
  }
  return out;
}

namespace {
// "A:B" -> {A, B}, both non-empty.
std::pair<std::string, std::string> SplitPair(const std::string& spec) {
  const size_t colon = spec.find(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 == spec.size() ||
      spec.find(':', colon + 1) != std::string::npos)
    THROW_USER_ERROR("--compare '", spec, "': expected two group names as A:B (e.g. full:no_rl)");
  return {spec.substr(0, colon), spec.substr(colon + 1)};
}
}  // namespace

bool SeedsOptions::Check() const {
  if (summaries.empty()) THROW_USER_ERROR("give at least one summary.json");
  if (out.empty()) THROW_USER_ERROR("--out is required");
  for (const auto& spec : compare) SplitPair(spec);
  return true;
}

Json RunSeeds(const SeedsOptions& o) {
  o.Check();
  std::vector<Json> summaries;
  std::string sources;
  for (auto p : o.summaries) {
    if (fs::is_directory(p)) p /= "summary.json";
    if (!fs::exists(p)) THROW_USER_ERROR("no summary file '", p.string(), "'");
    summaries.push_back(ReadJsonFile(p));
    sources += "- " + fs::absolute(p).string() + "\n";
  }
  const Json agg = AggregateSeeds(summaries);
  std::vector<std::string> metrics = o.metrics;
  if (metrics.empty()) {
    std::set<std::string> all;
    for (auto it = agg.begin(); it != agg.end(); ++it)
      for (auto m = it.value().begin(); m != it.value().end(); ++m)
        if (m.value().is_object()) all.insert(m.key());
    metrics.assign(all.begin(), all.end());
  }
  std::vector<SeedComparison> comparisons;
  for (const auto& spec : o.compare) {
    const auto [a, b] = SplitPair(spec);
    for (const auto& g : {a, b}) {
      if (!agg.contains(g))
        THROW_USER_ERROR("--compare '", spec, "': no group '", g, "' in the summaries (groups: ",
                         [&] {
                           std::string names;
                           for (auto it = agg.begin(); it != agg.end(); ++it)
                             names += (names.empty() ? "" : ", ") + it.key();
                           return names;
                         }(),
                         ")");
    }
    for (const auto& m : metrics)
      if (agg[a].contains(m) && agg[b].contains(m)) comparisons.push_back(CompareSeeds(agg, a, b, m));
  }
  std::string md = "## Mean ± standard deviation over seeds\n\n" + SeedTable(agg, metrics);
  if (!o.compare.empty())
    md += "\n## Comparisons\n\n" + ComparisonTable(comparisons);
  fs::create_directories(o.out);
  WriteJsonFile(o.out / "summary.json", agg);
  if (!o.compare.empty()) {
    WriteJsonFile(o.out / "comparisons.json", ComparisonsJson(comparisons));
  } else {
    // An earlier run's comparisons would no longer match this summary.
    std::filesystem::remove(o.out / "comparisons.json");
  }
  WriteTextAtomically(o.out / "summary.md", md + "\nFrom:\n" + sources);
  return agg;
}

}  // namespace traqpoint
