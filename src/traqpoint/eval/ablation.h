// `traqpoint eval ablation`: the paper's Table 6 at small scale. Every stage-2 run folder
// (train-policy output: config.json + model.tqp) is one variant; all variants and the
// baselines are evaluated in one run on held-out generated scenes:
//  - tracking: AKTL (and ATE/MTE of the monocular VO) on each scene as a sequence, averaged
//    over the scenes (eval vo, layout frames);
//  - relative pose: AUC@5/10/20 on pairs of the same scenes (eval pose, layout scenes).
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "traqpoint/util/json.h"

namespace traqpoint {

struct AblationOptions {
  std::vector<std::filesystem::path> runs;         // train-policy run folders
  std::vector<std::string> baselines{"sift", "orb"};
  std::filesystem::path scenes;                    // held-out make-scenes root
  std::filesystem::path out;
  int max_keypoints = 4096;
  // TraqPoint detection threshold. 0 = top-k only, so every method has the same keypoint
  // budget (a policy's logits are shift-invariant under the softmax, so absolute scores
  // differ between variants).
  float score_threshold = 0.0f;
  int nms_radius = 2;        // TraqPoint's NMS window radius (ExtractorOptions::nms_radius)
  int max_frames = 0;        // per scene sequence (0 = all)
  int pairs_per_scene = 25;  // pose pairs per scene
  bool Check() const;
};

// The variant a run folder trained, read from its config.json: a short label such as
// "5 frames, track (rank+dist), N 256" and the fields it came from.
struct AblationVariant {
  std::string name;   // the run folder's name
  std::filesystem::path model;
  std::string label;
  Json fields;        // seq_len, reward, rank_reward, dist_reward, supervised_only, ...
};
AblationVariant ReadAblationVariant(const std::filesystem::path& run);

// Runs everything; writes out/{config.json, summary.json, summary.md, vo/<scene>/...,
// pose/...} and returns the summary: {name: {label, aktl, ate, mte, auc@5, auc@10, auc@20,
// num_matches}} with the variants first (in the order given) and then the baselines.
Json RunAblation(const AblationOptions& options);

// The Markdown table of a summary (rows in `order`).
std::string AblationTable(const Json& summary, const std::vector<std::string>& order);

}  // namespace traqpoint
