// COLMAP text models (cameras/images/points3D.txt) <-> frames, and COLMAP dense depth maps.
#include <Eigen/Dense>
#include <cstring>
#include <map>
#include <sstream>

#include "traqpoint/data/readers.h"
#include "traqpoint/data/text_table.h"
#include "traqpoint/geometry/pose.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"
#include "traqpoint/util/log.h"

namespace traqpoint {
namespace fs = std::filesystem;
namespace {

struct ColmapCamera {
  int width = 0, height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;  // COLMAP convention (top-left centre at 0.5)
};

// Number of parameters per model and whether fx != fy; distortion terms follow.
bool ParseCameraParams(const std::string& model, const std::vector<double>& p, ColmapCamera* c,
                       bool* distorted) {
  *distorted = false;
  if (model == "SIMPLE_PINHOLE" && p.size() == 3) {
    c->fx = c->fy = p[0], c->cx = p[1], c->cy = p[2];
  } else if (model == "PINHOLE" && p.size() == 4) {
    c->fx = p[0], c->fy = p[1], c->cx = p[2], c->cy = p[3];
  } else if ((model == "SIMPLE_RADIAL" && p.size() == 4) || (model == "RADIAL" && p.size() == 5)) {
    c->fx = c->fy = p[0], c->cx = p[1], c->cy = p[2];
    *distorted = true;
  } else if ((model == "OPENCV" && p.size() == 8) || (model == "FULL_OPENCV" && p.size() == 12)) {
    c->fx = p[0], c->fy = p[1], c->cx = p[2], c->cy = p[3];
    *distorted = true;
  } else {
    return false;
  }
  return true;
}

}  // namespace

cv::Mat ReadColmapDepthBin(const fs::path& path) {
  const std::string data = ReadFile(path);
  // Header "width&height&channels&" then little-endian float32 data.
  size_t pos = 0;
  int dims[3] = {0, 0, 0};
  for (int k = 0; k < 3; ++k) {
    const size_t amp = data.find('&', pos);
    if (amp == std::string::npos || amp - pos > 12)
      THROW_USER_ERROR(path.string(), ": not a COLMAP depth map (bad header)");
    try {
      dims[k] = std::stoi(data.substr(pos, amp - pos));
    } catch (...) {
      THROW_USER_ERROR(path.string(), ": not a COLMAP depth map (bad header)");
    }
    pos = amp + 1;
  }
  if (dims[0] <= 0 || dims[1] <= 0 || dims[2] != 1)
    THROW_USER_ERROR(path.string(), ": COLMAP depth map must be w&h&1&, got ", dims[0], "&",
                     dims[1], "&", dims[2]);
  const size_t need = static_cast<size_t>(dims[0]) * dims[1] * 4;
  if (data.size() < pos + need)
    THROW_USER_ERROR(path.string(), ": truncated COLMAP depth map");
  cv::Mat m(dims[1], dims[0], CV_32F);
  std::memcpy(m.data, data.data() + pos, need);
  return m;
}

ColmapModel ReadColmapText(const fs::path& model_dir, const fs::path& image_dir,
                           const fs::path& depth_dir) {
  const fs::path cam_file = model_dir / "cameras.txt";
  const fs::path img_file = model_dir / "images.txt";
  const fs::path pts_file = model_dir / "points3D.txt";
  std::map<long, ColmapCamera> cameras;
  bool warned = false;
  for (const auto& row : ReadTextRows(cam_file)) {
    if (row.tokens.size() < 5)
      THROW_USER_ERROR(cam_file.string(), ":", row.line, ": expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS");
    ColmapCamera c;
    constexpr int64_t kMaxId = int64_t(1) << 40, kMaxSide = int64_t(1) << 20;
    const long id = static_cast<long>(ParseInteger(row.tokens[0], cam_file, row.line, 0, kMaxId));
    c.width = static_cast<int>(ParseInteger(row.tokens[2], cam_file, row.line, 1, kMaxSide));
    c.height = static_cast<int>(ParseInteger(row.tokens[3], cam_file, row.line, 1, kMaxSide));
    std::vector<double> p;
    for (size_t k = 4; k < row.tokens.size(); ++k) p.push_back(ParseNumber(row.tokens[k], cam_file, row.line));
    bool distorted = false;
    if (!ParseCameraParams(row.tokens[1], p, &c, &distorted))
      THROW_USER_ERROR(cam_file.string(), ":", row.line, ": unsupported camera model ",
                       row.tokens[1], " with ", p.size(), " parameters");
    if (distorted && !warned) {
      LogWarn(cam_file.string() + ": distortion parameters ignored (undistort the images first)");
      warned = true;
    }
    cameras[id] = c;
  }
  ColmapModel model;
  model.frames.root = image_dir;
  model.frames.name = model_dir.filename().string();
  // images.txt alternates a pose line and a 2-D points line, which may be empty: the line
  // right after a pose line is its points line.
  const auto rows = ReadTextRows(img_file);
  int points_line = -1;  // raw line number of the current image's 2-D points line
  for (size_t k = 0; k < rows.size(); ++k) {
    const auto& row = rows[k];
    if (row.line == points_line) continue;
    if (row.tokens.size() != 10)
      THROW_USER_ERROR(img_file.string(), ":", row.line,
                       ": expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME (10 columns), got ",
                       row.tokens.size());
    points_line = row.line + 1;
    std::vector<double> v;
    for (int i = 1; i < 9; ++i) v.push_back(ParseNumber(row.tokens[i], img_file, row.line));
    const long cam_id = static_cast<long>(
        CheckedInteger(v[7], img_file, row.line, 0, int64_t(1) << 40, "CAMERA_ID"));
    const auto cit = cameras.find(cam_id);
    if (cit == cameras.end())
      THROW_USER_ERROR(img_file.string(), ":", row.line, ": unknown camera id ", cam_id);
    const ColmapCamera& c = cit->second;
    FrameRecord r;
    r.name = row.tokens[9];
    r.image = image_dir / row.tokens[9];
    r.width = c.width;
    r.height = c.height;
    r.K << c.fx, 0, c.cx - 0.5, 0, c.fy, c.cy - 0.5, 0, 0, 1;
    const Eigen::Quaterniond q(v[0], v[1], v[2], v[3]);
    r.cam_from_world = Rigid3d::FromQuaternion(q, {v[4], v[5], v[6]}).Matrix();
    if (!depth_dir.empty()) {
      for (const fs::path& cand :
           {depth_dir / (row.tokens[9] + ".geometric.bin"),
            depth_dir / (row.tokens[9] + ".photometric.bin"),
            depth_dir / fs::path(row.tokens[9]).replace_extension(".npy")}) {
        if (fs::exists(cand)) {
          r.depth = cand;
          break;
        }
      }
    }
    model.frames.frames.push_back(r);
  }
  if (fs::exists(pts_file)) {
    for (const auto& row : ReadTextRows(pts_file)) {
      if (row.tokens.size() < 8 || (row.tokens.size() - 8) % 2 != 0)
        THROW_USER_ERROR(pts_file.string(), ":", row.line,
                         ": expected POINT3D_ID X Y Z R G B ERROR TRACK[]");
      ColmapPoint p;
      p.id = ParseInteger(row.tokens[0], pts_file, row.line, 0, int64_t(1) << 53);
      for (int i = 0; i < 3; ++i) {
        p.xyz[i] = ParseNumber(row.tokens[1 + i], pts_file, row.line);
        p.rgb[i] = static_cast<int>(ParseInteger(row.tokens[4 + i], pts_file, row.line, 0, 255));
      }
      p.error = ParseNumber(row.tokens[7], pts_file, row.line);
      p.track_length = static_cast<int>((row.tokens.size() - 8) / 2);
      model.points.push_back(p);
    }
  }
  return model;
}

void WriteColmapText(const fs::path& model_dir, const FrameList& frames, const fs::path& image_dir,
                     const std::vector<ColmapPoint>& points) {
  std::ostringstream cams, imgs, pts;
  cams.precision(17);
  imgs.precision(17);
  pts.precision(17);
  cams << "# Camera list with one line of data per camera:\n"
          "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n";
  imgs << "# Image list with two lines of data per image:\n"
          "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
          "#   POINTS2D[] as (X, Y, POINT3D_ID)\n";
  pts << "# 3D point list with one line of data per point:\n"
         "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n";
  int id = 1;
  for (const auto& f : frames.frames) {
    cams << id << " PINHOLE " << f.width << ' ' << f.height << ' ' << f.K(0, 0) << ' '
         << f.K(1, 1) << ' ' << f.K(0, 2) + 0.5 << ' ' << f.K(1, 2) + 0.5 << '\n';
    const Rigid3d T = Rigid3d::FromMatrix(f.cam_from_world);
    Eigen::Quaterniond q(T.R);
    q.normalize();
    const std::string name = f.image.is_absolute() ? fs::relative(f.image, image_dir).generic_string()
                                                   : f.image.generic_string();
    imgs << id << ' ' << q.w() << ' ' << q.x() << ' ' << q.y() << ' ' << q.z() << ' ' << T.t.x()
         << ' ' << T.t.y() << ' ' << T.t.z() << ' ' << id << ' ' << name << "\n\n";
    ++id;
  }
  for (const auto& p : points)
    pts << p.id << ' ' << p.xyz.x() << ' ' << p.xyz.y() << ' ' << p.xyz.z() << ' ' << p.rgb.x()
        << ' ' << p.rgb.y() << ' ' << p.rgb.z() << ' ' << p.error << '\n';
  fs::create_directories(model_dir);
  WriteTextAtomically(model_dir / "cameras.txt", cams.str());
  WriteTextAtomically(model_dir / "images.txt", imgs.str());
  WriteTextAtomically(model_dir / "points3D.txt", pts.str());
}

}  // namespace traqpoint
