// `traqpoint track`: a folder of frames or a video -> keypoint tracks (tracks.h5), a PNG strip
// of the tracks, a track-length histogram, optionally a video; prints AKTL and the histogram.
#include <algorithm>
#include <cstdio>
#include <memory>

#include "traqpoint/cli/command.h"
#include "traqpoint/eval/track_sequence.h"

namespace traqpoint::cli {
namespace {

TRAQPOINT_COMMAND(
    "track", "Track keypoints through a folder of frames or a video (tracks.h5 + PNG)",
    [](CLI::App& app) {
      auto o = std::make_shared<TrackSequenceOptions>();
      AddDeviceOption(app);
      app.add_option("input", o->input,
                     "A folder of frames (sorted by path), a list file, or a video file "
                     "(.mp4 .avi .mkv .mov ...)")
          ->required();
      app.add_option("--model", o->extractor.model,
                     "auto (the shipped model), a model file, a preset, or a baseline: sift, "
                     "rootsift, orb, akaze")
          ->capture_default_str();
      app.add_option("--max-keypoints", o->extractor.max_keypoints, "Keypoints per frame")
          ->capture_default_str();
      app.add_option("--score-threshold", o->extractor.score_threshold,
                     "TraqPoint: drop keypoints with score <= this")
          ->capture_default_str();
      AddNmsRadiusOption(app, &o->extractor.nms_radius);
      app.add_option("--resize", o->extractor.resize,
                     "Extract at this long side (0: keep); tracks are in frame pixels")
          ->capture_default_str();
      app.add_option("--max-frames", o->max_frames, "Only the first N frames (0: all)")
          ->capture_default_str();
      app.add_option("--step", o->step, "Use every k-th frame")->capture_default_str();
      app.add_option("--track-radius", o->tracker.max_displacement_px,
                     "A track continues within this many pixels of its last position")
          ->capture_default_str();
      app.add_option("--track-cosine", o->tracker.min_cosine,
                     "and with descriptor cosine above this")
          ->capture_default_str();
      app.add_option("--track-missing", o->tracker.max_missing_frames,
                     "Frames a track may miss and continue")
          ->capture_default_str();
      app.add_option("--output,-o", o->output, "tracks.h5 to write")->capture_default_str();
      app.add_option("--strip", o->strip,
                     "PNG of evenly spaced frames with their tracks (default: OUTPUT.png)");
      app.add_option("--strip-frames", o->strip_frames, "Frames in the strip")
          ->capture_default_str();
      app.add_option("--video", o->video, "Also write every frame with its tracks (.avi, .mp4)");
      return [o]() {
        const TrackSequenceSummary s = TrackSequence(*o);
        std::printf("%d frames, %.1f keypoints per frame, %d tracks of length >= 2 (longest %d)\n",
                    s.num_frames, s.mean_keypoints, s.num_tracks, s.max_track_length);
        std::printf("AKTL %.4f   mean track length %.3f\n", s.aktl, s.mean_track_length);
        std::printf("track length histogram (length: tracks):\n");
        int peak = 1;
        for (size_t L = 2; L < s.histogram.size(); ++L) peak = std::max(peak, s.histogram[L]);
        for (size_t L = 1; L < s.histogram.size(); ++L) {
          const int bar = L >= 2 ? int(40.0 * s.histogram[L] / peak + 0.5) : 0;
          std::printf("  %4zu: %7d %s\n", L, s.histogram[L], std::string(bar, '#').c_str());
        }
        std::printf("wrote %s, %s, %s", s.output.c_str(), s.strip.c_str(),
                    s.lengths_plot.c_str());
        if (!s.video.empty()) std::printf(", %s", s.video.c_str());
        std::printf("\n");
        return 0;
      };
    });

}  // namespace
}  // namespace traqpoint::cli
