// Parity of detection, descriptor sampling, the reference coordinate quirk and dual-softmax
// matching with the reference implementation (../shared/parity/model_fixture.npz; skipped when
// absent). Tolerances: parity/README.md §5.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <set>

#include "traqpoint/data/npy.h"
#include "traqpoint/features/detect.h"
#include "traqpoint/features/matcher.h"
#include "traqpoint/features/traqpoint_extractor.h"
#include "traqpoint/model/name_map.h"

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

#define REQUIRE_PARITY_FIXTURES()                                                  \
  if (ParityDir().empty())                                                         \
  GTEST_SKIP() << "parity fixtures not found (set TRAQPOINT_SHARED or put them in " \
                  "../shared/parity)"

torch::Tensor ToTensor(const NpyArray& a) {
  torch::ScalarType t = torch::kFloat32;
  switch (a.dtype) {
    case NpyDtype::kFloat32: t = torch::kFloat32; break;
    case NpyDtype::kFloat64: t = torch::kFloat64; break;
    case NpyDtype::kInt64: t = torch::kInt64; break;
    case NpyDtype::kInt32: t = torch::kInt32; break;
    case NpyDtype::kUInt8: t = torch::kUInt8; break;
    case NpyDtype::kBool: t = torch::kBool; break;
    default: ADD_FAILURE() << "unexpected dtype";
  }
  return torch::from_blob(const_cast<uint8_t*>(a.bytes.data()), a.shape,
                          torch::TensorOptions().dtype(t))
      .clone();
}

const std::map<std::string, torch::Tensor>& Npz() {
  static const std::map<std::string, torch::Tensor> m = [] {
    std::map<std::string, torch::Tensor> out;
    for (const auto& [k, v] : ReadNpz(ParityDir() / "model_fixture.npz")) out[k] = ToTensor(v);
    return out;
  }();
  return m;
}

void Report(const char* what, double d, double tol) {
  std::printf("[ parity ] %-30s max |diff| = %.3g (tol %.1g)\n", what, d, tol);
  EXPECT_LE(d, tol) << what;
}

// For every row of `ours` [N,2], the index of the nearest row of `ref` [M,2]; the distance
// must be tiny and the pairing one-to-one (keypoints compared as sets).
std::vector<int64_t> PairNearest(const torch::Tensor& ours, const torch::Tensor& ref,
                                 double tol_px, const char* what) {
  const auto d = torch::cdist(ours.to(torch::kFloat64), ref.to(torch::kFloat64));
  const auto [dist, idx] = d.min(1);
  Report(what, dist.max().item<double>(), tol_px);
  std::vector<int64_t> out(idx.data_ptr<int64_t>(), idx.data_ptr<int64_t>() + idx.numel());
  EXPECT_EQ(std::set<int64_t>(out.begin(), out.end()).size(), out.size()) << what;
  return out;
}

double MaxDiff(const torch::Tensor& a, const torch::Tensor& b) {
  EXPECT_EQ(a.sizes(), b.sizes());
  if (a.sizes() != b.sizes()) return INFINITY;
  return (a.to(torch::kFloat64) - b.to(torch::kFloat64)).abs().max().item<double>();
}

cv::Mat ToMat(const torch::Tensor& t) {  // [N,D] float -> CV_32F copy
  const auto c = t.to(torch::kFloat32).contiguous();
  return cv::Mat(static_cast<int>(c.size(0)), static_cast<int>(c.size(1)), CV_32F,
                 const_cast<float*>(c.data_ptr<float>()))
      .clone();
}

