// `traqpoint eval vo`: monocular VO and keypoint tracking on KITTI, TUM or generated sequences.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "traqpoint/data/frames.h"
#include "traqpoint/eval/benchmark.h"
#include "traqpoint/eval/tracker.h"
#include "traqpoint/eval/vo.h"

namespace traqpoint {

struct VoBenchmarkOptions {
  // "kitti": --images DIR (<index>.png) and --poses FILE (KITTI poses), intrinsics from
  //          --calib FILE (P0) or --fx --fy --cx --cy; or --kitti-root ROOT --seq NN.
  // "tum":   --tum-root DIR (rgb.txt, groundtruth.txt). "frames": --frames DIR (frames.json).
  std::string layout = "kitti";
  std::filesystem::path images, poses, calib, kitti_root, tum_root, frames;
  std::string seq = "00";
  double fx = 0, fy = 0, cx = 0, cy = 0;
  int max_frames = 0;  // > 0: only the first max_frames frames
  std::vector<std::string> methods{"sift"};
  std::string matcher;  // VO matches: "" = each method's default matcher
  // Match refinement of TraqPoint methods (off: radius 0): each frame's keypoints matched to
  // the previous frame move before the tracker and the VO see them.
  RefineOptions refine;
  int max_keypoints = 4096;
  // TraqPoint detection threshold. 0 = top-k only, as every other command. The reference's VO
  // uses 0.5, but a policy's logits are shift-invariant under its softmax, so the absolute
  // sigmoid level is not trained: the shipped model's scores stay below 0.5 (its FAST warm-up
  // regresses a blurred corner map and under-fits the peaks), and 0.5 left 2.75 keypoints
  // per KITTI frame.
  float score_threshold = 0.0f;
  TrackerOptions tracker;
  VoOptions vo;
  std::filesystem::path out;
  bool Check() const;
  Json ToJson() const;
};

// Loads the sequence of options.layout (frames sorted; poses cam_from_world).
FrameList LoadVoSequence(const VoBenchmarkOptions& options);

// Camera-to-world poses of a frame list.
std::vector<CameraToWorld> CameraToWorldPoses(const FrameList& frames);

// Draws the tracks alive in the last frame over that frame, coloured by length (short = blue,
// long = red), with a colour legend. `tracks` from a Tracker that saw the whole sequence.
cv::Mat DrawTracks(const cv::Mat& last_frame, const std::vector<Track>& tracks, int last_index);

// Metrics per method: ate, mte (m, x-z plane), rot_err (deg, mean absolute), rel_rot_err (deg,
// mean per step), aktl, mean_track_len, max_track_len, num_keypoints, num_matches (mean per
// step), failed_steps, num_frames. Writes out/<method>/{trajectory.png, tracks.png,
// track_lengths.png, trajectory.txt, results.json} and out/trajectories.png (all methods).
Json RunVoBenchmark(const VoBenchmarkOptions& options);

}  // namespace traqpoint
