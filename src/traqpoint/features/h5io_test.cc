// Round trips of the hloc-layout HDF5 files, and their errors.
#include "traqpoint/features/h5io.h"

#include <gtest/gtest.h>
#include <hdf5.h>

#include <filesystem>
#include <fstream>

namespace traqpoint {
namespace {
namespace fs = std::filesystem;

fs::path TempDir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("traqpoint_h5io_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

Features MakeFeatures(int n, int d, bool binary, int seed) {
  cv::RNG rng(seed);
  Features f;
  f.keypoints.create(n, 2, CV_32F);
  f.scores.create(n, 1, CV_32F);
  f.descriptors.create(n, d, binary ? CV_8U : CV_32F);
  if (n > 0) {
    rng.fill(f.keypoints, cv::RNG::UNIFORM, 0, 100);
    rng.fill(f.scores, cv::RNG::UNIFORM, 0, 1);
    rng.fill(f.descriptors, cv::RNG::UNIFORM, 0, binary ? 256 : 1);
  }
  f.image_size = cv::Size(640, 480);
  return f;
}

bool Equal(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() &&
         (a.empty() || cv::norm(a, b, cv::NORM_INF) == 0);
}

TEST(H5io, FeaturesRoundTripWithNestedNamesAndBinary) {
  const fs::path dir = TempDir("features");
  const fs::path path = dir / "features.h5";
  const Features a = MakeFeatures(17, 8, false, 1);
  const Features b = MakeFeatures(5, 32, true, 2);
  const Features empty = MakeFeatures(0, 8, false, 3);
  WriteFeaturesFile(path, {{"scene/a.jpg", a}, {"scene/deeper/b.png", b}, {"c.jpg", empty}});
  EXPECT_EQ(ListFeatureNames(path),
            (std::vector<std::string>{"c.jpg", "scene/a.jpg", "scene/deeper/b.png"}));
  const Features ra = ReadFeatures(path, "scene/a.jpg");
  EXPECT_TRUE(Equal(ra.keypoints, a.keypoints));
  EXPECT_TRUE(Equal(ra.scores, a.scores));
  EXPECT_TRUE(Equal(ra.descriptors, a.descriptors));
  EXPECT_EQ(ra.image_size, a.image_size);
  const Features rb = ReadFeatures(path, "scene/deeper/b.png");
  EXPECT_TRUE(rb.binary());
  EXPECT_TRUE(Equal(rb.descriptors, b.descriptors));
  const Features rc = ReadFeatures(path, "c.jpg");
  EXPECT_EQ(rc.size(), 0);
  EXPECT_EQ(rc.descriptors.cols, 8);
  // No temporary files are left behind.
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir)) files += e.is_regular_file();
  EXPECT_EQ(files, 1);
}

TEST(H5io, MatchesRoundTripUsesHlocPairKeys) {
  const fs::path path = TempDir("matches") / "matches.h5";
  Matches m;
  m.matches0 = {3, -1, 0, 7};
  m.scores0 = {0.9f, 0.0f, 0.5f, 0.25f};
  {
    MatchFileWriter w(path);
    w.Write("a/x.jpg", "b/y.jpg", m);
    EXPECT_THROW(w.Write("a/x.jpg", "b/y.jpg", m), std::exception);  // duplicate
    w.Close();
  }
  EXPECT_EQ(PairKey("a/x.jpg", "b/y.jpg"), "a-x.jpg/b-y.jpg");
  const Matches r = ReadMatches(path, "a/x.jpg", "b/y.jpg");
  EXPECT_EQ(r.matches0, m.matches0);
  EXPECT_EQ(r.scores0, m.scores0);
  EXPECT_THROW(ReadMatches(path, "b/y.jpg", "a/x.jpg"), std::exception);
}

TEST(H5io, ErrorsNameTheFile) {
  const fs::path dir = TempDir("errors");
  try {
    ReadFeatures(dir / "missing.h5", "a");
    FAIL();
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("missing.h5"), std::string::npos) << e.what();
  }
  std::ofstream(dir / "junk.h5") << "not hdf5";
  EXPECT_THROW(ListFeatureNames(dir / "junk.h5"), std::exception);
  WriteFeaturesFile(dir / "f.h5", {{"a", MakeFeatures(2, 4, false, 1)}});
  try {
    ReadFeatures(dir / "f.h5", "nope/b");
    FAIL();
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("nope/b"), std::string::npos) << e.what();
  }
  // A failing writer leaves no file.
  EXPECT_THROW(WriteFeaturesFile(dir / "g.h5", {{"a", MakeFeatures(2, 4, false, 1)},
                                                 {"a", MakeFeatures(2, 4, false, 1)}}),
               std::exception);
  EXPECT_FALSE(fs::exists(dir / "g.h5"));
}

