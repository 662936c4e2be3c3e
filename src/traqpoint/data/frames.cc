// Reading/writing SCENE/frames.json and loading the images and depth maps it points to.
#include "traqpoint/data/frames.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "traqpoint/data/h5.h"
#include "traqpoint/data/npy.h"
#include "traqpoint/data/readers.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"

namespace traqpoint {
namespace fs = std::filesystem;
namespace {

// Accepts a nested [[...],[...]] or a flat row-major list of rows*cols numbers.
template <int R, int C>
Eigen::Matrix<double, R, C> MatrixFromJson(const Json& j, const std::string& where) {
  std::vector<double> v;
  if (j.is_array()) {
    for (const auto& row : j) {
      if (row.is_array()) {
        for (const auto& x : row) v.push_back(x.get<double>());
      } else {
        v.push_back(row.get<double>());
      }
    }
  }
  if (static_cast<int>(v.size()) != R * C)
    THROW_USER_ERROR(where, ": expected ", R, "x", C, " numbers, got ", v.size());
  Eigen::Matrix<double, R, C> m;
  for (int r = 0; r < R; ++r)
    for (int c = 0; c < C; ++c) m(r, c) = v[r * C + c];
  return m;
}

template <typename M>
Json MatrixToJson(const M& m) {
  Json rows = Json::array();
  for (int r = 0; r < m.rows(); ++r) {
    Json row = Json::array();
    for (int c = 0; c < m.cols(); ++c) row.push_back(m(r, c));
    rows.push_back(row);
  }
  return rows;
}

// In memory a frame's paths are absolute or relative to the working directory, like the
// scene root itself (a relative `make-scenes --out` gives relative ones); on disk they are
// relative to the scene folder.
std::string RelativeTo(const fs::path& p, const fs::path& root) {
  if (p.empty()) return "";
  return fs::relative(fs::absolute(p), fs::absolute(root)).generic_string();
}

}  // namespace

int FrameList::Find(const std::string& n) const {
  for (size_t i = 0; i < frames.size(); ++i)
    if (frames[i].name == n) return static_cast<int>(i);
  return -1;
}

FrameList FrameListFromJson(const Json& j, const fs::path& root, const std::string& where_file,
                            bool require_size) {
  FrameList scene;
  scene.root = root;
  scene.name = j.value("name", scene.root.filename().string());
  scene.png_depth_scale = j.value("png_depth_scale", 1000.0);
  if (j.contains("extra")) scene.extra = j["extra"];
  if (!j.contains("frames") || !j["frames"].is_array())
    THROW_USER_ERROR(where_file, ": no \"frames\" array");
  int idx = 0;
  for (const auto& f : j["frames"]) {
    const std::string where = where_file + " frame " + std::to_string(idx);
    try {
      FrameRecord r;
      r.name = f.contains("name") ? f["name"].get<std::string>() : std::to_string(idx);
      if (!f.contains("image")) THROW_USER_ERROR(where, ": missing \"image\"");
      r.image = scene.root / f["image"].get<std::string>();
      const std::string depth = f.value("depth", std::string());
      if (!depth.empty()) r.depth = scene.root / depth;
      constexpr int64_t kMaxSide = int64_t(1) << 20;
      r.width = f.contains("width") ? int(JsonInteger(f["width"], 0, kMaxSide, where + " width"))
                                    : 0;
      r.height = f.contains("height")
                     ? int(JsonInteger(f["height"], 0, kMaxSide, where + " height"))
                     : 0;
      if (require_size && (r.width <= 0 || r.height <= 0))
        THROW_USER_ERROR(where, ": missing or bad width/height");
      if (!f.contains("K")) THROW_USER_ERROR(where, ": missing \"K\"");
      if (!f.contains("cam_from_world")) THROW_USER_ERROR(where, ": missing \"cam_from_world\"");
      r.K = MatrixFromJson<3, 3>(f["K"], where + " K");
      r.cam_from_world = MatrixFromJson<4, 4>(f["cam_from_world"], where + " cam_from_world");
      const Eigen::Matrix3d R = r.cam_from_world.topLeftCorner<3, 3>();
      if ((R * R.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-4 ||
          std::abs(R.determinant() - 1.0) > 1e-4 ||
          (r.cam_from_world.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).norm() > 1e-9)
        THROW_USER_ERROR(where, ": cam_from_world is not a rigid transform");
      scene.frames.push_back(std::move(r));
    } catch (const Error&) {
      throw;
    } catch (const std::exception& e) {
      THROW_USER_ERROR(where, ": ", e.what());
    }
    ++idx;
  }
  return scene;
}

FrameList ReadFrameList(const fs::path& path) {
  const fs::path file = fs::is_directory(path) ? path / kFramesJson : path;
  CheckFileExists(file, "scene index");
  return FrameListFromJson(ReadJsonFile(file), fs::absolute(file).parent_path(), file.string());
}

Json FrameListToJson(const FrameList& scene) {
  Json j;
  j["format"] = "traqpoint-frames";
  j["version"] = 1;
  j["name"] = scene.name.empty() ? scene.root.filename().string() : scene.name;
  j["png_depth_scale"] = scene.png_depth_scale;
  j["frames"] = Json::array();
  for (const auto& r : scene.frames) {
    Json f;
    f["name"] = r.name;
    f["image"] = RelativeTo(r.image, scene.root);
    f["depth"] = RelativeTo(r.depth, scene.root);
    f["width"] = r.width;
    f["height"] = r.height;
    f["K"] = MatrixToJson(r.K);
    f["cam_from_world"] = MatrixToJson(r.cam_from_world);
    j["frames"].push_back(f);
  }
  if (!scene.extra.empty()) j["extra"] = scene.extra;
  return j;
}

void WriteFrameList(const FrameList& scene) {
  THROW_CHECK(!scene.root.empty(), "FrameList.root is empty");
  WriteJsonFile(scene.root / kFramesJson, FrameListToJson(scene));
}

std::vector<fs::path> FindSceneDirs(const fs::path& root) {
  if (!fs::exists(root)) THROW_USER_ERROR("data root not found: ", root.string());
  if (fs::exists(root / kFramesJson)) return {root};
  std::vector<fs::path> dirs;
  for (auto it = fs::recursive_directory_iterator(root); it != fs::recursive_directory_iterator();
       ++it) {
    if (it->is_regular_file() && it->path().filename() == kFramesJson)
      dirs.push_back(it->path().parent_path());
  }
  std::sort(dirs.begin(), dirs.end());
  if (dirs.empty()) THROW_USER_ERROR("no ", kFramesJson, " under ", root.string());
  return dirs;
}

cv::Mat LoadDepthMap(const fs::path& path, double png_depth_scale) {
  CheckFileExists(path, "depth file");
  const std::string ext = path.extension().string();
  cv::Mat depth;
  if (ext == ".npy") {
    const NpyArray a = ReadNpy(path);
    if (!(a.ndim() == 2 || (a.ndim() == 3 && a.shape[2] == 1)) || !a.is_numeric())
      THROW_USER_ERROR(path.string(), ": depth must be a numeric [H,W] array, got ",
                       a.describe());
    NpyArray b = a;
    b.shape.resize(2);
    b.mat().convertTo(depth, CV_32F);
  } else if (ext == ".bin") {
    depth = ReadColmapDepthBin(path);
  } else if (ext == ".h5" || ext == ".hdf5") {
    depth = ReadH5Matrix(path, "/depth");
  } else {
    const cv::Mat raw = cv::imread(path.string(), cv::IMREAD_ANYDEPTH | cv::IMREAD_GRAYSCALE);
    if (raw.empty()) THROW_USER_ERROR(path.string(), ": cannot decode depth image");
    if (raw.depth() != CV_16U && raw.depth() != CV_32F)
      THROW_USER_ERROR(path.string(), ": depth image must be 16-bit, got 8-bit");
    raw.convertTo(depth, CV_32F, raw.depth() == CV_16U ? 1.0 / png_depth_scale : 1.0);
  }
  for (int y = 0; y < depth.rows; ++y) {
    float* row = depth.ptr<float>(y);
    for (int x = 0; x < depth.cols; ++x)
      if (!std::isfinite(row[x]) || row[x] < 0.f) row[x] = 0.f;
  }
  return depth;
}

cv::Mat LoadImageRgb(const fs::path& path) {
  CheckFileExists(path, "image");
  const cv::Mat bgr = cv::imread(path.string(), cv::IMREAD_COLOR);
  if (bgr.empty()) THROW_USER_ERROR(path.string(), ": cannot decode image");
  cv::Mat rgb;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  return rgb;
}

void SaveDepthNpy(const fs::path& path, const cv::Mat& depth) {
  THROW_CHECK(depth.type() == CV_32F, "depth must be CV_32F");
  WriteNpy(path, NpyArray::FromMat(depth));
}

}  // namespace traqpoint
