// Frame-to-frame keypoint tracker for the VO benchmark: tracks, AKTL and track-length histogram.
#pragma once

#include <opencv2/core.hpp>
#include <vector>

namespace traqpoint {

struct TrackerOptions {
  double max_displacement_px = 30.0;  // a track continues only within this radius of its
                                      // last observed position
  double min_cosine = 0.5;            // and with descriptor cosine similarity > this
  int max_missing_frames = 1;         // a track survives this many frames without a match
  bool Check() const;
};

struct TrackObservation {
  int frame = 0;
  int keypoint = 0;  // row in that frame's keypoints
  cv::Point2f xy;
};

struct Track {
  std::vector<TrackObservation> observations;              // in frame order
  int length() const { return int(observations.size()); }  // frames observed
};

// Association rule (precise): at frame t, a track is a candidate when it was last observed at
// frame t-1-m with m <= max_missing_frames. For every candidate track and every keypoint of
// frame t within max_displacement_px of the track's last position, the similarity is the
// cosine of the track's LAST descriptor and the keypoint's descriptor (binary descriptors:
// 1 - 2 * hamming / bits, the cosine of their +-1 vectors). A track and a keypoint are
// associated when each is the other's most similar partner among these gated pairs and the
// similarity is > min_cosine. Unassociated keypoints start new tracks of length 1.
class Tracker {
 public:
  explicit Tracker(const TrackerOptions& options = {});

  // keypoints [N,2] CV_32F; descriptors [N,D] CV_32F or CV_8U. Returns the track id of each
  // keypoint (index into tracks()).
  std::vector<int> AddFrame(const cv::Mat& keypoints, const cv::Mat& descriptors);

  const std::vector<Track>& tracks() const { return tracks_; }
  // The descriptor a track is compared with: that of its last observation (one row).
  const cv::Mat& last_descriptor(int track) const { return head_desc_.at(track); }
  int num_frames() const { return num_frames_; }

  // For frame t >= 1: the mean length (frames observed up to and including t) of the tracks
  // observed at frame t with length >= 2; 0 when there is none. Index 0 is frame 1.
  const std::vector<double>& per_frame_live_length() const { return live_length_; }

  // AKTL = mean over frames t = 1..T-1 of per_frame_live_length() (0 with < 2 frames).
  double Aktl() const;
  // Mean final length of tracks with length >= 2 (0 when there is none).
  double MeanTrackLength() const;
  // hist[L] = number of tracks whose final length is L (hist[0] = 0).
  std::vector<int> LengthHistogram() const;

 private:
  TrackerOptions options_;
  std::vector<Track> tracks_;
  std::vector<cv::Mat> head_desc_;  // last descriptor of each track (one row)
  std::vector<double> live_length_;
  int num_frames_ = 0;
};

}  // namespace traqpoint
