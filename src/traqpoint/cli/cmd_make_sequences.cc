// `traqpoint make-sequences`: builds the stage-1 pair / stage-2 sequence index of a dataset.
#include <cstdio>

#include "traqpoint/cli/command.h"
#include "traqpoint/data/sequences.h"

namespace traqpoint::cli {
namespace {

TRAQPOINT_COMMAND(
    "make-sequences", "Build the training index (star-shaped sequences and pairs) of a dataset",
    [](CLI::App& app) {
      auto dataset = std::make_shared<DatasetOptions>();
      auto seq = std::make_shared<SequenceOptions>();
      auto out = std::make_shared<std::string>();
      auto force = std::make_shared<bool>(false);
      std::string root;
      app.add_option("--dataset-type", dataset->type,
                     "scenes | megadepth | scannet | kitti | tum | colmap")
          ->capture_default_str();
      app.add_option("--root", dataset->root, "dataset root folder")->required();
      app.add_option("--out", *out, "index file to write (reused when it exists)")->required();
      app.add_option("--seq-len", seq->seq_len, "frames per sequence (reference + targets)")
          ->capture_default_str();
      app.add_option("--min-overlap", seq->min_overlap, "min target-reference overlap")
          ->capture_default_str();
      app.add_option("--max-overlap", seq->max_overlap, "max target-reference overlap")
          ->capture_default_str();
      app.add_option("--per-reference", seq->sequences_per_reference,
                     "distinct sequences per reference frame")
          ->capture_default_str();
      app.add_option("--pair-min-overlap", seq->pair_min_overlap, "stage-1 pairs: min overlap")
          ->capture_default_str();
      app.add_option("--pair-max-overlap", seq->pair_max_overlap, "stage-1 pairs: max overlap")
          ->capture_default_str();
      app.add_option("--max-pairs-per-scene", seq->max_pairs_per_scene, "0 = all")
          ->capture_default_str();
      app.add_option("--overlap-width", seq->overlap_width,
                     "depth maps are downsampled to this width for overlaps")
          ->capture_default_str();
      app.add_option("--frame-gap", seq->frame_gap,
                     "datasets without depth: gap between consecutive sequence frames")
          ->capture_default_str();
      app.add_option("--seed", seq->seed, "random seed")->capture_default_str();
      app.add_option("--scene-info", dataset->scene_info_dir,
                     "megadepth: folder of scene_info .npz (default ROOT/scene_info)");
      app.add_option("--colmap-model", dataset->colmap_model, "colmap: sparse text model folder");
      app.add_option("--colmap-images", dataset->colmap_images, "colmap: image folder");
      app.add_option("--colmap-depth", dataset->colmap_depth, "colmap: depth map folder");
      app.add_option("--kitti-sequences", dataset->kitti_sequences, "kitti: sequences, e.g. 00 05");
      app.add_flag("--force", *force, "rebuild even if the index exists");
      return [=]() {
        dataset->Check();
        seq->Check();
        bool reused = false;
        const TrainingIndex index = LoadOrBuildTrainingIndex(*out, *dataset, *seq, *force, &reused);
        size_t frames = 0;
        for (const auto& s : index.scenes) frames += s.frames.size();
        std::printf("%s %s: %zu scenes, %zu frames, %zu sequences (low %zu, medium %zu, high %zu, "
                    "unknown %zu), %zu pairs\n",
                    reused ? "reused" : "wrote", out->c_str(), index.scenes.size(), frames,
                    index.sequences.size(), index.SequencesInBin("low").size(),
                    index.SequencesInBin("medium").size(), index.SequencesInBin("high").size(),
                    index.SequencesInBin("unknown").size(), index.pairs.size());
        return 0;
      };
    });

}  // namespace
}  // namespace traqpoint::cli
