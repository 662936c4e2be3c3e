// `traqpoint track`: keypoint tracks over a folder of frames or a video file, with the tracker
// of `eval vo` (so its AKTL is the one `eval vo` reports on the same frames).
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "traqpoint/eval/tracker.h"
#include "traqpoint/features/extractor.h"
#include "traqpoint/features/h5io.h"

namespace traqpoint {

struct TrackSequenceOptions {
  // A folder of frames (every image below it, sorted by path, as `extract`), or a video file
  // read with OpenCV's video I/O (.mp4 .avi .mkv .mov .webm ...).
  std::filesystem::path input;
  ExtractorOptions extractor;  // the method ("auto", a model file, "sift", ...) and top-k
  TrackerOptions tracker;
  int max_frames = 0;  // > 0: only the first max_frames frames (after `step`)
  int step = 1;        // use every step-th frame
  std::filesystem::path output = "tracks.h5";  // TrackSet layout (features/h5io.h)
  // PNG: `strip_frames` frames, evenly spaced, with the tracks alive in each drawn over it.
  // Empty = <output without .h5>.png. The track-length histogram goes to <...>_lengths.png.
  std::filesystem::path strip;
  int strip_frames = 4;
  std::filesystem::path video;  // optional: every frame with its tracks (.avi MJPG, .mp4 mp4v)
  bool Check() const;           // throws naming the bad option
};

struct TrackSequenceSummary {
  int num_frames = 0;
  int num_tracks = 0;  // of length >= 2
  double aktl = 0;
  double mean_track_length = 0;
  int max_track_length = 0;
  double mean_keypoints = 0;  // per frame
  std::vector<int> histogram;  // hist[L] = tracks of final length L
  std::filesystem::path output, strip, lengths_plot, video;
};

// Extracts every frame, tracks, writes options.output (atomically), the strip, the histogram
// plot and the video. Shows a progress bar. Throws naming the input when it has < 2 frames
// or a frame cannot be read.
TrackSequenceSummary TrackSequence(const TrackSequenceOptions& options);

// The tracker's tracks (all of them, length 1 included) in the file layout.
TrackSet ToTrackSet(const Tracker& tracker, const std::vector<std::string>& frame_names,
                    const std::string& method);

// Tiles drawings (each labelled with its frame index) into one image: stacked vertically for
// wide frames, side by side for tall ones; at most 1600 px wide.
cv::Mat TrackStrip(const std::vector<cv::Mat>& drawings, const std::vector<int>& frame_indices);

// True for the extensions TrackSequence opens as video.
bool IsVideoFile(const std::filesystem::path& path);

}  // namespace traqpoint
