// "Pairs with GT" text files and ScanNet-1500 (LoFTR test.npz + intrinsics.npz + pose files).
#include <Eigen/Dense>
#include <cstdio>
#include <sstream>

#include "traqpoint/data/npy.h"
#include "traqpoint/data/readers.h"
#include "traqpoint/data/text_table.h"
#include "traqpoint/geometry/pose.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"

namespace traqpoint {
namespace fs = std::filesystem;

std::vector<PosePair> ReadPairsWithGt(const fs::path& pairs_file, const fs::path& image_dir) {
  std::vector<PosePair> pairs;
  for (const auto& row : ReadTextRows(pairs_file)) {
    if (row.tokens.size() != 38)
      THROW_USER_ERROR(pairs_file.string(), ":", row.line,
                       ": expected 38 tokens (name0 name1 rot0 rot1 K0(9) K1(9) T_0to1(16)), got ",
                       row.tokens.size());
    std::vector<double> v;
    for (size_t k = 2; k < 38; ++k) v.push_back(ParseNumber(row.tokens[k], pairs_file, row.line));
    PosePair p;
    p.image0 = image_dir / row.tokens[0];
    p.image1 = image_dir / row.tokens[1];
    p.rot0 = static_cast<int>(CheckedInteger(v[0], pairs_file, row.line, 0, 3, "rot0"));
    p.rot1 = static_cast<int>(CheckedInteger(v[1], pairs_file, row.line, 0, 3, "rot1"));
    for (int i = 0; i < 9; ++i) {
      p.K0(i / 3, i % 3) = v[2 + i];
      p.K1(i / 3, i % 3) = v[11 + i];
    }
    for (int i = 0; i < 16; ++i) p.T_0to1(i / 4, i % 4) = v[20 + i];
    pairs.push_back(p);
  }
  return pairs;
}

void WritePairsWithGt(const fs::path& pairs_file, const std::vector<PosePair>& pairs,
                      const fs::path& image_dir) {
  std::ostringstream os;
  os.precision(17);
  for (const auto& p : pairs) {
    os << fs::relative(p.image0, image_dir).generic_string() << ' '
       << fs::relative(p.image1, image_dir).generic_string() << ' ' << p.rot0 << ' ' << p.rot1;
    for (int i = 0; i < 9; ++i) os << ' ' << p.K0(i / 3, i % 3);
    for (int i = 0; i < 9; ++i) os << ' ' << p.K1(i / 3, i % 3);
    for (int i = 0; i < 16; ++i) os << ' ' << p.T_0to1(i / 4, i % 4);
    os << '\n';
  }
  WriteTextAtomically(pairs_file, os.str());
}

Eigen::Matrix4d ReadMatrix4Text(const fs::path& path) {
  const auto rows = ReadNumberRows(path, 4);
  if (rows.size() != 4)
    THROW_USER_ERROR(path.string(), ": expected 4 rows of 4 numbers, got ", rows.size(), " rows");
  Eigen::Matrix4d m;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = rows[r][c];
  return m;
}

std::vector<PosePair> ReadScanNet1500(const fs::path& root, const fs::path& test_npz,
                                      const fs::path& intrinsics_npz) {
  const auto test = ReadNpz(test_npz);
  const auto intr = ReadNpz(intrinsics_npz);
  const NpyArray& names = NpzGet(test, "name", test_npz);
  if (names.ndim() != 2 || names.shape[1] != 4 || !names.is_numeric())
    THROW_USER_ERROR(test_npz.string(), ": 'name' must be a numeric [N,4] array, got ",
                     names.describe());
  const NpyArray* rel = test.count("rel_pose") ? &test.at("rel_pose") : nullptr;
  const auto ids = names.as<int64_t>();
  std::vector<PosePair> pairs;
  for (int64_t i = 0; i < names.shape[0]; ++i) {
    char scene[32];
    if (ids[4 * i] < 0 || ids[4 * i] > 9999 || ids[4 * i + 1] < 0 || ids[4 * i + 1] > 99)
      THROW_USER_ERROR(test_npz.string(), ": 'name' row ", i, " has scene ids ", ids[4 * i], ", ",
                       ids[4 * i + 1], " outside ScanNet's scene0000_00 .. scene9999_99");
    std::snprintf(scene, sizeof(scene), "scene%04d_%02d", static_cast<int>(ids[4 * i]),
                  static_cast<int>(ids[4 * i + 1]));
    const auto it = intr.find(scene);
    if (it == intr.end())
      THROW_USER_ERROR(intrinsics_npz.string(), ": no intrinsics for ", scene);
    if (it->second.numel() != 9 || !it->second.is_numeric())
      THROW_USER_ERROR(intrinsics_npz.string(), ": ", scene, " is not a 3x3 matrix");
    const auto kv = it->second.as<double>();
    Eigen::Matrix3d K;
    for (int k = 0; k < 9; ++k) K(k / 3, k % 3) = kv[k];
    PosePair p;
    const fs::path dir = root / scene;
    const std::string f0 = std::to_string(ids[4 * i + 2]), f1 = std::to_string(ids[4 * i + 3]);
    p.image0 = dir / "color" / (f0 + ".jpg");
    p.image1 = dir / "color" / (f1 + ".jpg");
    p.depth0 = dir / "depth" / (f0 + ".png");
    p.depth1 = dir / "depth" / (f1 + ".png");
    p.K0 = p.K1 = K;
    if (rel) {
      const Eigen::MatrixXd m = rel->matrix(i);
      p.T_0to1.topRows(3) = m.topRows(3);
    } else {
      // Pose files are camera-to-world: T_0to1 = inv(c2w_1) * c2w_0.
      const Eigen::Matrix4d c2w0 = ReadMatrix4Text(dir / "pose" / (f0 + ".txt"));
      const Eigen::Matrix4d c2w1 = ReadMatrix4Text(dir / "pose" / (f1 + ".txt"));
      p.T_0to1 = c2w1.inverse() * c2w0;
    }
    pairs.push_back(p);
  }
  return pairs;
}

}  // namespace traqpoint