// Dual-softmax matches of descriptors given in FIXTURE keypoint order, compared with the
// fixture's (i, j) list and confidences.
void CheckMatches(const torch::Tensor& d0, const torch::Tensor& d1, float thr,
                  const std::string& inds_key, const std::string& conf_key, double conf_tol) {
  MatcherOptions mo;
  mo.min_probability = thr;
  const Matches m = MatchDescriptors(ToMat(d0), ToMat(d1), mo);
  const auto inds = Npz().at(inds_key);
  const auto conf = Npz().at(conf_key);
  std::set<std::pair<int64_t, int64_t>> ref, ours;
  for (int64_t k = 0; k < inds.size(0); ++k)
    ref.emplace(inds[k][0].item<int64_t>(), inds[k][1].item<int64_t>());
  double max_conf = 0;
  for (size_t i = 0; i < m.matches0.size(); ++i) {
    if (m.matches0[i] < 0) continue;
    ours.emplace(i, m.matches0[i]);
    for (int64_t k = 0; k < inds.size(0); ++k)
      if (inds[k][0].item<int64_t>() == int64_t(i) && inds[k][1].item<int64_t>() == m.matches0[i])
        max_conf = std::max(max_conf, std::abs(double(m.scores0[i]) - conf[k].item<double>()));
  }
  EXPECT_EQ(ours, ref) << inds_key << ": " << ours.size() << " vs " << ref.size() << " matches";
  Report((conf_key + " (" + std::to_string(ours.size()) + " matches)").c_str(), max_conf,
         conf_tol);
}

// Runs detection + description on the given dense maps and compares everything downstream.
void CheckDownstream(const torch::Tensor& sigmoid, const torch::Tensor& desc_map,
                     double desc_tol) {
  const auto& n = Npz();
  const int64_t H = sigmoid.size(2), W = sigmoid.size(3);
  DetectOptions o;
  o.top_k = 512;
  o.score_threshold = 0.0f;  // detection_threshold 0.0 (scores > 0)
  const Detections det = SoftDetect(sigmoid, o);
  const auto dense = torch::nn::functional::normalize(
      desc_map, torch::nn::functional::NormalizeFuncOptions().dim(1));
  std::vector<torch::Tensor> descs(2);
  for (int b = 0; b < 2; ++b) {
    // Peaks: the same set (the order differs only at ulp-level ties).
    const auto p = det.peaks[b];
    const auto rp = n.at("nms_topk_flat_idx")[b];
    std::set<int64_t> ours(p.data_ptr<int64_t>(), p.data_ptr<int64_t>() + p.numel());
    std::set<int64_t> ref(rp.data_ptr<int64_t>(), rp.data_ptr<int64_t>() + rp.numel());
    EXPECT_EQ(ours, ref) << "image " << b;
    EXPECT_EQ(det.valid[b].sum().item<int64_t>(), n.at("kpt_valid_count")[b].item<int64_t>());

    // Keypoints: ours are pixels of the map; the fixture's are normalised by (w-1).
    const auto ref_norm = n.at("kpts_norm")[b];
    const auto ref_map_px = torch::stack(
        {(ref_norm.select(1, 0) + 1) / 2 * (W - 1), (ref_norm.select(1, 1) + 1) / 2 * (H - 1)}, 1);
    const auto kp = det.keypoints[b];
    const auto pair = PairNearest(kp, ref_map_px, 1e-3, "keypoints (map px)");
    const auto idx = torch::tensor(pair);
    Report("kpt_scores", MaxDiff(det.scores[b], n.at("kpt_scores")[b].index_select(0, idx)), 1e-5);
    Report("kpt_dispersity",
           MaxDiff(det.dispersity[b], n.at("kpt_dispersity")[b].index_select(0, idx)), 1e-5);

    // The reference's pixel output: normalised with (w-1), denormalised with w.
    const auto px = MapToOriginal(kp, int(W), int(H), int(W), int(H), /*reference_quirk=*/true);
    Report("kpts_px (quirk)", MaxDiff(px, n.at("kpts_px")[b].index_select(0, idx)), 1e-3);

    // Descriptors sampled at those (quirky) pixels of the image, grid 2p/(W-1)-1.
    const auto d = SampleDescriptors(dense.slice(0, b, b + 1), px.unsqueeze(0), int(W), int(H))[0];
    Report("kpt_desc", MaxDiff(d, n.at("kpt_desc")[b].index_select(0, idx)), desc_tol);
    // In fixture order for the matcher.
    descs[b] = torch::zeros_like(d).index_copy_(0, idx, d);
  }
  // Our descriptors differ from the reference's by ~1e-6; through S = 20 d0.d1 that moves P by
  // up to ~3e-6 (measured), so the confidences are held to 1e-5 here. The matcher alone, on
  // the reference's own descriptors, is held to the README's 1e-6 (MatcherOnReferenceDescriptors).
  CheckMatches(descs[0], descs[1], 0.01f, "match_inds", "match_conf", 1e-5);
  CheckMatches(descs[0], descs[1], 0.0f, "match_inds_thr0", "match_conf_thr0", 1e-5);
}

