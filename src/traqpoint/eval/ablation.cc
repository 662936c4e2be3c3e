// The ablation table (see ablation.h).
#include "traqpoint/eval/ablation.h"

#include <cmath>
#include <cstdio>
#include <map>
#include <sstream>

#include "traqpoint/data/sequences.h"
#include "traqpoint/eval/benchmark.h"
#include "traqpoint/eval/pose_benchmark.h"
#include "traqpoint/eval/vo_benchmark.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"
#include "traqpoint/util/log.h"

namespace traqpoint {
namespace fs = std::filesystem;

namespace {
// A config number as a label writes it: shortest form (1, 0.5, 4).
std::string Short(double x) {
  std::ostringstream o;
  o << x;
  return o.str();
}
}  // namespace

bool AblationOptions::Check() const {
  if (runs.empty()) THROW_USER_ERROR("--runs: give at least one train-policy run folder");
  for (const auto& r : runs) {
    if (!fs::exists(r / "config.json"))
      THROW_USER_ERROR("--runs: ", r.string(), " has no config.json (not a run folder)");
    if (!fs::exists(r / "model.tqp"))
      THROW_USER_ERROR("--runs: ", r.string(),
                       " has no model.tqp (the run has not finished; resume it with "
                       "train-policy ... --resume)");
  }
  if (scenes.empty() || !fs::is_directory(scenes))
    THROW_USER_ERROR("--scenes must be a make-scenes folder: '", scenes.string(), "'");
  if (out.empty()) THROW_USER_ERROR("--out is required");
  if (max_keypoints <= 0) THROW_USER_ERROR("--max-keypoints must be > 0");
  if (max_frames < 0 || max_frames == 1) THROW_USER_ERROR("--max-frames must be 0 or >= 2");
  if (pairs_per_scene <= 0) THROW_USER_ERROR("--pairs-per-scene must be > 0");
  return true;
}

AblationVariant ReadAblationVariant(const fs::path& run) {
  const Json c = ReadJsonFile(run / "config.json");
  AblationVariant v;
  v.name = run.filename().empty() ? run.parent_path().filename().string()
                                  : run.filename().string();
  v.model = run / "model.tqp";
  auto get = [&](const char* key, const Json& fallback) {
    return c.contains(key) ? c.at(key) : fallback;
  };
  if (!c.contains("seq_len"))
    THROW_USER_ERROR(run.string(), "/config.json: no seq_len (not a train-policy run)");
  for (const char* k : {"seq_len", "num_samples", "reward", "rank_reward", "dist_reward",
                        "supervised_only", "credit", "set_samples", "grid_logp",
                        "warmup_floor", "reward_aggregation", "bn", "pretrain_steps",
                        "rank_patch", "entropy_scale", "redetect_radius", "redetect_topk",
                        "warmup_sigma", "warmup", "warmup_repeat_radius",
                        "warmup_cells_mix"})
    v.fields[k] = get(k, nullptr);
  if (c.contains("common") && c["common"].contains("steps")) v.fields["steps"] = c["common"]["steps"];
  if (get("supervised_only", false).get<bool>()) {
    v.label = "no RL (FAST-supervised)";
  } else {
    std::string parts;
    if (get("reward", "track") == "match") {
      parts = "match reward";
    } else {
      const bool rank = get("rank_reward", true).get<bool>();
      const bool dist = get("dist_reward", true).get<bool>();
      parts = std::string("track (") + (rank && dist ? "rank+dist" : rank ? "rank" : "dist") + ")";
    }
    v.label = std::to_string(get("seq_len", 5).get<int>()) + " frames, " + parts +
              ", N " + std::to_string(get("num_samples", 256).get<int>());
    const Json credit = get("credit", nullptr);
    if (credit.is_string() && credit != "set") v.label += ", credit " + credit.get<std::string>();
    const Json sets = get("set_samples", nullptr);
    if (credit == "set-loo" && sets.is_number())
      v.label += " x" + std::to_string(sets.get<int>());
    const Json logp = get("grid_logp", nullptr);
    if (logp.is_string() && logp != "global") v.label += ", " + logp.get<std::string>() + " grid log p";
    const Json floor = get("warmup_floor", nullptr);
    if (floor.is_number() && floor.get<double>() > 0)
      v.label += ", warm-up floor " + Short(floor.get<double>());
    // The rank patch is recorded in px; the default is 60 px at 480 px scaled with the height.
    const Json patch = get("rank_patch", nullptr);
    if (patch.is_number() && c.contains("common") && c["common"].contains("height")) {
      const long def = std::lround(60.0 * c["common"]["height"].get<double>() / 480.0);
      if (patch.get<long>() != def) v.label += ", rank patch " + std::to_string(patch.get<long>());
    }
    const Json redetect = get("redetect_radius", nullptr);
    if (redetect.is_number() && redetect.get<double>() > 0) {
      v.label += ", re-detect " + Short(redetect.get<double>()) + " px";
      const Json k = get("redetect_topk", nullptr);
      if (k.is_number()) v.label += " top " + std::to_string(k.get<int>());
    }
    const Json agg = get("reward_aggregation", nullptr);
    if (agg.is_string() && agg != "reference") v.label += ", " + agg.get<std::string>() + " R_i";
    const Json ent = get("entropy_scale", nullptr);
    if (ent.is_number() && ent.get<double>() != 1.0)
      v.label += ", entropy x" + Short(ent.get<double>());
  }
  // Shared by the RL variants and the supervised baseline.
  const Json bn = get("bn", nullptr);
  if (bn.is_string() && bn != "sequence") v.label += ", " + bn.get<std::string>() + " BN";
  const Json pre = get("pretrain_steps", nullptr);
  if (pre.is_number() && pre.get<int64_t>() > 0)
    v.label += ", pretrain " + std::to_string(pre.get<int64_t>());
  // A keypoint branch of other widths than --init's (train-policy --detector-dims / -head).
  const Json dims = get("detector_dims", nullptr);
  if (dims.is_array() && !dims.empty()) {
    std::string d;
    for (const auto& x : dims) d += (d.empty() ? "" : "/") + std::to_string(x.get<int>());
    v.label += ", detector " + d;
  }
  const Json head = get("detector_head", nullptr);
  if (head.is_number() && head.get<int>() > 0)
    v.label += ", head " + std::to_string(head.get<int>());
  const Json sigma = get("warmup_sigma", nullptr);
  if (sigma.is_number()) v.label += ", FAST sigma " + Short(sigma.get<double>());
  if (get("warmup", nullptr) == "cells") v.label += ", cell-wise warm-up";
  const Json mix = get("warmup_cells_mix", nullptr);
  if (mix.is_number()) v.label += ", + " + Short(mix.get<double>()) + " x cell-wise warm-up";
  const Json repeat = get("warmup_repeat_radius", nullptr);
  if (repeat.is_number())
    v.label += ", FAST re-detected within " + std::to_string(repeat.get<int>()) + " px";
  return v;
}

namespace {

double Num(const Json& row, const char* key) {
  return row.contains(key) && row.at(key).is_number() ? row.at(key).get<double>() : NAN;
}

}  // namespace

Json RunAblation(const AblationOptions& o) {
  o.Check();
  std::vector<AblationVariant> variants;
  for (const auto& r : o.runs) variants.push_back(ReadAblationVariant(r));
  std::vector<std::string> methods, order;
  Json labels = Json::object();
  for (const auto& v : variants) {
    for (const auto& name : order)
      if (name == v.name)
        THROW_USER_ERROR("--runs: two run folders are called '", v.name, "'; rename one");
    methods.push_back(v.name + "=" + fs::absolute(v.model).string());
    order.push_back(v.name);
    labels[v.name] = v.label;
  }
  for (const auto& b : o.baselines) {
    methods.push_back(b);
    order.push_back(MethodName(b));
    labels[MethodName(b)] = "baseline";
  }
  Json config = {{"benchmark", "ablation"},
                 {"scenes", fs::absolute(o.scenes).string()},
                 {"max_keypoints", o.max_keypoints},
                 {"score_threshold", o.score_threshold},
                 {"max_frames", o.max_frames},
                 {"pairs_per_scene", o.pairs_per_scene},
                 {"methods", methods}};
  Json variant_fields = Json::object();
  for (const auto& v : variants) variant_fields[v.name] = v.fields;
  config["variants"] = variant_fields;
  if (o.nms_radius != AblationOptions().nms_radius) config["nms_radius"] = o.nms_radius;
  PrepareRunDir(o.out, config);

  // Tracking and VO on every held-out scene.
  DatasetOptions data;
  data.type = "scenes";
  data.root = o.scenes;
  const auto scenes = LoadDatasetScenes(data);
  if (scenes.empty()) THROW_USER_ERROR("--scenes ", o.scenes.string(), ": no frames.json found");
  std::map<std::string, std::map<std::string, double>> sums;
  std::map<std::string, int> counts;
  for (const auto& scene : scenes) {
    VoBenchmarkOptions vo;
    vo.layout = "frames";
    vo.frames = scene.root;
    vo.methods = methods;
    vo.max_keypoints = o.max_keypoints;
    vo.score_threshold = o.score_threshold;
    vo.refine.nms_radius = o.nms_radius;
    vo.max_frames = o.max_frames;
    vo.out = o.out / "vo" / scene.root.filename();
    LogInfo("ablation: tracking on " + scene.root.string());
    const Json s = RunVoBenchmark(vo);
    for (const auto& name : order) {
      if (!s.contains(name)) continue;
      for (const char* k : {"aktl", "ate", "mte"}) sums[name][k] += Num(s[name], k);
      counts[name] += 1;
    }
  }
  // Relative pose on pairs of the same scenes.
  PoseBenchmarkOptions pose;
  pose.layout = "scenes";
  pose.images = o.scenes;
  pose.resize = "none";
  pose.pairs_per_scene = o.pairs_per_scene;
  pose.methods = methods;
  pose.max_keypoints = o.max_keypoints;
  pose.score_threshold = o.score_threshold;
  pose.refine.nms_radius = o.nms_radius;
  pose.out = o.out / "pose";
  const Json ps = RunPoseBenchmark(pose);

  Json summary = Json::object();
  for (const auto& name : order) {
    Json row = {{"label", labels[name]}};
    for (const char* k : {"aktl", "ate", "mte"})
      row[k] = counts[name] ? sums[name][k] / counts[name] : NAN;
    for (const char* k : {"auc@5", "auc@10", "auc@20", "num_matches", "repeatability",
                          "localization_error_px", "match_precision"})
      row[k] = ps.contains(name) ? Num(ps[name], k) : NAN;
    for (auto& [k, v] : row.items())
      if (v.is_number_float() && !std::isfinite(v.get<double>())) v = nullptr;
    summary[name] = row;
  }
  WriteJsonFile(o.out / "summary.json", summary);
  WriteTextAtomically(o.out / "summary.md",
                      "## Ablation on " + o.scenes.filename().string() + " (" +
                          std::to_string(scenes.size()) + " scenes)\n\n" +
                          AblationTable(summary, order));
  return summary;
}

std::string AblationTable(const Json& summary, const std::vector<std::string>& order) {
  std::string s =
      "| variant | trained as | AKTL | ATE (m) | MTE (m) | AUC@5 | AUC@10 | AUC@20 | rep@3 (%) | "
      "loc. err. (px) | match prec.@3 (%) |\n"
      "|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& name : order) {
    if (!summary.contains(name)) continue;
    const Json& r = summary[name];
    s += "| " + name + " | " + r.value("label", std::string()) + " |";
    for (const char* k : {"aktl", "ate", "mte", "auc@5", "auc@10", "auc@20", "repeatability",
                          "localization_error_px", "match_precision"}) {
      char buf[32];
      const double v = Num(r, k);
      const std::string key(k);
      const bool one_digit = key.rfind("auc", 0) == 0 || key == "repeatability" ||
                             key == "match_precision";
      if (std::isfinite(v)) {
        std::snprintf(buf, sizeof(buf), " %.*f |", one_digit ? 1 : 2, v);
      } else {
        std::snprintf(buf, sizeof(buf), " - |");
      }
      s += buf;
    }
    s += "\n";
  }
  return s;
}

}  // namespace traqpoint
