// Tests of the .npy/.npz reader/writer and the frames.json scene layout.
#include "traqpoint/data/npy.h"

#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "traqpoint/data/frames.h"
#include "traqpoint/data/h5.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"

namespace traqpoint {
namespace {
namespace fs = std::filesystem;

fs::path TempDir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("traqpoint_npy_test_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

// Expects `fn` to throw an Error whose message contains every piece of `needles`.
template <typename F>
void ExpectErrorContaining(F fn, const std::vector<std::string>& needles) {
  try {
    fn();
    FAIL() << "no error thrown";
  } catch (const Error& e) {
    for (const auto& n : needles) EXPECT_NE(std::string(e.what()).find(n), std::string::npos)
        << "message '" << e.what() << "' lacks '" << n << "'";
  }
}

TEST(Npy, RoundTripAllDtypes) {
  cv::Mat f(3, 4, CV_32F);
  cv::randu(f, -5, 5);
  const NpyArray a = ParseNpy(SerializeNpy(NpyArray::FromMat(f)), "mem");
  EXPECT_EQ(a.dtype, NpyDtype::kFloat32);
  EXPECT_EQ(a.shape, (std::vector<int64_t>{3, 4}));
  EXPECT_EQ(cv::norm(a.mat(), f, cv::NORM_INF), 0.0);

  const NpyArray i = ParseNpy(SerializeNpy(NpyArray::FromInt64({1, -2, 3}, {3})), "mem");
  EXPECT_EQ(i.as<int64_t>(), (std::vector<int64_t>{1, -2, 3}));
  EXPECT_EQ(i.shape, std::vector<int64_t>{3});

  Eigen::MatrixXd m(2, 3);
  m << 1, 2, 3, 4, 5, 6.5;
  const NpyArray d = ParseNpy(SerializeNpy(NpyArray::FromMatrix(m)), "mem");
  EXPECT_EQ(d.matrix(), m);

  const NpyArray s = ParseNpy(SerializeNpy(NpyArray::FromStrings({"a/b.jpg", "", "é"})), "m");
  EXPECT_EQ(s.dtype, NpyDtype::kUnicode);
  EXPECT_EQ(s.strings(), (std::vector<std::string>{"a/b.jpg", "", "é"}));

  cv::Mat u(2, 2, CV_8UC3, cv::Scalar(1, 2, 3));
  const NpyArray ua = ParseNpy(SerializeNpy(NpyArray::FromMat(u)), "mem");
  EXPECT_EQ(ua.shape, (std::vector<int64_t>{2, 2, 3}));
  EXPECT_EQ(ua.mat().type(), CV_8UC3);
}

// A header written by hand as numpy does (v1.0, '<i4', '|b1', scalar, padding to 64).
std::string HandNpy(const std::string& descr, const std::string& shape, const std::string& data,
                    int version = 1) {
  std::string header = "{'descr': '" + descr + "', 'fortran_order': False, 'shape': " + shape +
                       ", }";
  const size_t prefix = version == 1 ? 10 : 12;
  while ((prefix + header.size() + 1) % 64) header += ' ';
  header += '\n';
  std::string out = "\x93NUMPY";
  out.push_back(static_cast<char>(version));
  out.push_back(0);
  const size_t n = header.size();
  out.push_back(static_cast<char>(n & 0xFF));
  out.push_back(static_cast<char>(n >> 8));
  if (version != 1) out.append(2, '\0');
  return out + header + data;
}

TEST(Npy, ParsesNumpyWrittenHeaders) {
  int32_t v[2] = {7, -9};
  const NpyArray a = ParseNpy(HandNpy("<i4", "(2,)", std::string(reinterpret_cast<char*>(v), 8)),
                              "x");
  EXPECT_EQ(a.as<int>(), (std::vector<int>{7, -9}));
  const NpyArray b = ParseNpy(HandNpy("|b1", "(1, 2)", std::string("\x01\x00", 2), 2), "x");
  EXPECT_EQ(b.as<int>(), (std::vector<int>{1, 0}));
  double pi = 3.25;
  const NpyArray c = ParseNpy(HandNpy("<f8", "()", std::string(reinterpret_cast<char*>(&pi), 8)),
                              "x");
  EXPECT_EQ(c.numel(), 1);
  EXPECT_EQ(c.at(0), 3.25);
  // Big-endian float32 1.0 = 3f 80 00 00.
  const NpyArray be = ParseNpy(HandNpy(">f4", "(1,)", std::string("\x3f\x80\x00\x00", 4)), "x");
  EXPECT_EQ(be.at(0), 1.0);
  ExpectErrorContaining([] { ParseNpy(HandNpy("|O", "(1,)", "xxxxxxxx"), "obj.npy"); },
                        {"obj.npy", "pickle opcode 0x78"});
  ExpectErrorContaining([] { ParseNpy(HandNpy("<f4", "(4,)", "abc"), "short.npy"); },
                        {"short.npy", "truncated"});
}

// Found by fuzz_npy (session 7, UBSan): a header shape whose element count overflows int64
// made numel() signed-overflow. Refused when the header is parsed, naming the file.
TEST(Npy, ShapesWhoseElementCountOverflowsAreRefused) {
  auto npy = [](const std::string& shape) {
    std::string header = "{'descr': '<f8', 'fortran_order': False, 'shape': " + shape + ", }";
    header.resize(118, ' ');
    header += '\n';
    return std::string("\x93NUMPY\x01\x00", 8) + char(header.size() & 0xff) +
           char(header.size() >> 8) + header;
  };
  for (const std::string shape : {"(88888888, 8888888888884444)", "(4294967296, 4294967296)",
                                  "(2, 4611686018427387904)"}) {
    try {
      ParseNpy(npy(shape), "huge.npy");
      FAIL() << shape;
    } catch (const std::exception& e) {
      EXPECT_NE(std::string(e.what()).find("huge.npy"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("more elements than any file can hold"),
                std::string::npos) << e.what();
    }
  }
  // An ordinary shape whose data is missing is still the truncation error.
  EXPECT_THROW(ParseNpy(npy("(3, 4)"), "short.npy"), std::exception);
}

TEST(Npz, StoredAndDeflatedRoundTrip) {
  const fs::path dir = TempDir("npz");
  std::map<std::string, NpyArray> arrays;
  arrays["names"] = NpyArray::FromStrings({"x", "yy"});
  std::vector<double> big(5000);
  for (size_t i = 0; i < big.size(); ++i) big[i] = static_cast<double>(i % 7);
  arrays["big"] = NpyArray::FromDoubles(big, {50, 100});
  for (bool compress : {false, true}) {
    const fs::path p = dir / (compress ? "c.npz" : "s.npz");
    WriteNpz(p, arrays, compress);
    const auto back = ReadNpz(p);
    ASSERT_EQ(back.size(), 2u);
    EXPECT_EQ(NpzGet(back, "names", p).strings(), (std::vector<std::string>{"x", "yy"}));
    EXPECT_EQ(NpzGet(back, "big", p).as<double>(), big);
    ExpectErrorContaining([&] { NpzGet(back, "nope", p); }, {p.string(), "nope", "names"});
  }
  EXPECT_LT(fs::file_size(dir / "c.npz"), fs::file_size(dir / "s.npz"));
}

TEST(Npz, TruncatedFileGivesClearError) {
  const fs::path dir = TempDir("trunc");
  const fs::path p = dir / "t.npz";
  WriteNpz(p, {{"a", NpyArray::FromDoubles(std::vector<double>(1000, 1.0), {1000})}});
  const std::string full = ReadFile(p);
  WriteTextAtomically(p, full.substr(0, full.size() / 2));
  ExpectErrorContaining([&] { ReadNpz(p); }, {p.string(), "truncated"});
  ExpectErrorContaining([&] { ReadNpz(dir / "missing.npz"); }, {"missing.npz", "not found"});
}

// A member's uncompressed size comes from the archive's headers and sizes the read buffer:
// a hostile header must be refused before that allocation, not met with bad_alloc or an OOM.
TEST(Npz, MemberSizesDeclaredInTheHeaderAreBoundedBeforeAllocating) {
  const fs::path dir = TempDir("bomb");
  const fs::path p = dir / "z.npz";
  WriteNpz(p, {{"a", NpyArray::FromDoubles(std::vector<double>(1000, 0.0), {1000})}}, true);
  ::unsetenv("TRAQPOINT_MAX_ARCHIVE_MEMBER_BYTES");
  ASSERT_NO_THROW(ReadNpz(p));
  // Under a lower limit the honest archive is refused, naming the variable that raises it.
  ::setenv("TRAQPOINT_MAX_ARCHIVE_MEMBER_BYTES", "1000", 1);
  ExpectErrorContaining([&] { ReadNpz(p); },
                        {p.string(), "member a.npy", "more than the limit of 1000",
                         "TRAQPOINT_MAX_ARCHIVE_MEMBER_BYTES"});
  ::unsetenv("TRAQPOINT_MAX_ARCHIVE_MEMBER_BYTES");
  // The same archive claiming 4 GB of output from its few compressed bytes (local header and
  // central directory agree, so only the size bound can catch it).
  std::string bytes = ReadFile(p);
  auto u32 = [&](size_t at) {
    uint32_t v = 0;
    std::memcpy(&v, bytes.data() + at, 4);
    return v;
  };
  auto set_u32 = [&](size_t at, uint32_t v) { std::memcpy(bytes.data() + at, &v, 4); };
  const size_t eocd = bytes.size() - 22;
  ASSERT_EQ(u32(eocd), 0x06054b50u);
  const size_t central = u32(eocd + 16);
  ASSERT_EQ(u32(central), 0x02014b50u);
  const size_t local = u32(central + 42);
  ASSERT_EQ(u32(local), 0x04034b50u);
  set_u32(central + 24, 0xFFFFFF00u);
  set_u32(local + 22, 0xFFFFFF00u);
  WriteTextAtomically(p, bytes);
  ExpectErrorContaining([&] { ReadNpz(p); },
                        {p.string(), "member a.npy", "corrupt archive header", "4294967040",
                         "deflate"});
}

TEST(Npz, ReadsParityFixturesWhenPresent) {
  // Real numpy-written archives (optional; skipped on a fresh machine).
  const fs::path p = "/work/shared/parity/model_fixture.npz";
  if (!fs::exists(p)) GTEST_SKIP() << "no parity fixtures";
  const auto npz = ReadNpz(p);
  EXPECT_FALSE(npz.empty());
}

TEST(Frames, WriteReadRoundTripAndDepthFormats) {
  const fs::path dir = TempDir("frames");
  cv::Mat img(8, 10, CV_8UC3, cv::Scalar(10, 20, 30));
  cv::imwrite((dir / "a.png").string(), img);
  cv::Mat depth(8, 10, CV_32F, cv::Scalar(2.5f));
  depth.at<float>(0, 0) = std::numeric_limits<float>::quiet_NaN();
  SaveDepthNpy(dir / "a_depth.npy", depth);
  FrameList scene;
  scene.root = dir;
  FrameRecord r;
  r.name = "a";
  r.image = dir / "a.png";
  r.depth = dir / "a_depth.npy";
  r.width = 10;
  r.height = 8;
  r.K << 5, 0, 4.5, 0, 5, 3.5, 0, 0, 1;
  r.cam_from_world(0, 3) = 1.5;
  scene.frames.push_back(r);
  WriteFrameList(scene);
  const FrameList back = ReadFrameList(dir);
  ASSERT_EQ(back.frames.size(), 1u);
  EXPECT_EQ(back.frames[0].K, r.K);
  EXPECT_EQ(back.frames[0].cam_from_world, r.cam_from_world);
  EXPECT_EQ(fs::canonical(back.frames[0].depth), fs::canonical(r.depth));
  const cv::Mat d = LoadDepthMap(back.frames[0].depth);
  EXPECT_EQ(d.at<float>(0, 0), 0.f);  // NaN -> invalid
  EXPECT_EQ(d.at<float>(1, 1), 2.5f);
  EXPECT_EQ(LoadImageRgb(back.frames[0].image).at<cv::Vec3b>(0, 0), cv::Vec3b(30, 20, 10));
  EXPECT_EQ(FindSceneDirs(dir).size(), 1u);

  cv::Mat d16(4, 4, CV_16U, cv::Scalar(5000));
  cv::imwrite((dir / "d.png").string(), d16);
  EXPECT_FLOAT_EQ(LoadDepthMap(dir / "d.png", 5000.0).at<float>(2, 2), 1.f);
  WriteH5Matrix(dir / "d.h5", depth);
  EXPECT_FLOAT_EQ(ReadH5Matrix(dir / "d.h5").at<float>(3, 3), 2.5f);
  ExpectErrorContaining([&] { LoadDepthMap(dir / "nope.npy"); }, {"nope.npy", "not found"});
  WriteTextAtomically(dir / "bad.h5", "garbage");
  ExpectErrorContaining([&] { ReadH5Matrix(dir / "bad.h5"); }, {"bad.h5", "HDF5"});
}

// Found by fuzz_text (UBSan): "width": 6e31 went through nlohmann's get<int>().
TEST(Frames, HugeOrFractionalSizesAreErrorsNamingTheFrame) {
  const auto frame = [](const std::string& width) {
    return Json::parse(R"({"frames": [{"image": "a.png", "width": )" + width +
                       R"(, "height": 48, "K": [[1,0,0],[0,1,0],[0,0,1]],
                          "cam_from_world": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}]})");
  };
  for (const std::string w : {"61111111111111111111111111111114", "64.5", "-3", "\"64\""}) {
    try {
      FrameListFromJson(frame(w), "/tmp", "x/frames.json");
      FAIL() << w;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("x/frames.json frame 0 width"), std::string::npos)
          << e.what();
    }
  }
  EXPECT_EQ(FrameListFromJson(frame("64"), "/tmp", "x/frames.json").frames[0].width, 64);
  EXPECT_EQ(JsonInteger(Json(7.0), 0, 10, "v"), 7);
  EXPECT_THROW(JsonInteger(Json(uint64_t(1) << 63), 0, 10, "v"), Error);
}

TEST(Frames, MissingFieldAndNonRigidPoseNameTheFile) {
  const fs::path dir = TempDir("frames_bad");
  WriteTextAtomically(dir / "frames.json",
                      R"({"frames":[{"name":"a","image":"a.png","width":4,"height":4,
                      "K":[1,0,0,0,1,0,0,0,1],
                      "cam_from_world":[2,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1]}]})");
  ExpectErrorContaining([&] { ReadFrameList(dir); }, {"frames.json", "frame 0", "rigid"});
  WriteTextAtomically(dir / "frames.json", R"({"frames":[{"image":"a.png"}]})");
  ExpectErrorContaining([&] { ReadFrameList(dir); }, {"frames.json", "frame 0"});
}

}  // namespace
}  // namespace traqpoint
