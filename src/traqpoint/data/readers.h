// Dataset readers: MegaDepth (LoFTR scene_info), ScanNet-1500 and "pairs with GT" text,
// KITTI odometry, TUM RGB-D and COLMAP text models. Each converts to the project's
// conventions (frames.h: cam_from_world, integer pixel centres, depth in metres) and throws
// naming the file (and line) on missing or malformed input.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "traqpoint/data/frames.h"

namespace traqpoint {

// ---------------------------------------------------------------------------------------
// Two-view ground truth (relative-pose benchmarks).
struct PosePair {
  std::filesystem::path image0, image1;
  std::filesystem::path depth0, depth1;  // empty when unknown
  int rot0 = 0, rot1 = 0;                // EXIF-style rotation in 90-degree steps (pairs file)
  Eigen::Matrix3d K0 = Eigen::Matrix3d::Identity(), K1 = Eigen::Matrix3d::Identity();
  Eigen::Matrix4d T_0to1 = Eigen::Matrix4d::Identity();  // cam1_from_cam0
  double overlap = -1;                                   // when the dataset gives it
};

// "Pairs with GT" text (SuperGlue): `name0 name1 rot0 rot1 K0(9) K1(9) T_0to1(16)` per line,
// images resolved against image_dir. A line with another token count throws naming
// file:line.
std::vector<PosePair> ReadPairsWithGt(const std::filesystem::path& pairs_file,
                                      const std::filesystem::path& image_dir);
void WritePairsWithGt(const std::filesystem::path& pairs_file, const std::vector<PosePair>& pairs,
                      const std::filesystem::path& image_dir);

// ---------------------------------------------------------------------------------------
// MegaDepth in the layout of LoFTR's scene_info .npz (one file per scene):
//   image_paths [N] str, depth_paths [N] str (to .h5 files with dataset /depth),
//   intrinsics [N,3,3], poses [N,4,4] cam_from_world, pair_infos.
// LoFTR's files store image_paths/depth_paths/pair_infos as pickled object arrays, which
// need Python. We read the equivalent non-pickled layout (convert once with numpy):
//   image_paths, depth_paths: '<U..' arrays ("" for missing entries),
//   pair_infos: int [P,2] (i, j) with `overlaps` float [P], or float [P,3] (i, j, overlap).
struct MegaDepthScene {
  FrameList frames;            // width/height 0 (unknown until the image is read)
  std::vector<PosePair> pairs;  // from pair_infos, with overlap
};
// image_root/depth_root: folders the stored relative paths are relative to (LoFTR: the
// MegaDepth root for both).
MegaDepthScene ReadMegaDepthSceneInfo(const std::filesystem::path& npz,
                                      const std::filesystem::path& image_root,
                                      const std::filesystem::path& depth_root);

// ---------------------------------------------------------------------------------------
// ScanNet-1500 (LoFTR): test.npz with `name` int [N,4] = (scene, sub-scene, frame0, frame1),
// intrinsics.npz with one 3x3 K per scene name "sceneXXXX_YY", and for each scene
// root/<scene>/{color/<id>.jpg, depth/<id>.png (mm), pose/<id>.txt (4x4 cam-to-world)}.
// When test.npz has `rel_pose` [N,3,4] or [N,4,4] (T_0to1) it is used instead of pose files.
std::vector<PosePair> ReadScanNet1500(const std::filesystem::path& root,
                                      const std::filesystem::path& test_npz,
                                      const std::filesystem::path& intrinsics_npz);
// A 4x4 matrix text file (16 numbers in 4 rows); throws naming file:line.
Eigen::Matrix4d ReadMatrix4Text(const std::filesystem::path& path);

// ---------------------------------------------------------------------------------------
// KITTI odometry: images named <index>.png, a poses file with one row-major 3x4
// camera-to-world matrix (12 numbers) per line, line index = frame index.
struct KittiOptions {
  std::filesystem::path image_dir;   // e.g. sequences/00/image_0
  std::filesystem::path poses_file;  // e.g. poses/00.txt or KITTI_00_gt.txt
  // Intrinsics: from calib_file (line "P0: 12 numbers", P0 = K [I | 0]) when set, else fx..cy.
  std::filesystem::path calib_file;
  std::string calib_key = "P0";
  double fx = 0, fy = 0, cx = 0, cy = 0;
  bool Check() const;
};
// Frames for every image in image_dir that has a pose line (sorted by index). No depth.
FrameList ReadKitti(const KittiOptions& options);
// The standard layout: root/sequences/<seq>/{image_0, calib.txt}, root/poses/<seq>.txt.
KittiOptions KittiOdometryLayout(const std::filesystem::path& root, const std::string& seq);

// ---------------------------------------------------------------------------------------
// TUM RGB-D: root/{rgb.txt, depth.txt, groundtruth.txt} ("timestamp path" and
// "timestamp tx ty tz qx qy qz qw" camera-to-world). Each RGB frame is associated with the
// nearest depth frame and the nearest pose within max_time_diff seconds; frames without both
// are dropped. Depth PNGs are 16-bit with scale 5000 (= 1 m).
struct TumOptions {
  double max_time_diff = 0.02;  // s, as TUM's associate.py
  double depth_scale = 5000.0;
  // Intrinsics; fx <= 0 means: from the folder name (freiburg1/2/3), else 525/525/319.5/239.5.
  double fx = 0, fy = 0, cx = 0, cy = 0;
  bool require_depth = true;  // drop frames without associated depth
  bool Check() const;
};
FrameList ReadTum(const std::filesystem::path& root, const TumOptions& options = {});

// ---------------------------------------------------------------------------------------
// COLMAP sparse model in text form (cameras.txt, images.txt, points3D.txt). Pinhole-type
// models (SIMPLE_PINHOLE, PINHOLE; radial models with their distortion ignored, warned).
// COLMAP puts the top-left pixel's centre at (0.5, 0.5): we subtract 0.5 from cx, cy (and the
// writer adds it back). Depth maps are looked up in depth_dir (optional) as
// <image name>.geometric.bin / .photometric.bin (COLMAP dense) or <stem>.npy.
struct ColmapPoint {
  int64_t id = 0;
  Eigen::Vector3d xyz = Eigen::Vector3d::Zero();
  Eigen::Vector3i rgb = Eigen::Vector3i::Zero();
  double error = 0;
  int track_length = 0;
};
struct ColmapModel {
  FrameList frames;
  std::vector<ColmapPoint> points;
};
ColmapModel ReadColmapText(const std::filesystem::path& model_dir,
                           const std::filesystem::path& image_dir,
                           const std::filesystem::path& depth_dir = {});
// Writes cameras.txt (PINHOLE, one camera per frame), images.txt (without 2-D points) and
// points3D.txt into model_dir (atomic files). Image names are relative to image_dir.
void WriteColmapText(const std::filesystem::path& model_dir, const FrameList& frames,
                     const std::filesystem::path& image_dir,
                     const std::vector<ColmapPoint>& points = {});
// A COLMAP dense depth map (.bin: "w&h&c&" then float32 row-major).
cv::Mat ReadColmapDepthBin(const std::filesystem::path& path);

}  // namespace traqpoint
