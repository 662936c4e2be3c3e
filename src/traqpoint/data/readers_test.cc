// Tests of the dataset readers on fixture files written here (no dependency on real data).
#include "traqpoint/data/readers.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <sstream>

#include "traqpoint/data/h5.h"
#include "traqpoint/data/npy.h"
#include "traqpoint/data/text_table.h"
#include "traqpoint/geometry/pose.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"

namespace traqpoint {
namespace {
namespace fs = std::filesystem;

fs::path TempDir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("traqpoint_readers_test_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

template <typename F>
void ExpectErrorContaining(F fn, const std::vector<std::string>& needles) {
  try {
    fn();
    FAIL() << "no error thrown";
  } catch (const Error& e) {
    for (const auto& n : needles)
      EXPECT_NE(std::string(e.what()).find(n), std::string::npos)
          << "message '" << e.what() << "' lacks '" << n << "'";
  }
}

Rigid3d RandomPose(std::mt19937& rng) {
  std::normal_distribution<double> n(0, 1);
  const Eigen::Vector3d axis(n(rng), n(rng), n(rng));
  return {Eigen::AngleAxisd(0.3 * n(rng), axis.normalized()).toRotationMatrix(),
          Eigen::Vector3d(n(rng), n(rng), n(rng))};
}

std::string Row(const Eigen::MatrixXd& m, int rows) {
  std::ostringstream os;
  os.precision(17);
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < m.cols(); ++c) os << (r || c ? " " : "") << m(r, c);
  return os.str();
}

void WriteImage(const fs::path& p, int w = 8, int h = 6) {
  fs::create_directories(p.parent_path());
  cv::imwrite(p.string(), cv::Mat(h, w, CV_8UC3, cv::Scalar(1, 2, 3)));
}

TEST(PairsWithGt, ReadsAndRoundTripsAndNamesBadLine) {
  const fs::path dir = TempDir("pairs");
  PosePair p;
  p.image0 = dir / "a.jpg";
  p.image1 = dir / "b.jpg";
  p.rot1 = 1;
  p.K0 << 100, 0, 50, 0, 101, 40, 0, 0, 1;
  p.K1 = p.K0 * 2;
  p.K1(2, 2) = 1;
  std::mt19937 rng(1);
  p.T_0to1 = RandomPose(rng).Matrix();
  WritePairsWithGt(dir / "pairs.txt", {p, p}, dir);
  const auto back = ReadPairsWithGt(dir / "pairs.txt", dir);
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[1].image1, dir / "b.jpg");
  EXPECT_EQ(back[0].rot1, 1);
  EXPECT_LT((back[0].K1 - p.K1).norm(), 1e-12);
  EXPECT_LT((back[0].T_0to1 - p.T_0to1).norm(), 1e-12);
  std::string text = ReadFile(dir / "pairs.txt");
  text += "a.jpg b.jpg 0 0 1 2 3\n";
  WriteTextAtomically(dir / "pairs.txt", text);
  ExpectErrorContaining([&] { ReadPairsWithGt(dir / "pairs.txt", dir); },
                        {"pairs.txt:3", "38 tokens", "got 7"});
}

TEST(MegaDepth, ReadsNonPickledSceneInfo) {
  const fs::path dir = TempDir("megadepth");
  std::mt19937 rng(2);
  const Rigid3d a = RandomPose(rng), b = RandomPose(rng);
  std::map<std::string, NpyArray> npz;
  npz["image_paths"] = NpyArray::FromStrings({"Undistorted_SfM/0015/images/x.jpg", "",
                                              "Undistorted_SfM/0015/images/y.jpg"});
  npz["depth_paths"] = NpyArray::FromStrings({"depths/x.h5", "", "depths/y.h5"});
  std::vector<double> K = {500, 0, 320, 0, 500, 240, 0, 0, 1};
  std::vector<double> Ks;
  for (int i = 0; i < 3; ++i) Ks.insert(Ks.end(), K.begin(), K.end());
  npz["intrinsics"] = NpyArray::FromDoubles(Ks, {3, 3, 3});
  std::vector<double> poses;
  for (const Rigid3d& T : {a, Rigid3d(), b})
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) poses.push_back(T.Matrix()(r, c));
  npz["poses"] = NpyArray::FromDoubles(poses, {3, 4, 4});
  npz["pair_infos"] = NpyArray::FromDoubles({0, 2, 0.35}, {1, 3});
  WriteNpz(dir / "0015_0.1_0.3.npz", npz, true);
  const MegaDepthScene s = ReadMegaDepthSceneInfo(dir / "0015_0.1_0.3.npz", dir, dir / "d");
  ASSERT_EQ(s.frames.frames.size(), 2u);
  EXPECT_EQ(s.frames.frames[1].name, "y");
  EXPECT_EQ(s.frames.frames[1].depth, dir / "d" / "depths/y.h5");
  ASSERT_EQ(s.pairs.size(), 1u);
  EXPECT_NEAR(s.pairs[0].overlap, 0.35, 1e-12);
  EXPECT_LT((s.pairs[0].T_0to1 - Relative(a, b).Matrix()).norm(), 1e-9);
  // The depth .h5 the scene points to is read through LoadDepthMap.
  fs::create_directories(dir / "d" / "depths");
  WriteH5Matrix(dir / "d" / "depths/y.h5", cv::Mat(4, 5, CV_32F, cv::Scalar(3.f)));
  EXPECT_FLOAT_EQ(LoadDepthMap(s.frames.frames[1].depth).at<float>(3, 4), 3.f);
  ExpectErrorContaining([&] { LoadDepthMap(s.frames.frames[0].depth); }, {"x.h5", "not found"});
  // A pickled-object layout gets an explanation.
  npz.erase("pair_infos");
  WriteNpz(dir / "bad.npz", npz);
  ExpectErrorContaining([&] { ReadMegaDepthSceneInfo(dir / "bad.npz", dir, dir); },
                        {"bad.npz", "pair_infos"});
}

