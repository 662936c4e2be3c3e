// KITTI odometry and TUM RGB-D readers (camera-to-world trajectories -> cam_from_world).
#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <map>
#include <opencv2/imgcodecs.hpp>

#include "traqpoint/data/readers.h"
#include "traqpoint/data/text_table.h"
#include "traqpoint/geometry/pose.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"
#include "traqpoint/util/log.h"

namespace traqpoint {
namespace fs = std::filesystem;
namespace {

bool IsImageFile(const fs::path& p) {
  std::string e = p.extension().string();
  std::transform(e.begin(), e.end(), e.begin(), ::tolower);
  return e == ".png" || e == ".jpg" || e == ".jpeg" || e == ".pgm" || e == ".ppm";
}

cv::Size ImageSize(const fs::path& path) {
  const cv::Mat m = cv::imread(path.string(), cv::IMREAD_UNCHANGED);
  if (m.empty()) THROW_USER_ERROR(path.string(), ": cannot decode image");
  return m.size();
}

// Nearest entry of a sorted timestamp list within max_diff, or -1.
int Nearest(const std::vector<double>& times, double t, double max_diff) {
  const auto it = std::lower_bound(times.begin(), times.end(), t);
  int best = -1;
  double best_d = max_diff;
  for (auto c : {it, it == times.begin() ? it : it - 1}) {
    if (c == times.end()) continue;
    const double d = std::abs(*c - t);
    if (d <= best_d) {
      best_d = d;
      best = static_cast<int>(c - times.begin());
    }
  }
  return best;
}

struct TimedPaths {
  std::vector<double> t;
  std::vector<std::string> path;
};

TimedPaths ReadTimedList(const fs::path& file) {
  TimedPaths out;
  for (const auto& row : ReadTextRows(file)) {
    if (row.tokens.size() != 2)
      THROW_USER_ERROR(file.string(), ":", row.line, ": expected 2 columns (timestamp path), got ",
                       row.tokens.size());
    out.t.push_back(ParseNumber(row.tokens[0], file, row.line));
    out.path.push_back(row.tokens[1]);
  }
  // TUM lists are sorted; sort anyway so the nearest search is valid.
  std::vector<size_t> idx(out.t.size());
  for (size_t i = 0; i < idx.size(); ++i) idx[i] = i;
  std::sort(idx.begin(), idx.end(), [&](size_t a, size_t b) { return out.t[a] < out.t[b]; });
  TimedPaths sorted;
  for (size_t i : idx) {
    sorted.t.push_back(out.t[i]);
    sorted.path.push_back(out.path[i]);
  }
  return sorted;
}

}  // namespace

bool KittiOptions::Check() const {
  if (image_dir.empty()) THROW_USER_ERROR("KITTI: no image folder given");
  if (poses_file.empty()) THROW_USER_ERROR("KITTI: no poses file given");
  if (calib_file.empty() && (fx <= 0 || fy <= 0))
    THROW_USER_ERROR("KITTI: give a calibration file or intrinsics (--fx --fy --cx --cy)");
  return true;
}

KittiOptions KittiOdometryLayout(const fs::path& root, const std::string& seq) {
  KittiOptions o;
  o.image_dir = root / "sequences" / seq / "image_0";
  o.poses_file = root / "poses" / (seq + ".txt");
  o.calib_file = root / "sequences" / seq / "calib.txt";
  return o;
}

FrameList ReadKitti(const KittiOptions& options) {
  options.Check();
  if (!fs::is_directory(options.image_dir))
    THROW_USER_ERROR("KITTI image folder not found: ", options.image_dir.string());
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  if (!options.calib_file.empty()) {
    bool found = false;
    for (const auto& row : ReadTextRows(options.calib_file)) {
      if (row.tokens.empty() || row.tokens[0] != options.calib_key + ":") continue;
      if (row.tokens.size() != 13)
        THROW_USER_ERROR(options.calib_file.string(), ":", row.line, ": expected ",
                         options.calib_key, ": and 12 numbers, got ", row.tokens.size() - 1);
      std::vector<double> v;
      for (int k = 1; k < 13; ++k) v.push_back(ParseNumber(row.tokens[k], options.calib_file, row.line));
      K << v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], v[10];
      found = true;
    }
    if (!found)
      THROW_USER_ERROR(options.calib_file.string(), ": no line '", options.calib_key, ":'");
  } else {
    K << options.fx, 0, options.cx, 0, options.fy, options.cy, 0, 0, 1;
  }
  const auto poses = ReadNumberRows(options.poses_file, 12);
  std::map<long, fs::path> images;
  for (const auto& e : fs::directory_iterator(options.image_dir)) {
    if (!e.is_regular_file() || !IsImageFile(e.path())) continue;
    try {
      images[std::stol(e.path().stem().string())] = e.path();
    } catch (...) {
      // Not a numbered frame: ignore.
    }
  }
  if (images.empty())
    THROW_USER_ERROR("no numbered images in ", options.image_dir.string());
  FrameList list;
  list.root = options.image_dir;
  list.name = options.image_dir.parent_path().filename().string();
  const cv::Size size = ImageSize(images.begin()->second);
  for (const auto& [index, path] : images) {
    if (index < 0 || index >= static_cast<long>(poses.size())) {
      LogWarn("KITTI: no pose for frame " + std::to_string(index) + " in " +
              options.poses_file.string() + "; skipped");
      continue;
    }
    Eigen::Matrix<double, 3, 4> m;
    for (int k = 0; k < 12; ++k) m(k / 4, k % 4) = poses[index][k];
    FrameRecord r;
    r.name = path.stem().string();
    r.image = path;
    r.width = size.width;
    r.height = size.height;
    r.K = K;
    r.cam_from_world = Rigid3d::FromMatrix34(m).Inverse().Matrix();  // file is cam-to-world
    list.frames.push_back(r);
  }
  return list;
}

