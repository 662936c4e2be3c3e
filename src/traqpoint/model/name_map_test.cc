// Tests of the reference name map, shape checks and config inference (no parity fixtures).
#include "traqpoint/model/name_map.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "traqpoint/util/check.h"

namespace traqpoint {
namespace {

using ::testing::HasSubstr;

std::filesystem::path Fixture(const std::string& name) {
  return std::filesystem::path(TRAQPOINT_SOURCE_DIR) / "tests/fixtures/pth" / name;
}

std::vector<std::pair<std::string, torch::Tensor>> StateOf(TraqPoint& m) {
  std::vector<std::pair<std::string, torch::Tensor>> sd;
  for (const auto& [k, t] : NamedStateTensors(*m)) sd.emplace_back(k, t.detach().clone());
  return sd;
}

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(NameMap, TorchTensorsKeepValuesAndSharing) {
  const auto t = CheckpointToTorch(ReadPytorchCheckpoint(Fixture("mixed_p2.pth")));
  std::map<std::string, torch::Tensor> m(t.begin(), t.end());
  EXPECT_TRUE(torch::equal(m.at("state_dict.f32"),
                           torch::arange(12, torch::kFloat32).mul(0.5).sub(1.0).view({3, 4})));
  EXPECT_TRUE(torch::equal(m.at("state_dict.f32_t"), m.at("state_dict.f32").t()));
  EXPECT_EQ(m.at("state_dict.f32_t").data_ptr<float>(), m.at("state_dict.f32").data_ptr<float>());
  EXPECT_EQ(m.at("state_dict.bf16").scalar_type(), torch::kBFloat16);
  EXPECT_EQ(m.at("state_dict.f16").scalar_type(), torch::kFloat16);
  EXPECT_EQ(m.at("state_dict.i64")[1][1].item<int64_t>(), int64_t{1} << 62);
  EXPECT_EQ(m.at("state_dict.b").scalar_type(), torch::kBool);
}

TEST(NameMap, PrefixesWrappersAndAliases) {
  NameMapReport r;
  const auto ddp = ReadReferenceStateDict(Fixture("ddp_prefix.pth"), &r);
  EXPECT_EQ(r.stripped_prefix, "module.");
  EXPECT_TRUE(ddp.count("0.weight"));
  EXPECT_TRUE(ddp.count("1.num_batches_tracked"));

  // {"state_dict": {...}, "nested": {...}, "epoch": ...}: the wrapper level is kept.
  NameMapReport r2;
  const auto mixed = ReadReferenceStateDict(Fixture("mixed_p2.pth"), &r2);
  EXPECT_EQ(r2.stripped_prefix, "state_dict.");
  EXPECT_TRUE(mixed.count("f32"));
  EXPECT_FALSE(mixed.count("nested.conv.weight"));
  EXPECT_THAT(r2.dropped, ::testing::Contains("nested.conv.weight"));
  EXPECT_THAT(r2.ignored_others, ::testing::Contains("epoch = 7"));

  // A bare ConvNeXt file goes under descriptor.backbone.0.dino. and norm fills norms.<last>.
  std::vector<std::pair<std::string, torch::Tensor>> bare = {
      {"downsample_layers.0.0.weight", torch::zeros({4, 3, 4, 4})},
      {"stages.0.0.gamma", torch::zeros({4})},
      {"stages.1.0.gamma", torch::zeros({8})},
      {"norm.weight", torch::ones({8})},
      {"norm.bias", torch::zeros({8})}};
  NameMapReport r3;
  const auto m = MapReferenceStateDict(bare, &r3);
  EXPECT_TRUE(r3.bare_dinov3_backbone);
  EXPECT_TRUE(m.count("descriptor.backbone.0.dino.stages.1.0.gamma"));
  EXPECT_TRUE(m.count("descriptor.backbone.0.dino.norms.1.weight"));
  EXPECT_EQ(r3.filled.size(), 2u);

  // And the other way round: only norms.<last> present.
  std::vector<std::pair<std::string, torch::Tensor>> only_norms = {
      {"descriptor.backbone.0.dino.stages.0.0.gamma", torch::zeros({4})},
      {"descriptor.backbone.0.dino.norms.0.weight", torch::ones({4})}};
  const auto m2 = MapReferenceStateDict(only_norms);
  EXPECT_TRUE(m2.count("descriptor.backbone.0.dino.norm.weight"));
}

TEST(NameMap, InfersPresetAndReportsFirstShapeMismatch) {
  TraqPoint t(ModelConfig::Preset("traqpoint-t"));
  auto sd = StateOf(t);
  auto mapped = MapReferenceStateDict(sd);
  EXPECT_EQ(InferConfigFromStateDict(mapped).name, "traqpoint-t");
  EXPECT_NO_THROW(CheckStateDictShapes(*t, mapped, /*strict=*/true, "x.pth"));

  // Older files without num_batches_tracked still load strictly.
  auto no_nbt = mapped;
  for (auto it = no_nbt.begin(); it != no_nbt.end();)
    it = it->first.find("num_batches_tracked") != std::string::npos ? no_nbt.erase(it) : ++it;
  EXPECT_NO_THROW(CheckStateDictShapes(*t, no_nbt, true, "x.pth"));

  auto bad = mapped;
  const std::string key = "descriptor.input_proj.0.0.weight";
  ASSERT_TRUE(bad.count(key));
  const auto shape = bad[key].sizes().vec();
  bad[key] = torch::zeros({shape[0], shape[1] + 1, 1, 1});
  EXPECT_THAT(ErrorOf([&] { CheckStateDictShapes(*t, bad, true, "x.pth"); }),
              ::testing::AllOf(HasSubstr("x.pth"), HasSubstr(key), HasSubstr("checkpoint has [64, 17, 1, 1]"),
                               HasSubstr("the model expects [64, 16, 1, 1]")));
  auto missing = mapped;
  missing.erase("detector.policy_head.weight");
  EXPECT_THAT(ErrorOf([&] { CheckStateDictShapes(*t, missing, true, "x.pth"); }),
              HasSubstr("'detector.policy_head.weight'"));
  auto extra = mapped;
  extra["detector.extra.weight"] = torch::zeros({1});
  EXPECT_THAT(ErrorOf([&] { CheckStateDictShapes(*t, extra, true, "x.pth"); }),
              HasSubstr("no place in the model: 'detector.extra.weight'"));
  EXPECT_NO_THROW(CheckStateDictShapes(*t, extra, false, "x.pth"));
}

}  // namespace
}  // namespace traqpoint
