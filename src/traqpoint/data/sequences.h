// Training index construction: star-shaped frame sequences (stage 2) and overlapping pairs
// (stage 1) from any supported dataset, stored as a self-contained JSON index file.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "traqpoint/data/frames.h"
#include "traqpoint/util/json.h"

namespace traqpoint {

// Where the frames come from. All types become FrameList scenes.
struct DatasetOptions {
  // "scenes" (ROOT/**/frames.json), "megadepth", "scannet", "kitti", "tum", "colmap".
  std::string type = "scenes";
  std::filesystem::path root;
  // megadepth: folder of scene_info .npz files (default ROOT/scene_info); image and depth
  // paths inside are relative to ROOT.
  std::filesystem::path scene_info_dir;
  // colmap: sparse text model, images and optional depth maps (defaults ROOT/sparse or
  // ROOT/sparse/0, ROOT/images, ROOT/stereo/depth_maps).
  std::filesystem::path colmap_model, colmap_images, colmap_depth;
  // kitti: sequences to read (default: every ROOT/sequences/XX with ROOT/poses/XX.txt).
  std::vector<std::string> kitti_sequences;
  bool Check() const;
};

// Reads every scene of the dataset. Throws naming the root/file on errors.
std::vector<FrameList> LoadDatasetScenes(const DatasetOptions& options);

struct SequenceOptions {
  int seq_len = 5;             // frames per sequence: reference + seq_len-1 targets
  double min_overlap = 0.1;    // target-reference overlap range (DESIGN.md §4)
  double max_overlap = 0.7;
  int sequences_per_reference = 1;  // distinct random target sets per reference
  // Curriculum bins by the mean target overlap: low [min, 0.3), medium [0.3, 0.5),
  // high [0.5, max].
  double medium_from = 0.3, high_from = 0.5;
  // Stage-1 pairs: overlap range, and at most this many per scene (random, seeded; 0 = all).
  double pair_min_overlap = 0.1, pair_max_overlap = 0.7;
  int max_pairs_per_scene = 0;
  // Overlap estimation from depth: depth maps are downsampled (nearest) to this width, and
  // sampled every grid_step pixels.
  int overlap_width = 160;
  int grid_step = 4;
  // Datasets without depth (KITTI): sequences of consecutive frames spaced by this gap.
  int frame_gap = 1;
  uint64_t seed = 0;
  bool Check() const;
  Json ToJson() const;
};

struct SequenceEntry {
  int scene = 0;
  std::vector<int> frames;        // frame indices in the scene; frames[0] is the reference
  std::vector<double> overlaps;   // overlap of each target with the reference (-1: unknown)
  std::string bin;                // "low" | "medium" | "high" | "unknown"
};

struct PairEntry {
  int scene = 0;
  int frame0 = 0, frame1 = 0;
  double overlap = -1;
};

struct TrainingIndex {
  std::string dataset_type;
  std::filesystem::path root;
  Json options;                    // SequenceOptions::ToJson() it was built with
  std::vector<FrameList> scenes;   // frames embedded: the index is self-contained
  std::vector<SequenceEntry> sequences;
  std::vector<PairEntry> pairs;

  // Indices of the sequences in `bin` (all when bin is empty).
  std::vector<int> SequencesInBin(const std::string& bin) const;
};

// Symmetric overlap between all frame pairs of a scene: matrix[i][j], -1 when unknown
// (no depth). Uses OpenCV's thread pool.
std::vector<std::vector<double>> SceneOverlaps(const FrameList& scene,
                                               const SequenceOptions& options);

// Builds sequences and pairs from scenes with their overlap matrices.
TrainingIndex BuildTrainingIndex(const std::vector<FrameList>& scenes,
                                 const std::vector<std::vector<std::vector<double>>>& overlaps,
                                 const SequenceOptions& options);

// Loads the dataset, computes overlaps (with a progress bar) and builds the index.
// MegaDepth overlaps come from its pair_infos instead of depth.
TrainingIndex BuildTrainingIndex(const DatasetOptions& dataset, const SequenceOptions& options);

// Reuses `index_file` when it exists and was built from the same dataset and options;
// otherwise builds it and writes it (atomically). `*reused` reports which happened.
TrainingIndex LoadOrBuildTrainingIndex(const std::filesystem::path& index_file,
                                       const DatasetOptions& dataset,
                                       const SequenceOptions& options, bool force = false,
                                       bool* reused = nullptr);

void WriteTrainingIndex(const std::filesystem::path& path, const TrainingIndex& index);
TrainingIndex ReadTrainingIndex(const std::filesystem::path& path);

}  // namespace traqpoint