bool TumOptions::Check() const {
  THROW_CHECK_GT(max_time_diff, 0.0);
  THROW_CHECK_GT(depth_scale, 0.0);
  return true;
}

FrameList ReadTum(const fs::path& root, const TumOptions& options) {
  options.Check();
  const TimedPaths rgb = ReadTimedList(root / "rgb.txt");
  TimedPaths depth;
  if (fs::exists(root / "depth.txt") || options.require_depth) depth = ReadTimedList(root / "depth.txt");
  std::vector<double> gt_t;
  std::vector<Rigid3d> gt_pose;  // cam_from_world
  const fs::path gt_file = root / "groundtruth.txt";
  for (const auto& row : ReadNumberRows(gt_file, 8)) {
    gt_t.push_back(row[0]);
    const Eigen::Quaterniond q(row[7], row[4], row[5], row[6]);  // file order qx qy qz qw
    gt_pose.push_back(Rigid3d::FromQuaternion(q, {row[1], row[2], row[3]}).Inverse());
  }
  std::vector<size_t> order(gt_t.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return gt_t[a] < gt_t[b]; });
  std::vector<double> gt_sorted;
  std::vector<Rigid3d> pose_sorted;
  for (size_t i : order) {
    gt_sorted.push_back(gt_t[i]);
    pose_sorted.push_back(gt_pose[i]);
  }
  double fx = options.fx, fy = options.fy, cx = options.cx, cy = options.cy;
  if (fx <= 0) {
    const std::string name = fs::absolute(root).lexically_normal().string();
    // TUM documentation values (ROS default for fr1/unknown: 525, 525, 319.5, 239.5).
    if (name.find("freiburg1") != std::string::npos) {
      fx = 517.3, fy = 516.5, cx = 318.6, cy = 255.3;
    } else if (name.find("freiburg2") != std::string::npos) {
      fx = 520.9, fy = 521.0, cx = 325.1, cy = 249.7;
    } else if (name.find("freiburg3") != std::string::npos) {
      fx = 535.4, fy = 539.2, cx = 320.1, cy = 247.6;
    } else {
      fx = fy = 525.0, cx = 319.5, cy = 239.5;
    }
  }
  FrameList list;
  list.root = root;
  list.name = root.filename().string();
  list.png_depth_scale = options.depth_scale;
  int dropped = 0;
  for (size_t i = 0; i < rgb.t.size(); ++i) {
    const int d = depth.t.empty() ? -1 : Nearest(depth.t, rgb.t[i], options.max_time_diff);
    const int g = Nearest(gt_sorted, rgb.t[i], options.max_time_diff);
    if (g < 0 || (d < 0 && options.require_depth)) {
      ++dropped;
      continue;
    }
    FrameRecord r;
    r.name = fs::path(rgb.path[i]).stem().string();
    r.image = root / rgb.path[i];
    if (d >= 0) r.depth = root / depth.path[d];
    r.width = 640;
    r.height = 480;
    r.K << fx, 0, cx, 0, fy, cy, 0, 0, 1;
    r.cam_from_world = pose_sorted[g].Matrix();
    list.frames.push_back(r);
  }
  if (dropped)
    LogInfo("TUM " + root.string() + ": " + std::to_string(dropped) +
            " RGB frames without depth/pose within " + std::to_string(options.max_time_diff) +
            " s dropped");
  if (list.frames.empty()) THROW_USER_ERROR(root.string(), ": no TUM frame has depth and pose");
  return list;
}

}  // namespace traqpoint
