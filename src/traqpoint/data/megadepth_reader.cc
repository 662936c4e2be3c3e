// MegaDepth scene_info .npz (LoFTR layout, non-pickled variant) -> frames and pairs.
#include <Eigen/Dense>

#include "traqpoint/data/npy.h"
#include "traqpoint/data/readers.h"
#include "traqpoint/util/check.h"

namespace traqpoint {
namespace fs = std::filesystem;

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
  if (depths.numel() != n || intr.ndim() != 3 || intr.shape[0] != n || intr.shape[1] != 3 ||
      intr.shape[2] != 3 || poses.ndim() != 3 || poses.shape[0] != n || poses.shape[1] != 4 ||
      poses.shape[2] != 4)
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
    r.K = intr.matrix(i);
    r.cam_from_world = poses.matrix(i);
    frame_of[i] = static_cast<int>(scene.frames.frames.size());
    scene.frames.frames.push_back(r);
  }
  // pair_infos: int [P,2] + overlaps [P], or [P,3] (i, j, overlap).
  if (pair_infos.ndim() != 2 || (pair_infos.shape[1] != 2 && pair_infos.shape[1] != 3) ||
      !pair_infos.is_numeric())
    THROW_USER_ERROR(npz.string(), ": pair_infos must be numeric [P,2] or [P,3], got ",
                     pair_infos.describe());
  const NpyArray* overlaps = info.count("overlaps") ? &info.at("overlaps") : nullptr;
  const int64_t cols = pair_infos.shape[1];
  for (int64_t p = 0; p < pair_infos.shape[0]; ++p) {
    const int64_t i = static_cast<int64_t>(pair_infos.at(p * cols));
    const int64_t j = static_cast<int64_t>(pair_infos.at(p * cols + 1));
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
    if (cols == 3) pp.overlap = pair_infos.at(p * cols + 2);
    else if (overlaps && overlaps->numel() > p) pp.overlap = overlaps->at(p);
    scene.pairs.push_back(pp);
  }
  return scene;
}

}  // namespace traqpoint
