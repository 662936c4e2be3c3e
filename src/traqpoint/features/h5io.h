// hloc-compatible HDF5 files: features.h5 (one group per image) and matches.h5 (one group
// per pair). Torch-free. See docs/features.md for the layout.
#pragma once

#include <filesystem>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "traqpoint/features/types.h"

namespace traqpoint {

// Writes features.h5: group `name` (a '/' in the name creates intermediate groups) with
//   keypoints float32 [N,2], descriptors [D,N] (float32, or uint8 for binary), scores
//   float32 [N], image_size int64 [2] (w, h).
// Writes to `path` directly: for an atomic file, write into a temporary path inside
// WriteFileAtomically (util/files.h), as the CLI does. Throws naming the file on failure.
class FeatureFileWriter {
 public:
  explicit FeatureFileWriter(const std::filesystem::path& path);
  ~FeatureFileWriter();
  FeatureFileWriter(const FeatureFileWriter&) = delete;
  FeatureFileWriter& operator=(const FeatureFileWriter&) = delete;
  void Write(const std::string& name, const Features& features);  // throws on a duplicate
  void Close();

 private:
  std::filesystem::path path_;
  long long file_ = -1;  // hid_t
};

// Writes matches.h5: group PairKey(name0, name1) with matches0 int32 [N0] (-1 unmatched)
// and matching_scores0 float32 [N0].
class MatchFileWriter {
 public:
  explicit MatchFileWriter(const std::filesystem::path& path);
  ~MatchFileWriter();
  MatchFileWriter(const MatchFileWriter&) = delete;
  MatchFileWriter& operator=(const MatchFileWriter&) = delete;
  void Write(const std::string& name0, const std::string& name1, const Matches& matches);
  void Close();

 private:
  std::filesystem::path path_;
  long long file_ = -1;
};

// hloc's names_to_pair: "name0/name1" with every '/' inside a name replaced by '-'.
std::string PairKey(const std::string& name0, const std::string& name1);

// Image names in a features file (every group holding a `keypoints` dataset), sorted.
std::vector<std::string> ListFeatureNames(const std::filesystem::path& path);

// Reads one image's features; throws naming the file and image when absent or malformed.
// Accepts any numeric on-disk types (converted); uint8 descriptors stay binary.
Features ReadFeatures(const std::filesystem::path& path, const std::string& name);

// Reads the matches of a pair; throws naming the file and pair key when absent.
Matches ReadMatches(const std::filesystem::path& path, const std::string& name0,
                    const std::string& name1);

// Keypoint tracks over a sequence (`traqpoint track`), flat: the observations of track t are
// rows offsets[t] .. offsets[t+1]-1 of frames / keypoints. tracks.h5 holds
//   frame_names     string [F]         the frames in order
//   track_offsets   int64 [T+1]
//   track_frames    int32 [M]          frame index of each observation
//   track_keypoints float32 [M,2]      (x, y) pixels
//   track_descriptors float32 [T,D]    the track's last descriptor (uint8 for binary ones)
//   track_lengths   int32 [T]
// and the attributes method, aktl, num_frames.
struct TrackSet {
  std::vector<std::string> frame_names;
  std::vector<int64_t> offsets{0};
  std::vector<int32_t> frames;
  cv::Mat keypoints;    // [M,2] CV_32F
  cv::Mat descriptors;  // [T,D] CV_32F or CV_8U
  std::string method;
  double aktl = 0;
  int num_tracks() const { return int(offsets.size()) - 1; }
};

// Writes `path` directly (wrap in WriteFileAtomically for an atomic file); throws naming the
// file. Checks that the arrays agree.
void WriteTracksFile(const std::filesystem::path& path, const TrackSet& tracks);
// Throws naming the file and dataset when one is missing or the arrays disagree.
TrackSet ReadTracksFile(const std::filesystem::path& path);

// Convenience: atomically writes a whole features file.
void WriteFeaturesFile(const std::filesystem::path& path,
                       const std::vector<std::pair<std::string, Features>>& features);

}  // namespace traqpoint