// The dual-softmax matcher alone, on the reference's descriptors (fixture keypoint order).
TEST(ParityFeatures, MatcherOnReferenceDescriptors) {
  REQUIRE_PARITY_FIXTURES();
  const auto d0 = Npz().at("kpt_desc")[0].contiguous();
  const auto d1 = Npz().at("kpt_desc")[1].contiguous();
  CheckMatches(d0, d1, 0.01f, "match_inds", "match_conf", 1e-6);
  CheckMatches(d0, d1, 0.0f, "match_inds_thr0", "match_conf_thr0", 1e-6);
}

// Features code alone, on the reference's own dense maps.
TEST(ParityFeatures, DetectDescribeMatchOnReferenceMaps) {
  REQUIRE_PARITY_FIXTURES();
  torch::NoGradGuard ng;
  CheckDownstream(Npz().at("det_eval_sigmoid"), Npz().at("desc_map"), 1e-4);
}

// Our network on the fixture inputs, then the same checks (model + features together).
TEST(ParityFeatures, EndToEndWithReducedCheckpoint) {
  REQUIRE_PARITY_FIXTURES();
  torch::NoGradGuard ng;
  TraqPoint model = LoadReferenceCheckpoint(ParityDir() / "reduced_model_state_dict.pth");
  model->eval();
  const auto rgb01 =
      Npz().at("input_rgb_u8").permute({0, 3, 1, 2}).to(torch::kFloat32).div(255.0).contiguous();
  const auto sigmoid = torch::sigmoid(model->DetectorLogits(rgb01));
  const auto dense = model->Describe(rgb01);
  CheckDownstream(sigmoid, dense.descriptors, 1e-4);
}

// The extractor as `traqpoint extract` runs it, with the reference quirk on.
TEST(ParityFeatures, ExtractorReproducesReferenceExtract) {
  REQUIRE_PARITY_FIXTURES();
  TraqPoint model = LoadReferenceCheckpoint(ParityDir() / "reduced_model_state_dict.pth");
  ExtractorOptions eo;
  eo.max_keypoints = 512;
  eo.score_threshold = 0.0f;
  eo.reference_coordinate_quirk = true;
  DetectOptions d;
  d.top_k = 512;
  TraqPointExtractor extractor(model, eo, d);
  for (int b = 0; b < 2; ++b) {
    const auto rgb = Npz().at("input_rgb_u8")[b].contiguous();
    cv::Mat rgb_mat(160, 224, CV_8UC3, rgb.data_ptr<uint8_t>()), bgr;
    cv::cvtColor(rgb_mat, bgr, cv::COLOR_RGB2BGR);
    const Features f = extractor.Extract(bgr);
    ASSERT_EQ(f.size(), 512);
    const auto kp = torch::from_blob(f.keypoints.data, {512, 2}, torch::kFloat32).clone();
    const auto pair = PairNearest(kp, Npz().at("kpts_px")[b], 1e-3, "extract: keypoints px");
    const auto idx = torch::tensor(pair);
    const auto sc = torch::from_blob(f.scores.data, {512}, torch::kFloat32).clone();
    Report("extract: scores", MaxDiff(sc, Npz().at("kpt_scores")[b].index_select(0, idx)), 1e-5);
    const auto de = torch::from_blob(f.descriptors.data, {512, f.descriptors.cols}, torch::kFloat32);
    Report("extract: descriptors", MaxDiff(de, Npz().at("kpt_desc")[b].index_select(0, idx)), 1e-4);
  }
}

}  // namespace
}  // namespace traqpoint