// A dataset that declares a billion elements of fill value in a file of a few KB: refused
// before anything is allocated for it (found while fuzzing fuzz_h5).
TEST(H5io, DimensionsBeyondTheFileAreRefusedBeforeAllocating) {
  const fs::path dir = TempDir("huge_dims");
  const fs::path path = dir / "huge.h5";
  {
    const hid_t f = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
    const hid_t g = H5Gcreate2(f, "img.png", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    const hsize_t dims[2] = {hsize_t(1) << 30, 2}, chunk[2] = {1024, 2};
    const hid_t space = H5Screate_simple(2, dims, nullptr);
    const hid_t plist = H5Pcreate(H5P_DATASET_CREATE);
    H5Pset_chunk(plist, 2, chunk);
    const hid_t ds = H5Dcreate2(g, "keypoints", H5T_IEEE_F32LE, space, H5P_DEFAULT, plist,
                                H5P_DEFAULT);
    H5Dclose(ds);
    H5Pclose(plist);
    H5Sclose(space);
    H5Gclose(g);
    H5Fclose(f);
  }
  ASSERT_LT(fs::file_size(path), 100000u);
  try {
    ReadFeatures(path, "img.png");
    FAIL();
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("more than a file of"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("huge.h5"), std::string::npos) << e.what();
  }
}

// The file fuzz_h5 found (session 6): libhdf5 1.10.8 itself dereferences NULL inside H5Gopen2
// on it, which used to kill the process. The probe child takes the crash; the reader refuses
// the file with a message naming it, and a good file still reads after it.
TEST(H5io, AFileThatCrashesLibhdf5IsRefusedNotFatal) {
  // Two inputs from fuzz_h5 (sessions 6 and 7) that crash libhdf5 1.10.8 in H5G__stab_lookup.
  fs::path copy;
  for (const char* name : {"hdf5_null_deref.h5", "hdf5_null_deref_2.h5"}) {
    const fs::path bad = fs::path(TRAQPOINT_SOURCE_DIR) / "tests/fixtures/hostile" / name;
    ASSERT_TRUE(fs::exists(bad)) << bad;
    copy = TempDir("hostile_h5") / (std::string("evil_") + name);
    fs::copy_file(bad, copy, fs::copy_options::overwrite_existing);
    try {
      ReadMatches(copy, "a.ppm", "b.ppm");
      FAIL() << "the hostile file was read: " << name;
    } catch (const std::exception& e) {
      EXPECT_NE(std::string(e.what()).find(copy.filename().string()), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("corrupt HDF5 file"), std::string::npos) << e.what();
    }
  }
  // Every reader of HDF5 files goes through the probe.
  EXPECT_THROW(ListFeatureNames(copy), std::exception);
  EXPECT_THROW(ReadFeatures(copy, "a.ppm"), std::exception);
  const fs::path good = TempDir("hostile_h5") / "good.h5";
  Features f;
  f.keypoints = (cv::Mat_<float>(1, 2) << 1.f, 2.f);
  f.scores = (cv::Mat_<float>(1, 1) << 0.5f);
  f.descriptors = cv::Mat::ones(1, 4, CV_32F);
  f.image_size = {8, 8};
  WriteFeaturesFile(good, {{"img.png", f}});
  EXPECT_EQ(ReadFeatures(good, "img.png").size(), 1);
}

TEST(H5io, TracksRoundTripAndMalformedFilesAreNamed) {
  const fs::path dir = TempDir("tracks");
  TrackSet t;
  t.frame_names = {"seq/000000.png", "seq/000001.png", "a_much_longer_frame_name.png"};
  t.offsets = {0, 3, 4, 6};
  t.frames = {0, 1, 2, 1, 0, 2};
  t.keypoints = (cv::Mat_<float>(6, 2) << 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12);
  t.descriptors = cv::Mat(3, 8, CV_32F);
  cv::randu(t.descriptors, -1, 1);
  t.method = "traqpoint-s";
  t.aktl = 2.25;
  WriteTracksFile(dir / "t.h5", t);
  const TrackSet r = ReadTracksFile(dir / "t.h5");
  EXPECT_EQ(r.frame_names, t.frame_names);
  EXPECT_EQ(r.offsets, t.offsets);
  EXPECT_EQ(r.frames, t.frames);
  EXPECT_EQ(cv::norm(r.keypoints, t.keypoints, cv::NORM_INF), 0);
  EXPECT_EQ(cv::norm(r.descriptors, t.descriptors, cv::NORM_INF), 0);
  EXPECT_EQ(r.method, "traqpoint-s");
  EXPECT_DOUBLE_EQ(r.aktl, 2.25);
  EXPECT_EQ(r.num_tracks(), 3);
  // Binary descriptors stay uint8; an empty set round-trips.
  t.descriptors = cv::Mat(3, 32, CV_8U, cv::Scalar(7));
  WriteTracksFile(dir / "b.h5", t);
  EXPECT_EQ(ReadTracksFile(dir / "b.h5").descriptors.type(), CV_8U);
  TrackSet empty;
  empty.frame_names = {"a", "b"};
  empty.keypoints = cv::Mat(0, 2, CV_32F);
  empty.descriptors = cv::Mat(0, 4, CV_32F);
  WriteTracksFile(dir / "e.h5", empty);
  EXPECT_EQ(ReadTracksFile(dir / "e.h5").num_tracks(), 0);
  // Inconsistent arrays are refused when writing, and a features file is not a tracks file.
  t.offsets = {0, 3, 4, 7};
  EXPECT_THROW(WriteTracksFile(dir / "bad.h5", t), std::exception);
  WriteFeaturesFile(dir / "f.h5", {{"a", MakeFeatures(2, 4, false, 1)}});
  try {
    ReadTracksFile(dir / "f.h5");
    FAIL();
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("frame_names"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("f.h5"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace traqpoint