// The real LoFTR/RDD scene_info files are object arrays (pickles): the committed fixture was
// written by numpy (tests/fixtures/npz/make_megadepth_fixture.py) with None entries, numpy
// scalars and nested arrays, as those files have.
TEST(MegaDepth, ReadsThePickledSceneInfoLayout) {
  const fs::path npz = fs::path(TRAQPOINT_SOURCE_DIR) / "tests/fixtures/npz" /
                       "megadepth_scene_info_pickled.npz";
  const auto raw = ReadNpz(npz);
  ASSERT_TRUE(raw.at("image_paths").is_object());
  EXPECT_EQ(raw.at("image_paths").numel(), 5);
  const MegaDepthScene s = ReadMegaDepthSceneInfo(npz, "/mega", "/mega/depth");
  ASSERT_EQ(s.frames.frames.size(), 3u);  // entries 1 and 3 are None
  EXPECT_EQ(s.frames.frames[1].name, "0002");
  EXPECT_EQ(s.frames.frames[1].image, fs::path("/mega/Undistorted_SfM/0015/images/0002.jpg"));
  EXPECT_EQ(s.frames.frames[1].depth,
            fs::path("/mega/depth/phoenix/S6/zl548/MegaDepth_v1/0015/dense0/depths/0002.h5"));
  EXPECT_DOUBLE_EQ(s.frames.frames[1].K(0, 0), 502.0);
  EXPECT_DOUBLE_EQ(s.frames.frames[2].K(1, 1), 514.0);
  EXPECT_DOUBLE_EQ(s.frames.frames[2].cam_from_world(0, 3), 0.4);
  EXPECT_NEAR(s.frames.frames[1].cam_from_world(0, 2), std::sin(0.2), 1e-15);
  ASSERT_EQ(s.pairs.size(), 3u);
  EXPECT_DOUBLE_EQ(s.pairs[0].overlap, 0.45);   // numpy float64 scalar
  EXPECT_DOUBLE_EQ(s.pairs[1].overlap, 0.31);   // Python float, numpy int64 indices
  EXPECT_DOUBLE_EQ(s.pairs[2].overlap, 0.125);  // numpy float32 scalar
  EXPECT_EQ(s.pairs[1].image0.filename(), "0002.jpg");
  EXPECT_EQ(s.pairs[1].image1.filename(), "0004.jpg");
  const Eigen::Matrix4d T0 = s.frames.frames[0].cam_from_world, T2 = s.frames.frames[2].cam_from_world;
  EXPECT_LT((s.pairs[2].T_0to1 - T2 * T0.inverse()).norm(), 1e-12);
  // A truncated pickle and an unknown global name the file.
  auto object_npy = [](const std::string& pickle) {
    std::string header = "{'descr': '|O', 'fortran_order': False, 'shape': (1,), }";
    while ((10 + header.size() + 1) % 64) header += ' ';
    header += '\n';
    std::string npy = std::string("\x93NUMPY\x01\x00", 8);
    npy += static_cast<char>(header.size() & 0xff);
    npy += static_cast<char>(header.size() >> 8);
    return npy + header + pickle;
  };
  ExpectErrorContaining(
      [&] { ParseNpy(object_npy("\x80\x03" "cnumpy.core.multiarray\n_reconstruct\n"), "cut.npy"); },
      {"cut.npy", "truncated"});
  ExpectErrorContaining(
      [&] { ParseNpy(object_npy("\x80\x03" "cos\nsystem\n)R."), "evil.npy"); },
      {"evil.npy", "unsupported Python global 'os.system'"});
}

