// File-level extraction and matching used by `traqpoint extract` / `match` / `demo`:
// image lists, features.h5 / matches.h5 production, match drawings. Torch-free.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "traqpoint/features/extractor.h"
#include "traqpoint/features/matcher.h"
#include "traqpoint/features/types.h"

namespace traqpoint {

struct ImageEntry {
  std::string name;             // key in features.h5 (relative path, '/' separated)
  std::filesystem::path path;   // file to read
};

// Images named by `input`: an image file (name = file name); a folder (every image file
// below it, recursively, sorted, name = path relative to the folder); or a list file (.txt:
// one image per line, '#' comments, relative to `image_dir`, default the list's folder).
// Throws naming the input when it does not exist or yields no image.
std::vector<ImageEntry> CollectImages(const std::filesystem::path& input,
                                      const std::filesystem::path& image_dir = {});

// True for the extensions CollectImages treats as images (.jpg .jpeg .png .ppm .pgm .bmp
// .tif .tiff .webp), case-insensitive.
bool IsImageFile(const std::filesystem::path& path);

// cv::imread in colour; throws naming the file when it is missing, empty or undecodable.
cv::Mat ReadImage(const std::filesystem::path& path);

// The width and height a PNG or JPEG file's header declares (read without decoding), or
// nullopt for other formats and unreadable headers. ReadImage checks them against the image
// limits (util/limits.h) before the decoder allocates.
std::optional<std::pair<int64_t, int64_t>> PeekImageSize(const std::filesystem::path& path);

// Extracts every image and writes features.h5 atomically (nothing is left at `output` if
// any image fails). Shows a progress bar when there is more than one image (unless
// `progress` is false). With `overlap` (default), decoding runs ahead of the network in one
// thread and HDF5 writing behind it in another (at most `queue` images in flight each way),
// so a folder runs at about the network's own rate; the file is the same as without.
struct ExtractFileOptions {
  bool overlap = true;
  int queue = 2;
  bool progress = true;
};
void ExtractToFile(const std::vector<ImageEntry>& images, Extractor& extractor,
                   const std::filesystem::path& output, const ExtractFileOptions& options = {});

// Pair list: one "name0 name1" per line ('#' comments); throws naming the file and line.
std::vector<std::pair<std::string, std::string>> ReadPairs(const std::filesystem::path& path);

// Matches every pair of the list from the features in `features_h5` and writes
// matches.h5 atomically. Returns the total number of matches.
int64_t MatchPairsToFile(const std::vector<std::pair<std::string, std::string>>& pairs,
                         const std::filesystem::path& features_h5,
                         const MatcherOptions& options, const std::filesystem::path& output);

// Side-by-side drawing of the two images with a line per match; `inliers` (optional, one
// flag per keypoint of image 0) colours inliers green and outliers red.
cv::Mat DrawMatches(const cv::Mat& image0, const Features& f0, const cv::Mat& image1,
                    const Features& f1, const Matches& matches,
                    const std::vector<bool>& inliers = {});

// Writes an image atomically; throws naming the file on failure.
void WriteImageAtomically(const std::filesystem::path& path, const cv::Mat& image);

}  // namespace traqpoint
