// Run folders keyed by config, cached predictions, summary.json and Markdown tables.
#include "traqpoint/eval/benchmark.h"

#include <cmath>
#include <cstdio>
#include <sstream>

#include "traqpoint/model/model_file.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"

namespace traqpoint {
namespace fs = std::filesystem;

std::vector<std::string> SplitMethods(const std::string& list) {
  std::vector<std::string> out;
  std::stringstream ss(list);
  std::string item;
  while (std::getline(ss, item, ',')) {
    const auto b = item.find_first_not_of(' '), e = item.find_last_not_of(' ');
    if (b != std::string::npos) out.push_back(item.substr(b, e - b + 1));
  }
  if (out.empty()) THROW_USER_ERROR("--methods: empty list (e.g. --methods sift,orb)");
  return out;
}

namespace {
// Position of the '=' of "NAME=SPEC", or npos (a '=' inside a path does not count).
size_t NameSeparator(const std::string& spec) {
  const size_t eq = spec.find('=');
  return eq != std::string::npos && spec.substr(0, eq).find('/') == std::string::npos
             ? eq
             : std::string::npos;
}
}  // namespace

std::string MethodSpec(const std::string& spec) {
  const size_t eq = NameSeparator(spec);
  return eq == std::string::npos ? spec : spec.substr(eq + 1);
}

std::string MethodName(const std::string& spec_in) {
  const size_t eq = NameSeparator(spec_in);
  // "auto" is named after the model it resolves to (the shipped traqpoint-s).
  const std::string spec = eq == std::string::npos ? ResolveAutoModel(spec_in) : spec_in;
  if (eq != std::string::npos) {
    if (eq == 0) THROW_USER_ERROR("method '", spec, "': empty name before '='");
    return spec.substr(0, eq);
  }
  if (spec.find('/') != std::string::npos || fs::exists(spec)) {
    const fs::path p(spec);
    if (p.stem() == "model" && p.has_parent_path() && !p.parent_path().filename().empty())
      return p.parent_path().filename().string();
    return p.stem().string();
  }
  return spec;
}

Method CreateMethod(const std::string& spec, ExtractorOptions extractor_options,
                    const std::string& matcher_method) {
  Method m;
  m.name = MethodName(spec);
  extractor_options.model = MethodSpec(spec);
  m.extractor = CreateExtractor(extractor_options);
  m.matcher.method = matcher_method.empty() ? m.extractor->default_matcher() : matcher_method;
  m.matcher.Check();
  return m;
}

namespace {

// Path of the first difference between two JSON values ("" when equal).
std::string FirstDifference(const Json& a, const Json& b, const std::string& at) {
  if (a.is_object() && b.is_object()) {
    for (auto it = a.begin(); it != a.end(); ++it) {
      if (!b.contains(it.key())) return at + "/" + it.key();
      const std::string d = FirstDifference(it.value(), b.at(it.key()), at + "/" + it.key());
      if (!d.empty()) return d;
    }
    for (auto it = b.begin(); it != b.end(); ++it)
      if (!a.contains(it.key())) return at + "/" + it.key();
    return "";
  }
  return a == b ? "" : (at.empty() ? "/" : at);
}

Json Sanitise(double v) { return std::isfinite(v) ? Json(v) : Json(nullptr); }

}  // namespace

void PrepareRunDir(const fs::path& out, const Json& config) {
  fs::create_directories(out);
  const fs::path cfg = out / "config.json";
  if (fs::exists(cfg)) {
    const Json old = ReadJsonFile(cfg);
    const std::string diff = FirstDifference(old, config, "");
    if (!diff.empty())
      THROW_USER_ERROR("--out ", out.string(), " holds results of another configuration (",
                       cfg.string(), " differs at ", diff,
                       "); use a new --out folder or delete the old one");
    return;
  }
  WriteJsonFile(cfg, config);
}

bool LoadCachedResults(const fs::path& out, const std::string& method, const Json& config,
                       Json* items) {
  const fs::path p = out / method / "results.json";
  if (!fs::exists(p)) return false;
  const Json j = ReadJsonFile(p);
  if (!j.contains("config") || j["config"] != config || !j.contains("items")) return false;
  *items = j["items"];
  return true;
}

void SaveCachedResults(const fs::path& out, const std::string& method, const Json& config,
                       const Json& items) {
  WriteJsonFile(out / method / "results.json", Json{{"config", config}, {"items", items}});
}

std::string FormatMetric(const Json& v) {
  if (!v.is_number()) return "-";
  const double d = v.get<double>();
  if (!std::isfinite(d)) return "-";
  char buf[32];
  if (v.is_number_integer() || (std::abs(d) >= 100 && d == std::floor(d)))
    std::snprintf(buf, sizeof(buf), "%.0f", d);
  else
    std::snprintf(buf, sizeof(buf), "%.2f", d);
  return buf;
}

std::string MarkdownTable(const Json& summary, const std::vector<std::string>& keys) {
  std::ostringstream os;
  os << "| method |";
  for (const auto& k : keys) os << " " << k << " |";
  os << "\n|---|";
  for (size_t i = 0; i < keys.size(); ++i) os << "---:|";
  os << "\n";
  for (auto it = summary.begin(); it != summary.end(); ++it) {
    os << "| " << it.key() << " |";
    for (const auto& k : keys)
      os << " " << (it.value().contains(k) ? FormatMetric(it.value()[k]) : "-") << " |";
    os << "\n";
  }
  return os.str();
}

Json WriteSummary(const fs::path& out, const std::string& title,
                  const std::map<std::string, MetricRow>& rows,
                  const std::vector<std::string>& keys) {
  const fs::path sp = out / "summary.json";
  Json summary = fs::exists(sp) ? ReadJsonFile(sp) : Json::object();
  for (const auto& [method, row] : rows) {
    Json r = Json::object();
    for (const auto& [k, v] : row) r[k] = Sanitise(v);
    summary[method] = r;
  }
  WriteJsonFile(sp, summary);
  WriteTextAtomically(out / "summary.md", "## " + title + "\n\n" + MarkdownTable(summary, keys));
  return summary;
}

MatchedPoints GatherMatches(const Features& f0, const Features& f1, const Matches& m) {
  MatchedPoints mp;
  for (size_t i = 0; i < m.matches0.size(); ++i) {
    const int j = m.matches0[i];
    if (j < 0) continue;
    mp.pts0.emplace_back(f0.keypoints.at<float>(int(i), 0), f0.keypoints.at<float>(int(i), 1));
    mp.pts1.emplace_back(f1.keypoints.at<float>(j, 0), f1.keypoints.at<float>(j, 1));
  }
  return mp;
}

Matches MatchAndRefine(Method& method, const Features& f0, Features& f1, const cv::Mat& image0,
                       const cv::Mat& image1, const RefineOptions& refine) {
  const Matches m = MatchDescriptors(f0.descriptors, f1.descriptors, method.matcher);
  if ((refine.radius > 0 && method.extractor->dense()) || refine.flow_window > 0)
    f1.keypoints = RefineMatches(*method.extractor, image0, image1, f0, f1, m, refine);
  return m;
}

void AddFlowConfig(const RefineOptions& refine, Json* config) {
  if (refine.flow_window <= 0) return;
  (*config)["flow_window"] = refine.flow_window;
  (*config)["flow_levels"] = refine.flow_levels;
  (*config)["flow_max_shift"] = refine.flow_max_shift;
  if (refine.flow_fb_max > 0) (*config)["flow_fb_max"] = refine.flow_fb_max;
  if (refine.flow_normalize) (*config)["flow_normalize"] = true;
}

void AddRefineConfig(const RefineOptions& refine, Json* config) {
  refine.Check();
  if (refine.subpixel != "softargmax") (*config)["subpixel"] = refine.subpixel;
  if (refine.nms_radius != RefineOptions().nms_radius) (*config)["nms_radius"] = refine.nms_radius;
  AddFlowConfig(refine, config);
  if (refine.radius <= 0) return;
  (*config)["refine_radius"] = refine.radius;
  (*config)["refine_step"] = refine.step;
}

}  // namespace traqpoint