TEST(ScanNet, ReadsTestNpzIntrinsicsAndPoseFiles) {
  const fs::path dir = TempDir("scannet");
  std::mt19937 rng(3);
  const Rigid3d c2w0 = RandomPose(rng), c2w1 = RandomPose(rng);
  const fs::path scene = dir / "scans_test" / "scene0707_00";
  fs::create_directories(scene / "pose");
  WriteTextAtomically(scene / "pose" / "15.txt", Row(c2w0.Matrix().row(0), 1) + "\n" +
                                                      Row(c2w0.Matrix().row(1), 1) + "\n" +
                                                      Row(c2w0.Matrix().row(2), 1) + "\n0 0 0 1\n");
  WriteTextAtomically(scene / "pose" / "585.txt", Row(c2w1.Matrix().row(0), 1) + "\n" +
                                                       Row(c2w1.Matrix().row(1), 1) + "\n" +
                                                       Row(c2w1.Matrix().row(2), 1) + "\n0 0 0 1\n");
  WriteNpz(dir / "test.npz", {{"name", NpyArray::FromInt64({707, 0, 15, 585}, {1, 4})}});
  WriteNpz(dir / "intrinsics.npz",
           {{"scene0707_00", NpyArray::FromDoubles({577.6, 0, 318.9, 0, 578.7, 242.7, 0, 0, 1},
                                                   {3, 3})}});
  const auto pairs = ReadScanNet1500(dir / "scans_test", dir / "test.npz", dir / "intrinsics.npz");
  ASSERT_EQ(pairs.size(), 1u);
  EXPECT_EQ(pairs[0].image1, scene / "color" / "585.jpg");
  EXPECT_EQ(pairs[0].depth0, scene / "depth" / "15.png");
  EXPECT_NEAR(pairs[0].K0(1, 2), 242.7, 1e-12);
  const Rigid3d T = Relative(c2w0.Inverse(), c2w1.Inverse());
  EXPECT_LT((pairs[0].T_0to1 - T.Matrix()).norm(), 1e-9);
  // A pose file with a wrong column count names the file and the line.
  WriteTextAtomically(scene / "pose" / "585.txt", "1 0 0 0\n0 1 0\n0 0 1 0\n0 0 0 1\n");
  ExpectErrorContaining(
      [&] { ReadScanNet1500(dir / "scans_test", dir / "test.npz", dir / "intrinsics.npz"); },
      {"585.txt:2", "expected 4 numbers, got 3"});
}

