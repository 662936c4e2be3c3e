// COLMAP 3.8 database writer, colmap runner (verification, mapper, model_analyzer) and parser.
#pragma once

#include <cstdint>
#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <utility>
#include <vector>

namespace traqpoint {

struct SfmImage {
  std::string name;   // path relative to the image folder, as COLMAP stores it
  cv::Size size;      // width, height
  cv::Mat keypoints;  // [N,2] CV_32F, OpenCV pixel convention (top-left centre at (0, 0))
  // Optional [N,D]: CV_8U rows are stored as they are; CV_32F rows (L2-normalised) as
  // uint8 round(127.5 * (v + 1)), COLMAP's descriptor type. Empty: an empty descriptor blob.
  cv::Mat descriptors;
};

struct SfmPairMatches {
  int image0 = 0, image1 = 0;                // indices into the image list
  std::vector<std::pair<int, int>> matches;  // keypoint indices (in image0, in image1)
};

struct ColmapCameraOptions {
  // Known pinhole intrinsics shared by every image (fx > 0): PINHOLE model with
  // prior_focal_length = 1. Otherwise one SIMPLE_RADIAL camera per image with COLMAP's
  // default prior f = 1.2 * max(w, h), cx, cy at the centre, k = 0.
  double fx = 0, fy = 0, cx = 0, cy = 0;
};

// COLMAP's pair id: kMaxNumImages * min(id1, id2) + max(id1, id2), kMaxNumImages = 2^31 - 1,
// with 1-based image ids.
int64_t ColmapPairId(int64_t image_id1, int64_t image_id2);

// Writes a new database (an existing file is replaced) with the 3.8 schema: cameras,
// images (ids 1..N in list order), keypoints (float32 [N,2], COLMAP pixel convention = OpenCV
// + 0.5), descriptors (uint8 [N,D], see SfmImage; empty when not given), matches (uint32 [M,2], ordered so that column 0 belongs to the
// smaller image id) and an empty two_view_geometries table.
void WriteColmapDatabase(const std::filesystem::path& path, const std::vector<SfmImage>& images,
                         const std::vector<SfmPairMatches>& pairs,
                         const ColmapCameraOptions& camera = {});

struct ColmapRunOptions {
  std::string executable = "colmap";
  int max_num_trials = 20000;  // geometric verification RANSAC (hloc's values)
  double min_inlier_ratio = 0.1;
  int num_threads = -1;  // -1 = all cores
  // Mapper: inlier matches the initial pair needs (colmap's default 100; small images with
  // a few hundred keypoints need less).
  int init_min_num_inliers = 100;
  bool Check() const;
};

struct SfmStats {
  int num_images = 0;         // images in the database
  int registered_images = 0;  // of the largest model
  int num_points = 0;         // 3D points of the largest model
  int num_observations = 0;
  double mean_track_length = 0;
  double mean_reprojection_error = 0;  // px
  int num_models = 0;
};

// Parses `colmap model_analyzer` output ("Registered images: N", "Points: N",
// "Observations: N", "Mean track length: x", "Mean reprojection error: xpx").
SfmStats ParseModelAnalyzer(const std::string& text);

// True when `executable` runs (`colmap help`).
bool ColmapAvailable(const std::string& executable = "colmap");

// In work_dir: database.db, pairs.txt, logs/{matches_importer,mapper,model_analyzer}.log and
// sparse/<k>; runs `matches_importer --match_type pairs` (geometric verification of the
// imported matches, --SiftMatching.use_gpu 0), `mapper` and `model_analyzer` on the model with
// most registered images. Throws a user error naming the step and its kept log when colmap is
// missing or fails.
// The two halves of RunColmapSfm. ImportAndVerifyMatches writes database.db and pairs.txt
// and runs matches_importer; it returns the number of pairs COLMAP verified (two-view
// geometries with inliers). RunColmapMapper runs mapper into sparse/ and model_analyzer on
// every model; it returns the statistics of the model with most registered images.
int ImportAndVerifyMatches(const std::filesystem::path& work_dir,
                           const std::vector<SfmImage>& images,
                           const std::vector<SfmPairMatches>& pairs,
                           const ColmapCameraOptions& camera = {},
                           const ColmapRunOptions& options = {});
SfmStats RunColmapMapper(const std::filesystem::path& work_dir,
                         const std::filesystem::path& image_dir, int num_images,
                         const ColmapRunOptions& options = {});

// Number of rows of two_view_geometries with at least one inlier match.
int CountVerifiedPairs(const std::filesystem::path& database);

SfmStats RunColmapSfm(const std::filesystem::path& work_dir, const std::filesystem::path& image_dir,
                      const std::vector<SfmImage>& images, const std::vector<SfmPairMatches>& pairs,
                      const ColmapCameraOptions& camera = {}, const ColmapRunOptions& options = {});

}  // namespace traqpoint
