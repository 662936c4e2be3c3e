// Parity of the checkpoint reader and the network with the reference implementation, on the
// fixtures of ../shared/parity (skipped when they are absent). Tolerances: parity/README.md §5.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>

#include "traqpoint/model/model_io.h"
#include "traqpoint/model/name_map.h"
#include "traqpoint/model/pytorch_checkpoint.h"
#include "traqpoint/model/traqpoint.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/json.h"

namespace traqpoint {
namespace {

namespace fs = std::filesystem;

fs::path ParityDir() {
  if (const char* shared = std::getenv("TRAQPOINT_SHARED")) {
    if (fs::exists(fs::path(shared) / "parity")) return fs::path(shared) / "parity";
  }
  const fs::path p = fs::path(TRAQPOINT_SOURCE_DIR) / ".." / "shared" / "parity";
  return fs::exists(p / "model_fixture.npz") ? p : fs::path();
}

#define REQUIRE_PARITY_FIXTURES()                                                          \
  if (ParityDir().empty())                                                                 \
  GTEST_SKIP() << "parity fixtures not found (set TRAQPOINT_SHARED or put them in "         \
                  "../shared/parity)"

// The fixture npz files are plain zips of version-1 .npy members (parity/README.md); the
// model layer cannot use the data layer's reader, so this is a small local one.
std::map<std::string, torch::Tensor> ReadNpzTensors(const fs::path& path) {
  ZipReader zip(path);
  std::map<std::string, torch::Tensor> out;
  for (const auto& e : zip.entries()) {
    const uint8_t* d = zip.Data(e, /*verify_crc=*/false);
    THROW_CHECK(std::memcmp(d, "\x93NUMPY", 6) == 0, e.name);
    const uint16_t hlen = d[8] | (d[9] << 8);
    const std::string header(reinterpret_cast<const char*>(d + 10), hlen);
    std::smatch m;
    THROW_CHECK(std::regex_search(header, m, std::regex("'descr': *'([^']+)'")), header);
    const std::string descr = m[1];
    THROW_CHECK(std::regex_search(header, m, std::regex("'shape': *\\(([^)]*)\\)")), header);
    std::vector<int64_t> shape;
    const std::string dims = m[1];
    const std::regex digits("\\d+");
    for (std::sregex_iterator it(dims.begin(), dims.end(), digits), end; it != end; ++it)
      shape.push_back(std::stoll(it->str()));
    const std::map<std::string, torch::ScalarType> types = {
        {"<f4", torch::kFloat32}, {"<f8", torch::kFloat64}, {"<i8", torch::kInt64},
        {"|u1", torch::kUInt8},   {"|b1", torch::kBool},    {"<i4", torch::kInt32}};
    THROW_CHECK(types.count(descr), descr);
    std::string name = e.name.substr(0, e.name.size() - 4);  // drop ".npy"
    out[name] = torch::from_blob(const_cast<uint8_t*>(d + 10 + hlen), shape,
                                 torch::TensorOptions().dtype(types.at(descr)))
                    .clone();
  }
  return out;
}

double MaxAbsDiff(const torch::Tensor& a, const torch::Tensor& b) {
  EXPECT_EQ(a.sizes(), b.sizes());
  if (a.sizes() != b.sizes()) return INFINITY;
  return (a.to(torch::kFloat64) - b.to(torch::kFloat64)).abs().max().item<double>();
}

#define EXPECT_CLOSE(ours, ref, tol)                                               \
  do {                                                                             \
    const double d_ = MaxAbsDiff((ours).contiguous(), (ref));                      \
    EXPECT_LE(d_, (tol)) << #ours << " vs fixture";                                \
    std::printf("[ parity ] %-28s max |diff| = %.3g (tol %.1g)\n", #ref, d_, (tol)); \
  } while (0)

struct Fixture {
  std::map<std::string, torch::Tensor> npz;
  torch::Tensor rgb01;  // [2,3,160,224]
};

const Fixture& GetFixture() {
  static const Fixture f = [] {
    Fixture x;
    x.npz = ReadNpzTensors(ParityDir() / "model_fixture.npz");
    x.rgb01 = x.npz.at("input_rgb_u8").permute({0, 3, 1, 2}).to(torch::kFloat32).div(255.0)
                  .contiguous();
    return x;
  }();
  return f;
}

TraqPoint LoadReducedModel() {
  TraqPoint m = LoadReferenceCheckpoint(ParityDir() / "reduced_model_state_dict.pth");
  m->eval();
  return m;
}

TEST(ParityCheckpoint, ReducedPthEqualsNpz) {
  REQUIRE_PARITY_FIXTURES();
  const PytorchCheckpoint c = ReadPytorchCheckpoint(ParityDir() / "reduced_model_state_dict.pth");
  const auto ref = ReadNpzTensors(ParityDir() / "reduced_model_state_dict.npz");
  EXPECT_EQ(c.archive_stem, "reduced_model_state_dict");
  EXPECT_EQ(c.tensors.size(), 174u);
  EXPECT_EQ(ref.size(), 174u);
  EXPECT_EQ(c.num_storages, 174u);  // README: no views, no shared storages
  const auto ours = CheckpointToTorch(c);
  int nbt = 0;
  for (const auto& [name, t] : ours) {
    ASSERT_TRUE(ref.count(name)) << name;
    const torch::Tensor& r = ref.at(name);
    EXPECT_EQ(t.scalar_type(), r.scalar_type()) << name;
    const bool is_nbt = name.find("num_batches_tracked") != std::string::npos;
    nbt += is_nbt;
    // The npz stores the 0-d counters as shape (1,); the .pth keeps them 0-d, as torch does.
    EXPECT_EQ(t.sizes(), is_nbt ? torch::IntArrayRef{} : r.sizes()) << name;
    EXPECT_TRUE(torch::equal(t.flatten(), r.flatten())) << name;  // bit-exact
  }
  EXPECT_EQ(nbt, 10);
}

TEST(ParityCheckpoint, ReducedConfigIsInferredAndLoadsStrictly) {
  REQUIRE_PARITY_FIXTURES();
  NameMapReport report;
  const auto tensors = ReadReferenceStateDict(ParityDir() / "reduced_model_state_dict.pth", &report);
  const ModelConfig cfg = InferConfigFromStateDict(tensors);
  EXPECT_EQ(cfg.name, "reference-reduced");
  EXPECT_EQ(cfg.ToJson(), ReferenceReducedConfig().ToJson());
  EXPECT_EQ(report.stripped_prefix, "");
  // The fixture holds dino.norm only or both; either way both of our keys are filled.
  EXPECT_TRUE(tensors.count("descriptor.backbone.0.dino.norm.weight"));
  EXPECT_TRUE(tensors.count("descriptor.backbone.0.dino.norms.3.weight"));
  TraqPoint model = LoadReducedModel();
  // Every loaded tensor equals the file's.
  for (const auto& [name, t] : NamedStateTensors(*model))
    EXPECT_TRUE(torch::equal(t, tensors.at(name).to(t.scalar_type()))) << name;
}

TEST(ParityCheckpoint, ModelIoDetectsPthByContent) {
  REQUIRE_PARITY_FIXTURES();
  // --model / LoadModel: a torch.save file under any name, architecture from the shapes.
  const fs::path copy = fs::temp_directory_path() / "traqpoint_parity_reduced.weights";
  fs::copy_file(ParityDir() / "reduced_model_state_dict.pth", copy,
                fs::copy_options::overwrite_existing);
  TraqPoint m = LoadModel(copy);
  EXPECT_EQ(m->config().name, "reference-reduced");
  TraqPoint r = ResolveModel(copy.string());
  EXPECT_EQ(r->config().name, "reference-reduced");
  // The wrong architecture fails on the first mismatching tensor, naming both shapes.
  TraqPoint t(ModelConfig::Preset("traqpoint-t"));
  try {
    LoadWeights(t, copy);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("shape mismatch"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("the model expects"), std::string::npos) << e.what();
  }
  fs::remove(copy);
}

TEST(ParityCheckpoint, OfficialLayoutMapsToTraqPointB) {
  REQUIRE_PARITY_FIXTURES();
  // The released files cannot be downloaded here; their layout is official_base_keys.json.
  // Stand-in tensors of those shapes (zero-strided, no memory) must map onto traqpoint-b.
  const Json j = ReadJsonFile(ParityDir() / "official_base_keys.json");
  std::vector<std::pair<std::string, torch::Tensor>> sd;
  for (const auto& e : j.at("entries")) {
    const auto shape = e.at("shape").get<std::vector<int64_t>>();
    const auto dtype = e.at("dtype") == "int64" ? torch::kInt64 : torch::kFloat32;
    sd.emplace_back(e.at("key").get<std::string>(),
                    torch::zeros({}, torch::TensorOptions().dtype(dtype)).expand(shape));
  }
  ASSERT_EQ(sd.size(), 494u);
  NameMapReport report;
  const auto mapped = MapReferenceStateDict(sd, &report);
  EXPECT_TRUE(report.filled.empty());
  EXPECT_EQ(mapped.size(), 494u);
  EXPECT_EQ(InferConfigFromStateDict(mapped).name, "traqpoint-b");
  // Also under a DDP prefix and a {"state_dict": ...} wrapper.
  for (const std::string prefix : {"module.", "state_dict.", "model.module."}) {
    auto wrapped = sd;
    for (auto& [k, t] : wrapped) k = prefix + k;
    if (prefix != "module.") wrapped.emplace_back("epoch", torch::zeros({}));  // a sibling
    NameMapReport r;
    const auto m = MapReferenceStateDict(wrapped, &r);
    EXPECT_EQ(r.stripped_prefix, prefix);
    EXPECT_EQ(InferConfigFromStateDict(m).name, "traqpoint-b") << prefix;
  }
}

TEST(ParityModel, DescriptorBranch) {
  REQUIRE_PARITY_FIXTURES();
  torch::NoGradGuard ng;
  const Fixture& f = GetFixture();
  const auto& n = f.npz;
  TraqPoint model = LoadReducedModel();
  const DescribeIntermediates d = model->DescribeDebug(f.rgb01);
  ASSERT_EQ(d.backbone_levels.size(), 4u);
  for (int l = 0; l < 4; ++l)
    EXPECT_CLOSE(d.backbone_levels[l], n.at("backbone_l" + std::to_string(l)), 1e-5);
  ASSERT_EQ(d.pos.size(), 4u);
  ASSERT_EQ(d.srcs.size(), 4u);
  EXPECT_CLOSE(d.pos[2], n.at("pos_l2_b0"), 1e-5);
  EXPECT_CLOSE(d.pos[3], n.at("pos_l3_b0"), 1e-5);
  EXPECT_CLOSE(d.srcs[2], n.at("src_l2"), 1e-5);
  EXPECT_CLOSE(d.srcs[3], n.at("src_l3"), 1e-5);
  const auto shapes = n.at("spatial_shapes");
  ASSERT_EQ(d.spatial_shapes.size(), 4u);
  for (int l = 0; l < 4; ++l) {
    EXPECT_EQ(d.spatial_shapes[l].first, shapes[l][0].item<int64_t>());
    EXPECT_EQ(d.spatial_shapes[l].second, shapes[l][1].item<int64_t>());
    EXPECT_EQ(d.level_start_index[l], n.at("level_start_index")[l].item<int64_t>());
  }
  EXPECT_CLOSE(d.encoder_out, n.at("encoder_out"), 5e-5);
  EXPECT_CLOSE(d.dense.descriptors, n.at("desc_map"), 5e-5);
  EXPECT_CLOSE(d.dense.matchability, n.at("matchability"), 1e-5);
}

TEST(ParityModel, DetectorEvalMode) {
  REQUIRE_PARITY_FIXTURES();
  torch::NoGradGuard ng;
  const Fixture& f = GetFixture();
  const auto& n = f.npz;
  TraqPoint model = LoadReducedModel();
  const torch::Tensor logits = model->DetectorLogits(f.rgb01);
  EXPECT_CLOSE(logits, n.at("det_eval_logits"), 1e-5);
  EXPECT_CLOSE(torch::sigmoid(logits), n.at("det_eval_sigmoid"), 1e-5);
  EXPECT_CLOSE(GlobalLogSoftmax(logits), n.at("det_evalbn_log_softmax"), 1e-5);
  // Reference eval outputs 1/2: per-image min-max policy and its clamped log.
  const auto flat = logits.flatten(1);
  const auto mn = std::get<0>(flat.min(1, true)), mx = std::get<0>(flat.max(1, true));
  const auto policy = ((flat - mn) / (mx - mn).clamp_min(1e-6)).view_as(logits);
  EXPECT_CLOSE(policy, n.at("det_eval_policy_minmax"), 1e-5);
  const auto mask = n.at("det_eval_policy_minmax") > 1e-6;
  const auto logp = torch::log(policy.clamp_min(1e-8));
  EXPECT_CLOSE(logp.masked_select(mask), n.at("det_eval_log_policy_minmax").masked_select(mask),
               1e-4);
}

TEST(ParityModel, DetectorTrainModeBatchNorm) {
  REQUIRE_PARITY_FIXTURES();
  torch::NoGradGuard ng;
  const Fixture& f = GetFixture();
  TraqPoint model = LoadReducedModel();
  model->train();  // BatchNorm uses the statistics of this 2-image batch
  const torch::Tensor logits = model->DetectorLogits(f.rgb01);
  EXPECT_CLOSE(logits, f.npz.at("det_train_logits"), 1e-5);
  EXPECT_CLOSE(GlobalLogSoftmax(logits), f.npz.at("det_train_log_softmax"), 1e-5);
}

}  // namespace
}  // namespace traqpoint
