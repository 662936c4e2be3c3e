// Text inputs: pair lists, pairs with ground truth, 4x4 matrices, frames.json, TUM folders
// (rgb.txt, depth.txt, groundtruth.txt) and COLMAP text models (cameras.txt, images.txt,
// points3D.txt). The first byte chooses the reader; for the multi-file ones the rest is
// split at the byte 0x00 into the files.
#include <cstdint>
#include <exception>
#include <filesystem>
#include <string>
#include <vector>

#include "fuzz_util.h"
#include "traqpoint/data/frames.h"
#include "traqpoint/data/readers.h"
#include "traqpoint/features/pipeline.h"

namespace {

std::vector<std::string> Split(const uint8_t* data, size_t size, size_t parts) {
  std::vector<std::string> out(1);
  for (size_t i = 0; i < size; ++i) {
    if (data[i] == 0 && out.size() < parts) {
      out.emplace_back();
    } else {
      out.back().push_back(char(data[i]));
    }
  }
  out.resize(parts);
  return out;
}

void Write(const std::filesystem::path& p, const std::string& s) {
  traqpoint::fuzz::WriteInput(p.filename().string(), reinterpret_cast<const uint8_t*>(s.data()),
                              s.size());
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  namespace fs = std::filesystem;
  using traqpoint::fuzz::ScratchDir;
  const uint8_t* body = data + 1;
  const size_t n = size - 1;
  try {
    switch (data[0] % 6) {
      case 0:
        (void)traqpoint::ReadPairs(traqpoint::fuzz::WriteInput("pairs.txt", body, n));
        break;
      case 1:
        (void)traqpoint::ReadPairsWithGt(traqpoint::fuzz::WriteInput("pairs_gt.txt", body, n),
                                         ScratchDir());
        break;
      case 2:
        (void)traqpoint::ReadMatrix4Text(traqpoint::fuzz::WriteInput("m.txt", body, n));
        break;
      case 3:
        traqpoint::fuzz::WriteInput(traqpoint::kFramesJson, body, n);
        (void)traqpoint::ReadFrameList(ScratchDir());
        break;
      case 4: {
        const auto f = Split(body, n, 3);
        Write(ScratchDir() / "rgb.txt", f[0]);
        Write(ScratchDir() / "depth.txt", f[1]);
        Write(ScratchDir() / "groundtruth.txt", f[2]);
        (void)traqpoint::ReadTum(ScratchDir());
        break;
      }
      default: {
        const auto f = Split(body, n, 3);
        Write(ScratchDir() / "cameras.txt", f[0]);
        Write(ScratchDir() / "images.txt", f[1]);
        Write(ScratchDir() / "points3D.txt", f[2]);
        (void)traqpoint::ReadColmapText(ScratchDir(), ScratchDir());
      }
    }
  } catch (const std::exception&) {
  }
  return 0;
}
