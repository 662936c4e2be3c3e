// Tests of the native torch.save reader on the tiny checkpoints in tests/fixtures/pth.
#include "traqpoint/model/pytorch_checkpoint.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fstream>

#include <cmath>
#include <cstring>
#include <filesystem>

#include "traqpoint/util/check.h"

namespace traqpoint {
namespace {

std::filesystem::path Fixture(const std::string& name) {
  return std::filesystem::path(TRAQPOINT_SOURCE_DIR) / "tests/fixtures/pth" / name;
}

std::string ErrorOf(const std::string& name) {
  try {
    ReadPytorchCheckpoint(Fixture(name));
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

const CheckpointTensor& Get(const PytorchCheckpoint& c, const std::string& name) {
  const CheckpointTensor* t = c.Find(name);
  THROW_CHECK(t != nullptr, name);
  return *t;
}

class MixedTest : public ::testing::TestWithParam<std::string> {};

TEST_P(MixedTest, AllDtypesViewsAndNesting) {
  const PytorchCheckpoint c = ReadPytorchCheckpoint(Fixture(GetParam()));
  EXPECT_EQ(c.archive_stem, std::filesystem::path(GetParam()).stem().string());
  EXPECT_EQ(c.byteorder, "little");
  EXPECT_EQ(c.version, "3");

  std::vector<double> base(12);
  for (int i = 0; i < 12; ++i) base[i] = i * 0.5 - 1.0;
  const auto& f32 = Get(c, "state_dict.f32");
  EXPECT_EQ(f32.dtype(), CheckpointDtype::kFloat32);
  EXPECT_EQ(f32.sizes, (std::vector<int64_t>{3, 4}));
  EXPECT_EQ(f32.ToDoubles(), base);

  // Views of one storage: the tail with an offset, the transpose with strides (1, 4).
  const auto& tail = Get(c, "state_dict.f32_tail");
  const auto& tr = Get(c, "state_dict.f32_t");
  EXPECT_EQ(tail.storage.get(), f32.storage.get());
  EXPECT_EQ(tr.storage.get(), f32.storage.get());
  EXPECT_EQ(tail.storage_offset, 5);
  EXPECT_EQ(tail.ToDoubles(), (std::vector<double>(base.begin() + 5, base.begin() + 9)));
  EXPECT_EQ(tr.strides, (std::vector<int64_t>{1, 4}));
  EXPECT_FALSE(tr.IsContiguous());
  const std::vector<double> trv = tr.ToDoubles();
  for (int r = 0; r < 4; ++r)
    for (int k = 0; k < 3; ++k) EXPECT_EQ(trv[r * 3 + k], base[k * 4 + r]);

  EXPECT_EQ(Get(c, "state_dict.f16").ToDoubles(),
            (std::vector<double>{0.5, -2.0, 65504.0, 0.0010004043579101562}));
  const auto bf = Get(c, "state_dict.bf16").ToDoubles();
  EXPECT_EQ(bf[0], 1.0);
  EXPECT_EQ(bf[1], -3.5);
  EXPECT_NEAR(bf[2] / 1e30, 1.0, 1e-2);  // bfloat16 keeps 8 bits of mantissa
  EXPECT_EQ(Get(c, "state_dict.f64").ToDoubles(), (std::vector<double>{1.0 / 3.0, -2.5}));
  const auto i64 = Get(c, "state_dict.i64");
  EXPECT_EQ(i64.dtype(), CheckpointDtype::kInt64);
  const auto bytes = i64.ContiguousBytes();
  std::vector<int64_t> iv(4);
  std::memcpy(iv.data(), bytes.data(), 32);
  EXPECT_EQ(iv, (std::vector<int64_t>{-(int64_t{1} << 40), 7, 0, int64_t{1} << 62}));
  EXPECT_EQ(Get(c, "state_dict.i32").ToDoubles(), (std::vector<double>{-5, 1 << 30}));
  EXPECT_EQ(Get(c, "state_dict.u8").ToDoubles(), (std::vector<double>{0, 200, 255}));
  EXPECT_EQ(Get(c, "state_dict.b").dtype(), CheckpointDtype::kBool);
  EXPECT_EQ(Get(c, "state_dict.b").ToDoubles(), (std::vector<double>{1, 0, 1}));
  EXPECT_TRUE(Get(c, "state_dict.scalar").sizes.empty());
  EXPECT_EQ(Get(c, "state_dict.scalar").ToDoubles(), (std::vector<double>{3.25}));
  EXPECT_EQ(Get(c, "state_dict.empty").numel(), 0);
  EXPECT_EQ(Get(c, "state_dict.empty").sizes, (std::vector<int64_t>{0, 3}));
  const auto& param = Get(c, "state_dict.param");
  EXPECT_TRUE(param.is_parameter);
  EXPECT_TRUE(param.requires_grad);
  EXPECT_EQ(param.ToDoubles(), (std::vector<double>{0, 1, 2, 3}));
  EXPECT_EQ(Get(c, "nested.conv.weight").ToDoubles(),
            (std::vector<double>{10, 11, 12, 13, 14, 15}));
  EXPECT_EQ(Get(c, "nested.bn.num_batches_tracked").dtype(), CheckpointDtype::kInt64);

  // Non-tensor leaves keep their values (BININT1, LONG1, negative BININT, BINFLOAT, ...).
  std::map<std::string, std::string> others(c.others.begin(), c.others.end());
  EXPECT_EQ(others["epoch"], "7");
  EXPECT_EQ(others["big"], "1099511627776");
  EXPECT_EQ(others["neg"], "-3");
  EXPECT_EQ(others["lr"], "0.5");
  EXPECT_EQ(others["name"], "'tiny'");
  EXPECT_EQ(others["flags"], "[True, False, None]");
  EXPECT_EQ(others["pair"], "(1, 2)");
  EXPECT_EQ(c.tensors.size(), 15u);
  // File order is kept.
  EXPECT_EQ(c.tensors.front().first, "state_dict.f32");
  EXPECT_EQ(c.tensors.back().first, "nested.bn.num_batches_tracked");
}

// Protocol 2 (torch default) and 4/5 (FRAME, MEMOIZE, STACK_GLOBAL, SHORT_BINUNICODE).
INSTANTIATE_TEST_SUITE_P(Protocols, MixedTest,
                         ::testing::Values("mixed_p2.pth", "mixed_p4.pth", "mixed_p5.pth"));

TEST(PytorchCheckpoint, SharedTensorUnderTwoKeys) {
  const PytorchCheckpoint c = ReadPytorchCheckpoint(Fixture("same_tensor.pth"));
  ASSERT_EQ(c.tensors.size(), 2u);
  EXPECT_EQ(c.num_storages, 1u);
  EXPECT_EQ(c.tensors[0].second.storage.get(), c.tensors[1].second.storage.get());
  EXPECT_EQ(c.tensors[1].first, "dino.norms.3.weight");
}

TEST(PytorchCheckpoint, BigEndianIsSwapped) {
  const PytorchCheckpoint c = ReadPytorchCheckpoint(Fixture("big_endian.pth"));
  EXPECT_EQ(c.byteorder, "big");
  EXPECT_EQ(Get(c, "x").ToDoubles(), (std::vector<double>{1.5, -2.0, 3.0}));
}

TEST(PytorchCheckpoint, DetectionByContent) {
  EXPECT_TRUE(IsPytorchCheckpoint(Fixture("mixed_p2.pth")));
  EXPECT_TRUE(IsPytorchCheckpoint(Fixture("ddp_prefix.pth")));
  EXPECT_FALSE(IsPytorchCheckpoint(Fixture("legacy.pth")));
  EXPECT_FALSE(IsPytorchCheckpoint(Fixture("truncated.pth")));
  EXPECT_FALSE(IsPytorchCheckpoint(Fixture("make_fixtures.py")));
  EXPECT_FALSE(IsPytorchCheckpoint(Fixture("does_not_exist.pth")));
  // The extension does not matter.
  const auto copy = std::filesystem::temp_directory_path() / "traqpoint_ckpt_test.weights";
  std::filesystem::copy_file(Fixture("mixed_p2.pth"), copy,
                             std::filesystem::copy_options::overwrite_existing);
  EXPECT_TRUE(IsPytorchCheckpoint(copy));
  EXPECT_EQ(ReadPytorchCheckpoint(copy).tensors.size(), 15u);
  std::filesystem::remove(copy);
}

TEST(PytorchCheckpoint, ClearErrors) {
  using ::testing::AllOf;
  using ::testing::HasSubstr;
  EXPECT_THAT(ErrorOf("bad_opcode.pth"),
              AllOf(HasSubstr("bad_opcode.pth"), HasSubstr("unsupported pickle opcode 0xff")));
  EXPECT_THAT(ErrorOf("bad_global.pth"),
              AllOf(HasSubstr("bad_global.pth"), HasSubstr("'argparse.Namespace'")));
  EXPECT_THAT(ErrorOf("legacy.pth"), AllOf(HasSubstr("legacy.pth"), HasSubstr("legacy")));
  EXPECT_THAT(ErrorOf("truncated.pth"), AllOf(HasSubstr("truncated.pth"), HasSubstr("truncated")));
  EXPECT_THAT(ErrorOf("corrupt_crc.pth"),
              AllOf(HasSubstr("corrupt_crc.pth"), HasSubstr("CRC-32 mismatch")));
  EXPECT_THAT(ErrorOf("missing.pth"), HasSubstr("not found"));
  EXPECT_THAT(ErrorOf("make_fixtures.py"), HasSubstr("not a zip archive"));
}

TEST(PytorchCheckpoint, Crc32KnownValue) {
  const std::string s = "123456789";
  EXPECT_EQ(Crc32(reinterpret_cast<const uint8_t*>(s.data()), s.size()), 0xCBF43926u);
}

// A stored (uncompressed) zip with one record `ck/data.pkl`, as torch.save lays it out.
std::filesystem::path WriteCheckpointZip(const std::string& name, const std::string& pickle) {
  const std::string entry = "ck/data.pkl";
  const uint32_t crc = Crc32(reinterpret_cast<const uint8_t*>(pickle.data()), pickle.size());
  std::string z;
  auto u16 = [&](uint16_t v) { z.append(reinterpret_cast<const char*>(&v), 2); };
  auto u32 = [&](uint32_t v) { z.append(reinterpret_cast<const char*>(&v), 4); };
  u32(0x04034b50); u16(20); u16(0); u16(0); u16(0); u16(0);  // local header, stored
  u32(crc); u32(uint32_t(pickle.size())); u32(uint32_t(pickle.size()));
  u16(uint16_t(entry.size())); u16(0);
  z += entry;
  z += pickle;
  const uint32_t cd_offset = uint32_t(z.size());
  u32(0x02014b50); u16(20); u16(20); u16(0); u16(0); u16(0); u16(0);  // central directory
  u32(crc); u32(uint32_t(pickle.size())); u32(uint32_t(pickle.size()));
  u16(uint16_t(entry.size())); u16(0); u16(0); u16(0); u16(0); u32(0); u32(0);
  z += entry;
  const uint32_t cd_size = uint32_t(z.size()) - cd_offset;
  u32(0x06054b50); u16(0); u16(0); u16(1); u16(1); u32(cd_size); u32(cd_offset); u16(0);
  const auto path = std::filesystem::temp_directory_path() / name;
  std::ofstream(path, std::ios::binary) << z;
  return path;
}

// Found by fuzzing with the CRC check off (fuzz/fuzz_checkpoint.cc): a list inside itself
// made Flatten recurse until the stack overflowed; LONG_BINPUT 0xffffffff resized the memo to
// 4 G entries; thousands of nested tuples overflowed the stack too.
TEST(PytorchCheckpoint, HostilePicklesAreRefusedNotCrashed) {
  using ::testing::HasSubstr;
  auto error_of = [](const std::filesystem::path& p) {
    try {
      ReadPytorchCheckpoint(p);
    } catch (const std::exception& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  // PROTO 2, EMPTY_DICT, BINUNICODE "a", EMPTY_LIST, BINPUT 0, BINGET 0, APPEND, SETITEM, STOP
  const std::string cycle = std::string("\x80\x02}X\x01\x00\x00\x00" "a]q\x00h\x00" "as.", 17);
  EXPECT_THAT(error_of(WriteCheckpointZip("traqpoint_ckpt_cycle.pth", cycle)), HasSubstr("cycle"));
  // EMPTY_DICT, LONG_BINPUT 0xffffffff, STOP: an empty checkpoint, read without a huge memo.
  const std::string memo = std::string("\x80\x02}r\xff\xff\xff\xff.", 9);
  const auto memo_path = WriteCheckpointZip("traqpoint_ckpt_memo.pth", memo);
  EXPECT_EQ(error_of(memo_path), "");
  EXPECT_TRUE(ReadPytorchCheckpoint(memo_path).tensors.empty());
  // {"a": ((((...)))) } 300000 levels deep (600 KB): read, shown truncated, and freed
  // without recursing 300000 frames deep.
  std::string deep = std::string("\x80\x02}X\x01\x00\x00\x00" "a", 9);
  deep += std::string(300000, '(') + std::string(300000, 't') + "s.";
  const auto c = ReadPytorchCheckpoint(WriteCheckpointZip("traqpoint_ckpt_deep.pth", deep));
  ASSERT_EQ(c.others.size(), 1u);
  EXPECT_THAT(c.others[0].second, HasSubstr("..."));
}

}  // namespace
}  // namespace traqpoint