TEST(Kitti, ReadsPosesCalibAndIntrinsicFlags) {
  const fs::path dir = TempDir("kitti");
  const fs::path img = dir / "sequences" / "00" / "image_0";
  for (int i : {0, 1, 2}) {
    char name[16];
    std::snprintf(name, sizeof(name), "%06d.png", i);
    WriteImage(img / name, 12, 5);
  }
  std::mt19937 rng(4);
  std::vector<Rigid3d> c2w;
  std::string poses;
  for (int i = 0; i < 3; ++i) {
    c2w.push_back(RandomPose(rng));
    poses += Row(c2w.back().Matrix(), 3) + "\n";
  }
  fs::create_directories(dir / "poses");
  WriteTextAtomically(dir / "poses" / "00.txt", poses);
  WriteTextAtomically(dir / "sequences" / "00" / "calib.txt",
                      "P0: 718.856 0 607.1928 0 0 718.856 185.2157 0 0 0 1 0\n"
                      "P1: 718.856 0 607.1928 -386.1448 0 718.856 185.2157 0 0 0 1 0\n");
  const FrameList f = ReadKitti(KittiOdometryLayout(dir, "00"));
  ASSERT_EQ(f.frames.size(), 3u);
  EXPECT_EQ(f.frames[2].name, "000002");
  EXPECT_EQ(f.frames[0].width, 12);
  EXPECT_NEAR(f.frames[1].K(0, 2), 607.1928, 1e-12);
  EXPECT_LT((f.frames[2].cam_from_world - c2w[2].Inverse().Matrix()).norm(), 1e-9);
  KittiOptions flags;
  flags.image_dir = img;
  flags.poses_file = dir / "poses" / "00.txt";
  flags.fx = flags.fy = 700;
  flags.cx = 600;
  flags.cy = 180;
  EXPECT_NEAR(ReadKitti(flags).frames[0].K(1, 2), 180, 1e-12);
  WriteTextAtomically(dir / "poses" / "00.txt", poses + "1 2 3\n");
  ExpectErrorContaining([&] { ReadKitti(KittiOdometryLayout(dir, "00")); },
                        {"00.txt:4", "expected 12 numbers, got 3"});
  ExpectErrorContaining([&] { ReadKitti(KittiOdometryLayout(dir, "01")); }, {"01"});
}

TEST(Tum, AssociatesTimestampsAndReadsDepthScale) {
  const fs::path dir = TempDir("rgbd_dataset_freiburg2_desk");
  WriteTextAtomically(dir / "rgb.txt",
                      "# color images\n1.000 rgb/1.000.png\n1.100 rgb/1.100.png\n"
                      "1.200 rgb/1.200.png\n");
  // Depth for the 3rd frame is 0.03 s away: beyond the 0.02 s association window.
  WriteTextAtomically(dir / "depth.txt", "1.005 depth/1.005.png\n1.110 depth/1.110.png\n"
                                         "1.230 depth/1.230.png\n");
  std::mt19937 rng(5);
  const Rigid3d c2w = RandomPose(rng);
  const Eigen::Quaterniond q(c2w.R);
  std::ostringstream gt;
  gt.precision(17);
  for (double t : {0.999, 1.101, 1.199})
    gt << t << ' ' << c2w.t.x() << ' ' << c2w.t.y() << ' ' << c2w.t.z() << ' ' << q.x() << ' '
       << q.y() << ' ' << q.z() << ' ' << q.w() << '\n';
  WriteTextAtomically(dir / "groundtruth.txt", gt.str());
  fs::create_directories(dir / "depth");
  cv::imwrite((dir / "depth" / "1.110.png").string(), cv::Mat(4, 4, CV_16U, cv::Scalar(10000)));
  const FrameList f = ReadTum(dir);
  ASSERT_EQ(f.frames.size(), 2u);
  EXPECT_EQ(f.frames[1].depth, dir / "depth/1.110.png");
  EXPECT_NEAR(f.frames[0].K(0, 0), 520.9, 1e-12);  // freiburg2 from the folder name
  EXPECT_LT((f.frames[0].cam_from_world - c2w.Inverse().Matrix()).norm(), 1e-9);
  EXPECT_FLOAT_EQ(LoadDepthMap(f.frames[1].depth, f.png_depth_scale).at<float>(0, 0), 2.f);
  WriteTextAtomically(dir / "groundtruth.txt", "1.0 0 0 0 0 0 0\n");
  ExpectErrorContaining([&] { ReadTum(dir); }, {"groundtruth.txt:1", "expected 8"});
}

