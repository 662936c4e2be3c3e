// MegaDepth scene_info .npz (LoFTR/RDD layout) -> frames and pairs. The real files hold NumPy
// object arrays (None for unregistered images; pair_infos of ((i, j), overlap, matches)),
// read through data/pickle.h; fixed-width string / numeric variants are read as well.
#include <Eigen/Dense>

#include "traqpoint/data/npy.h"
#include "traqpoint/data/pickle.h"
#include "traqpoint/data/readers.h"
#include "traqpoint/util/check.h"

namespace traqpoint {
namespace fs = std::filesystem;
namespace {

// Entry i of intrinsics/poses: [N,R,C] numeric, or an object array of R x C arrays / None.
// Returns false for None.
bool EntryMatrix(const NpyArray& a, int64_t i, int rows, int cols, const char* key,
                 const fs::path& npz, Eigen::MatrixXd* out) {
  if (!a.is_object()) {
    *out = a.matrix(i);
    return true;
  }
  const auto& o = a.objects.at(static_cast<size_t>(i));
  if (!o || o->is_none()) return false;
  const NpyArray* held = AsNpyArray(o);
  if (!held || !held->is_numeric() || held->numel() != rows * cols)
    THROW_USER_ERROR(npz.string(), ": ", key, "[", i, "] is a ", o->TypeName(), ", not ", rows,
                     "x", cols);
  NpyArray m = *held;
  m.shape = {rows, cols};
  *out = m.matrix();
  return true;
}

}  // namespace

MegaDepthScene ReadMegaDepthSceneInfo(const fs::path& npz, const fs::path& image_root,
                                      const fs::path& depth_root) {
  const auto info = ReadNpz(npz);
  const NpyArray& images = NpzGet(info, "image_paths", npz);
  const NpyArray& depths = NpzGet(info, "depth_paths", npz);
  const NpyArray& intr = NpzGet(info, "intrinsics", npz);
  const NpyArray& poses = NpzGet(info, "poses", npz);
  const NpyArray& pair_infos = NpzGet(info, "pair_infos", npz);
  if (images.is_numeric() || depths.is_numeric())
    THROW_USER_ERROR(npz.string(), ": image_paths/depth_paths must be string arrays");
  const int64_t n = images.numel();
  const bool bad_intr = intr.is_object() ? intr.numel() != n
                                         : (intr.ndim() != 3 || intr.shape[0] != n ||
                                            intr.shape[1] != 3 || intr.shape[2] != 3);
  const bool bad_poses = poses.is_object() ? poses.numel() != n
                                           : (poses.ndim() != 3 || poses.shape[0] != n ||
                                              poses.shape[1] != 4 || poses.shape[2] != 4);
  if (depths.numel() != n || bad_intr || bad_poses)
    THROW_USER_ERROR(npz.string(), ": inconsistent shapes: image_paths ", images.describe(),
                     ", depth_paths ", depths.describe(), ", intrinsics ", intr.describe(),
                     ", poses ", poses.describe());
  const auto image_names = images.strings();
  const auto depth_names = depths.strings();
  MegaDepthScene scene;
  scene.frames.root = image_root;
  scene.frames.name = npz.stem().string();
  std::vector<int> frame_of(n, -1);  // entry index -> frame index (entries may be empty)
  for (int64_t i = 0; i < n; ++i) {
    if (image_names[i].empty()) continue;
    FrameRecord r;
    r.name = fs::path(image_names[i]).stem().string();
    r.image = image_root / image_names[i];
    if (!depth_names[i].empty()) r.depth = depth_root / depth_names[i];
    Eigen::MatrixXd K, T;
    if (!EntryMatrix(intr, i, 3, 3, "intrinsics", npz, &K) ||
        !EntryMatrix(poses, i, 4, 4, "poses", npz, &T))
      THROW_USER_ERROR(npz.string(), ": image ", image_names[i], " (entry ", i,
                       ") has no intrinsics or pose");
    r.K = K;
    r.cam_from_world = T;
    frame_of[i] = static_cast<int>(scene.frames.frames.size());
    scene.frames.frames.push_back(r);
  }
  // pair_infos: objects ((i, j), overlap, central_matches) as in the real files, or numeric
  // int [P,2] + overlaps [P], or [P,3] (i, j, overlap).
  struct Row {
    int64_t i, j;
    double overlap;
  };
  std::vector<Row> rows;
  if (pair_infos.is_object()) {
    for (int64_t p = 0; p < pair_infos.numel(); ++p) {
      const auto& o = pair_infos.objects[p];
      const bool ok = o && o->kind == PyValue::Kind::kTuple && o->items.size() >= 2 &&
                      o->items[0]->kind == PyValue::Kind::kTuple &&
                      o->items[0]->items.size() == 2;
      if (!ok)
        THROW_USER_ERROR(npz.string(), ": pair_infos[", p, "] is a ",
                         o ? o->TypeName() : std::string("null"),
                         ", not ((i, j), overlap, matches)");
      rows.push_back({static_cast<int64_t>(PyNumber(o->items[0]->items[0])),
                      static_cast<int64_t>(PyNumber(o->items[0]->items[1])),
                      PyNumber(o->items[1])});
    }
  } else {
    if (pair_infos.ndim() != 2 || (pair_infos.shape[1] != 2 && pair_infos.shape[1] != 3) ||
        !pair_infos.is_numeric())
      THROW_USER_ERROR(npz.string(), ": pair_infos must be numeric [P,2] or [P,3], got ",
                       pair_infos.describe());
    const NpyArray* overlaps = info.count("overlaps") ? &info.at("overlaps") : nullptr;
    const int64_t cols = pair_infos.shape[1];
    for (int64_t p = 0; p < pair_infos.shape[0]; ++p) {
      double ov = -1;
      if (cols == 3) ov = pair_infos.at(p * cols + 2);
      else if (overlaps && overlaps->numel() > p) ov = overlaps->at(p);
      rows.push_back({static_cast<int64_t>(pair_infos.at(p * cols)),
                      static_cast<int64_t>(pair_infos.at(p * cols + 1)), ov});
    }
  }
  for (size_t p = 0; p < rows.size(); ++p) {
    const int64_t i = rows[p].i, j = rows[p].j;
    if (i < 0 || j < 0 || i >= n || j >= n || frame_of[i] < 0 || frame_of[j] < 0)
      THROW_USER_ERROR(npz.string(), ": pair_infos row ", p, " refers to missing entries ", i,
                       ", ", j);
    const FrameRecord& a = scene.frames.frames[frame_of[i]];
    const FrameRecord& b = scene.frames.frames[frame_of[j]];
    PosePair pp;
    pp.image0 = a.image;
    pp.image1 = b.image;
    pp.depth0 = a.depth;
    pp.depth1 = b.depth;
    pp.K0 = a.K;
    pp.K1 = b.K;
    pp.T_0to1 = b.cam_from_world * a.cam_from_world.inverse();
    pp.overlap = rows[p].overlap;
    scene.pairs.push_back(pp);
  }
  return scene;
}

}  // namespace traqpoint
