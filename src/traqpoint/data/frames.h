// The generic on-disk layout of posed RGB-D frames (SCENE/frames.json), which the scene
// generator writes and every training/sequence tool reads. See docs/data.md.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "traqpoint/util/json.h"

namespace traqpoint {

// One frame. Paths are relative to the scene folder on disk and absolute after reading.
// Conventions (all datasets are converted to these):
//  - K: pinhole intrinsics of the stored image, pixel centres at integer coordinates
//    (OpenCV: the top-left pixel's centre is (0, 0)).
//  - cam_from_world: 4x4 rigid transform, x_cam = R * x_world + t; camera looks along +z,
//    x right, y down.
//  - depth: z-depth in metres along the camera axis, 0 (or non-finite) = invalid.
struct FrameRecord {
  std::string name;                // unique within the scene, e.g. "000012"
  std::filesystem::path image;     // PNG/JPEG, 8-bit RGB or gray
  std::filesystem::path depth;     // float32 .npy [H,W] metres, or 16-bit PNG; empty = none
  int width = 0, height = 0;       // of the image (and depth)
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  Eigen::Matrix4d cam_from_world = Eigen::Matrix4d::Identity();
};

struct FrameList {
  std::filesystem::path root;  // the scene folder
  std::string name;            // scene name (default: the folder name)
  // Scale of 16-bit PNG depth files: metres = value / png_depth_scale (TUM 5000, ScanNet 1000).
  double png_depth_scale = 1000.0;
  std::vector<FrameRecord> frames;
  Json extra = Json::object();  // free-form metadata (generator settings, licences, ...)

  // Index of the frame called `name`, or -1.
  int Find(const std::string& name) const;
};

inline constexpr const char* kFramesJson = "frames.json";

// Reads SCENE/frames.json (`path` is the folder or the file). Throws naming the file and the
// frame on missing fields or a non-rigid pose. Does not open the images.
FrameList ReadFrameList(const std::filesystem::path& path);
// Writes scene.root/frames.json atomically; frame paths are stored relative to scene.root.
void WriteFrameList(const FrameList& scene);

// JSON form of a scene (the content of frames.json). Paths are stored relative to
// scene.root. FrameListFromJson resolves them against `root`; `where` names the source in
// errors; require_size = false accepts width/height 0 (unknown until the image is read).
Json FrameListToJson(const FrameList& scene);
FrameList FrameListFromJson(const Json& j, const std::filesystem::path& root,
                            const std::string& where, bool require_size = true);

// Scene folders under `root`: `root` itself when it holds frames.json, else every direct or
// nested sub-folder holding one (sorted). Throws naming `root` when there is none.
std::vector<std::filesystem::path> FindSceneDirs(const std::filesystem::path& root);

// Loads a depth map as CV_32F metres: float32/float64 .npy [H,W] (or [H,W,1]), 16-bit PNG
// divided by png_depth_scale, an HDF5 file with dataset /depth, or a COLMAP dense .bin.
// Non-finite and negative
// values become 0. Throws naming the file when missing or corrupt.
cv::Mat LoadDepthMap(const std::filesystem::path& path, double png_depth_scale = 1000.0);
// Loads an image as CV_8UC3 RGB (gray images are expanded). Throws naming the file.
cv::Mat LoadImageRgb(const std::filesystem::path& path);

// Saves a CV_32F depth map as float32 .npy (atomic).
void SaveDepthNpy(const std::filesystem::path& path, const cv::Mat& depth);

}  // namespace traqpoint