// Found by fuzz_text (UBSan): a width of 6e+41 was cast to int. Integer fields are now
// range-checked and the error names the file and line.
TEST(Colmap, OutOfRangeIntegersAreErrorsNotUndefinedBehaviour) {
  const fs::path dir = fs::temp_directory_path() / "traqpoint_colmap_ints";
  fs::remove_all(dir);
  fs::create_directories(dir);
  WriteTextAtomically(dir / "images.txt", "");
  WriteTextAtomically(dir / "points3D.txt", "");
  for (const std::string cams : {"1 PINHOLE 6e41 480 500 500 320 240\n",
                                 "1 PINHOLE 640.5 480 500 500 320 240\n",
                                 "-1e300 PINHOLE 640 480 500 500 320 240\n"}) {
    WriteTextAtomically(dir / "cameras.txt", "# c\n" + cams);
    try {
      ReadColmapText(dir, dir);
      FAIL() << cams;
    } catch (const std::exception& e) {
      EXPECT_NE(std::string(e.what()).find("cameras.txt:2"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("must be an integer"), std::string::npos) << e.what();
    }
  }
  fs::remove_all(dir);
}

TEST(Colmap, WriteReadRoundTripWithDepth) {
  const fs::path dir = TempDir("colmap");
  std::mt19937 rng(6);
  FrameList frames;
  frames.root = dir / "images";
  for (int i = 0; i < 2; ++i) {
    FrameRecord r;
    r.name = "im" + std::to_string(i) + ".png";
    r.image = dir / "images" / r.name;
    r.width = 64;
    r.height = 48;
    r.K << 50 + i, 0, 31.5, 0, 52, 23.5, 0, 0, 1;
    r.cam_from_world = RandomPose(rng).Matrix();
    frames.frames.push_back(r);
  }
  ColmapPoint pt;
  pt.id = 7;
  pt.xyz = {1, 2, 3};
  WriteColmapText(dir / "sparse", frames, dir / "images", {pt});
  // COLMAP's own convention is +0.5 on the principal point.
  EXPECT_NE(ReadFile(dir / "sparse" / "cameras.txt").find("PINHOLE 64 48 50 52 32 24"),
            std::string::npos);
  // A dense depth map for im1 in COLMAP's .bin format.
  fs::create_directories(dir / "depth");
  std::string bin = "64&48&1&";
  std::vector<float> d(64 * 48, 1.5f);
  bin.append(reinterpret_cast<const char*>(d.data()), d.size() * 4);
  WriteTextAtomically(dir / "depth" / "im1.png.geometric.bin", bin);
  const ColmapModel m = ReadColmapText(dir / "sparse", dir / "images", dir / "depth");
  ASSERT_EQ(m.frames.frames.size(), 2u);
  ASSERT_EQ(m.points.size(), 1u);
  EXPECT_EQ(m.points[0].xyz, pt.xyz);
  for (int i = 0; i < 2; ++i) {
    EXPECT_LT((m.frames.frames[i].K - frames.frames[i].K).norm(), 1e-12);
    EXPECT_LT((m.frames.frames[i].cam_from_world - frames.frames[i].cam_from_world).norm(), 1e-9);
  }
  EXPECT_TRUE(m.frames.frames[0].depth.empty());
  EXPECT_FLOAT_EQ(LoadDepthMap(m.frames.frames[1].depth).at<float>(47, 63), 1.5f);
  WriteTextAtomically(dir / "sparse" / "images.txt", "1 1 0 0 0 0 0 0 1\n");
  ExpectErrorContaining([&] { ReadColmapText(dir / "sparse", dir / "images"); },
                        {"images.txt:1", "10 columns"});
  WriteTextAtomically(dir / "depth" / "bad.bin", "64&48&1&abc");
  ExpectErrorContaining([&] { ReadColmapDepthBin(dir / "depth" / "bad.bin"); },
                        {"bad.bin", "truncated"});
}

}  // namespace
}  // namespace traqpoint
