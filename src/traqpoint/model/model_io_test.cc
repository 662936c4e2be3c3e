// Tests of TraqPoint model files: round trip, strict loading errors, corrupt files, --model.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <filesystem>
#include <fstream>
#include <map>

#include "traqpoint/model/model_io.h"
#include "traqpoint/util/check.h"

namespace traqpoint {
namespace {
namespace fs = std::filesystem;

class ModelIoTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("traqpoint_model_io_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) +
            "_" + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string ErrorOf(const std::function<void()>& f) {
    try {
      f();
    } catch (const Error& e) {
      return e.what();
    }
    return "";
  }
  fs::path dir_;
};

TEST_F(ModelIoTest, SaveLoadRoundTripGivesIdenticalOutputs) {
  torch::manual_seed(5);
  TraqPoint model(ModelConfig::Preset("traqpoint-t"));
  model->eval();
  {
    // Non-default buffers must survive too.
    torch::NoGradGuard ng;
    for (auto& b : model->buffers())
      if (b.scalar_type() == torch::kFloat32) b.uniform_(0.5, 1.5);
  }
  const fs::path path = dir_ / "t.tqpm";
  SaveModel(path, model, {{"step", 7}});
  const ModelFileHeader h = ReadModelFileHeader(path);
  EXPECT_EQ(h.metadata.at("step"), 7);
  EXPECT_EQ(h.config.at("name"), "traqpoint-t");
  EXPECT_EQ(h.tensors.size(), NamedStateTensors(*model).size());

  TraqPoint loaded = LoadModel(path);
  EXPECT_EQ(loaded->config().ToJson(), model->config().ToJson());
  torch::NoGradGuard ng;
  auto img = torch::rand({1, 3, 64, 64});
  auto a = model->Describe(img), b = loaded->Describe(img);
  EXPECT_TRUE(torch::equal(a.descriptors, b.descriptors));
  EXPECT_TRUE(torch::equal(a.matchability, b.matchability));
  EXPECT_TRUE(torch::equal(model->DetectorLogits(img), loaded->DetectorLogits(img)));

  // --model resolution: file path and PRESET:FILE.
  TraqPoint resolved = ResolveModel(path.string());
  EXPECT_TRUE(torch::equal(resolved->DetectorLogits(img), model->DetectorLogits(img)));
  TraqPoint resolved2 = ResolveModel("traqpoint-t:" + path.string());
  EXPECT_TRUE(torch::equal(resolved2->Describe(img).descriptors, a.descriptors));
  EXPECT_EQ(ResolveModel("traqpoint-t")->config().name, "traqpoint-t");
  EXPECT_NE(ErrorOf([&] { ResolveModel("no-such-model"); }).find("traqpoint-s"),
            std::string::npos);
}

// "auto" finds the shipped model through TRAQPOINT_MODEL_DIR first, and a .json config gives
// that architecture.
TEST_F(ModelIoTest, AutoResolvesTheShippedModelAndJsonConfigsBuildTheirArchitecture) {
  torch::manual_seed(3);
  TraqPoint model(ModelConfig::Preset("traqpoint-s"));
  model->eval();
  const fs::path shipped = dir_ / "shipped";
  fs::create_directories(shipped);
  SaveModel(shipped / "traqpoint-s.tqp", model);
  ::setenv("TRAQPOINT_MODEL_DIR", shipped.c_str(), 1);
  EXPECT_EQ(fs::path(ResolveAutoModel("auto")), fs::weakly_canonical(shipped / "traqpoint-s.tqp"));
  EXPECT_EQ(ResolveAutoModel("sift"), "sift");
  TraqPoint loaded = ResolveModel("auto");
  const auto img = torch::rand({1, 3, 64, 64});
  torch::NoGradGuard no_grad;
  EXPECT_TRUE(torch::equal(loaded->DetectorLogits(img), model->DetectorLogits(img)));
  ::unsetenv("TRAQPOINT_MODEL_DIR");
  const fs::path cfg = dir_ / "cfg.json";
  std::ofstream(cfg) << R"({"name": "traqpoint-s", "encoder": {"bypass_levels": 2}})";
  EXPECT_EQ(ResolveModel(cfg.string())->config().encoder.bypass_levels, 2);
  std::ofstream(cfg) << R"({"name": "x", "encoder": {"bypass_levels": 9}})";
  EXPECT_NE(ErrorOf([&] { ResolveModel(cfg.string()); }).find("bypass_levels"), std::string::npos);
}

TEST_F(ModelIoTest, ShippedModelSearchPathHasTheInstallAndBuildTreeFolders) {
  ::unsetenv("TRAQPOINT_MODEL_DIR");
  const auto dirs = ShippedModelDirs();
  bool install = false, source = false;
  for (const auto& d : dirs) {
    install = install || d.generic_string().find("share/traqpoint/models") != std::string::npos;
    source = source || fs::weakly_canonical(d) == fs::weakly_canonical(
                                                     fs::path(TRAQPOINT_SOURCE_DIR) / "models");
  }
  EXPECT_TRUE(install);
  EXPECT_TRUE(source);
  // This test binary lives in the build tree: auto finds the checkout's model.
  EXPECT_EQ(FindShippedModel(),
            fs::weakly_canonical(fs::path(TRAQPOINT_SOURCE_DIR) / "models" / "traqpoint-s.tqp"));
}

// `--model x.pth` with a checkpoint cut short: named as a truncated PyTorch checkpoint, not as
// a TraqPoint model file with a bad magic.
// A deepened model has the new blocks (more parameters, the raised depths in its config),
// keeps every tensor of the original bit for bit and, its new blocks being the identity but
// for the 1e-6 layer scale, describes and detects as the original does. Raising a depth by
// training the new block's scale must change the output (the block is really in the path).
TEST_F(ModelIoTest, DeepenedBackboneStartsAsTheOriginalModel) {
  torch::manual_seed(3);
  TraqPoint from(ModelConfig::Preset("traqpoint-t"));
  from->eval();
  TraqPoint grown = DeepenBackbone(from, {1, 2, 1, 3}, 7);
  EXPECT_EQ(grown->config().backbone.depths, (std::vector<int>{1, 2, 1, 3}));
  EXPECT_EQ(from->config().backbone.depths, (std::vector<int>{1, 1, 1, 1}));
  EXPECT_GT(CountParameters(*grown), CountParameters(*from));
  std::map<std::string, torch::Tensor> old_tensors, new_tensors;
  for (const auto& [name, t] : NamedStateTensors(*from)) old_tensors[name] = t;
  for (const auto& [name, t] : NamedStateTensors(*grown)) new_tensors[name] = t;
  for (const auto& [name, t] : old_tensors) {
    ASSERT_TRUE(new_tensors.count(name)) << name;
    EXPECT_TRUE(torch::equal(t, new_tensors.at(name))) << name;
  }
  EXPECT_EQ(new_tensors.size() - old_tensors.size(), 3u * 9u);  // 3 blocks of 9 tensors
  grown->eval();
  torch::NoGradGuard ng;
  const auto img = torch::rand({1, 3, 64, 96});
  const auto a = from->Describe(img).descriptors, b = grown->Describe(img).descriptors;
  EXPECT_LT((a - b).abs().max().item<float>(), 1e-4f * a.abs().max().item<float>());
  EXPECT_TRUE(torch::equal(from->DetectorLogits(img), grown->DetectorLogits(img)));
  std::string gamma;
  for (const auto& [name, t] : new_tensors)
    if (!old_tensors.count(name) && name.find("gamma") != std::string::npos) gamma = name;
  ASSERT_FALSE(gamma.empty());
  new_tensors.at(gamma).detach().fill_(1.0);
  EXPECT_GT((a - grown->Describe(img).descriptors).abs().max().item<float>(),
            1e-3f * a.abs().max().item<float>());
  // Refused: lower depth, wrong length, no growth.
  EXPECT_NE(ErrorOf([&] { DeepenBackbone(from, {1, 0, 1, 1}); }).find("can only grow"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { DeepenBackbone(from, {1, 2, 1}); }).find("give 4 stage depths"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { DeepenBackbone(from, {1, 1, 1, 1}); }).find("already has them"),
            std::string::npos);
}

TEST_F(ModelIoTest, TruncatedPytorchCheckpointIsNamedAsSuch) {
  const fs::path trunc = fs::path(TRAQPOINT_SOURCE_DIR) / "tests/fixtures/pth/truncated.pth";
  const std::string msg = ErrorOf([&] { ResolveModel(trunc.string()); });
  EXPECT_NE(msg.find("truncated.pth"), std::string::npos) << msg;
  EXPECT_NE(msg.find("not a readable PyTorch checkpoint"), std::string::npos) << msg;
  EXPECT_NE(msg.find("truncated or corrupt"), std::string::npos) << msg;
  EXPECT_EQ(msg.find("bad magic"), std::string::npos) << msg;
  const fs::path legacy = fs::path(TRAQPOINT_SOURCE_DIR) / "tests/fixtures/pth/legacy.pth";
  EXPECT_NE(ErrorOf([&] { ResolveModel(legacy.string()); }).find("legacy (pre-1.6"),
            std::string::npos);
}

TEST_F(ModelIoTest, ParseDeviceAcceptsCpuAndRefusesCudaWithoutCudaClearly) {
  EXPECT_EQ(ParseDevice("cpu"), torch::Device(torch::kCPU));
  EXPECT_NE(ErrorOf([] { ParseDevice("gpu"); }).find("--device must be cpu, cuda or cuda:N"),
            std::string::npos);
  EXPECT_NE(ErrorOf([] { ParseDevice("cuda:x"); }).find("index"), std::string::npos);
  if (!torch::cuda::is_available()) {
    const std::string msg = ErrorOf([] { ParseDevice("cuda"); });
    EXPECT_NE(msg.find("--device cuda: this libtorch has no CUDA"), std::string::npos) << msg;
    EXPECT_NE(ErrorOf([] { ParseDevice("cuda:1"); }).find("--device cuda:1"), std::string::npos);
  } else {
    EXPECT_TRUE(ParseDevice("cuda").is_cuda());
    EXPECT_NE(ErrorOf([] { ParseDevice("cuda:99"); }).find("visible"), std::string::npos);
  }
}

TEST_F(ModelIoTest, LoadingAnotherPresetNamesTheTensorAndBothShapes) {
  TraqPoint t(ModelConfig::Preset("traqpoint-t"));
  const fs::path path = dir_ / "t.tqpm";
  SaveModel(path, t);
  TraqPoint s(ModelConfig::Preset("traqpoint-s"));
  const std::string msg = ErrorOf([&] { LoadWeights(s, path); });
  ASSERT_FALSE(msg.empty());
  // traqpoint-s and -t share the detector, so the first misfit is a descriptor tensor.
  EXPECT_NE(msg.find("tensor 'descriptor."), std::string::npos) << msg;
  EXPECT_NE(msg.find("shape ["), std::string::npos) << msg;
  EXPECT_NE(msg.find("expects ["), std::string::npos) << msg;
  EXPECT_NE(msg.find(path.string()), std::string::npos) << msg;
}

TEST_F(ModelIoTest, StrictLoadReportsMissingAndUnexpectedKeys) {
  TraqPoint t(ModelConfig::Preset("traqpoint-t"));
  std::map<std::string, torch::Tensor> sd;
  for (const auto& [k, v] : NamedStateTensors(*t)) sd[k] = v.clone();
  sd.erase("detector.policy_head.weight");
  sd["extra.weight"] = torch::zeros({1});
  const std::string msg = ErrorOf([&] { LoadStateDictInto(*t, sd, true, "test dict"); });
  EXPECT_NE(msg.find("detector.policy_head.weight"), std::string::npos) << msg;
  EXPECT_NE(msg.find("extra.weight"), std::string::npos) << msg;
  const LoadReport r = LoadStateDictInto(*t, sd, false);
  EXPECT_EQ(r.missing, std::vector<std::string>{"detector.policy_head.weight"});
  EXPECT_EQ(r.unexpected, std::vector<std::string>{"extra.weight"});
  // Dtype conversion: a double tensor loads into a float parameter.
  sd["detector.policy_head.weight"] =
      torch::ones(t->detector()->policy_head->weight.sizes(), torch::kFloat64);
  LoadStateDictInto(*t, sd, false);
  EXPECT_EQ(t->detector()->policy_head->weight.sum().item<float>(),
            float(t->detector()->policy_head->weight.numel()));
}

TEST_F(ModelIoTest, CorruptAndTruncatedFilesGiveClearErrors) {
  TraqPoint t(ModelConfig::Preset("traqpoint-t"));
  const fs::path good = dir_ / "good.tqpm";
  SaveModel(good, t);
  std::string bytes;
  {
    std::ifstream in(good, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  auto write = [&](const std::string& name, const std::string& content) {
    const fs::path p = dir_ / name;
    std::ofstream(p, std::ios::binary) << content;
    return p;
  };
  const fs::path trunc = write("trunc.tqpm", bytes.substr(0, bytes.size() - 100));
  EXPECT_NE(ErrorOf([&] { LoadModel(trunc); }).find("truncated"), std::string::npos);
  const fs::path tiny = write("tiny.tqpm", bytes.substr(0, 10));
  EXPECT_NE(ErrorOf([&] { LoadModel(tiny); }).find("truncated"), std::string::npos);
  std::string bad = bytes;
  bad[0] = 'X';
  const fs::path magic = write("magic.tqpm", bad);
  EXPECT_NE(ErrorOf([&] { LoadModel(magic); }).find("bad magic"), std::string::npos);
  bad = bytes;
  bad[24] = '#';  // first byte of the JSON header
  const fs::path json = write("json.tqpm", bad);
  EXPECT_NE(ErrorOf([&] { LoadModel(json); }).find("corrupt JSON"), std::string::npos);
  EXPECT_NE(ErrorOf([&] { LoadModel(dir_ / "missing.tqpm"); }).find("not found"),
            std::string::npos);
}

TEST_F(ModelIoTest, RegisteredReaderLoadsForeignFiles) {
  TraqPoint t(ModelConfig::Preset("traqpoint-t"));
  std::map<std::string, torch::Tensor> sd;
  for (const auto& [k, v] : NamedStateTensors(*t)) sd[k] = torch::full_like(v, 0.25);
  RegisterStateDictReader(".fakepth", [&](const fs::path&) { return sd; });
  const fs::path p = dir_ / "w.fakepth";
  std::ofstream(p) << "x";
  TraqPoint m = ResolveModel("traqpoint-t:" + p.string());
  EXPECT_FLOAT_EQ(m->detector()->policy_head->weight.mean().item<float>(), 0.25f);
}

}  // namespace
}  // namespace traqpoint
