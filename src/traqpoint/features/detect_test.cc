// Tests of soft detection (NMS, border, top-k, soft-argmax) and descriptor sampling on
// hand-made maps.
#include "traqpoint/features/detect.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <cstring>
#include <opencv2/imgproc.hpp>
#include <limits>

#include "traqpoint/features/traqpoint_extractor.h"
#include "traqpoint/util/check.h"

namespace traqpoint {
namespace {

torch::Tensor Map(int h, int w) { return torch::zeros({1, 1, h, w}); }

TEST(SimpleNms, KeepsMaximaAndReadmitsPeaksHiddenBySuppressedNeighbours) {
  torch::Tensor s = Map(5, 12);
  s[0][0][2][2] = 0.9f;  // A: global max
  s[0][0][2][4] = 0.8f;  // B: within A's window -> suppressed
  s[0][0][2][6] = 0.7f;  // C: B is in its window, but B is suppressed -> kept in round 1
  s[0][0][2][10] = 0.6f; // D: isolated
  const torch::Tensor one_round = SimpleNms(s, 2, 1);
  EXPECT_FLOAT_EQ(one_round[0][0][2][2].item<float>(), 0.9f);
  EXPECT_FLOAT_EQ(one_round[0][0][2][4].item<float>(), 0.0f);
  EXPECT_FLOAT_EQ(one_round[0][0][2][6].item<float>(), 0.7f);
  EXPECT_FLOAT_EQ(one_round[0][0][2][10].item<float>(), 0.6f);
  EXPECT_EQ((one_round > 0).sum().item<int64_t>(), 3);
  // Without suppression rounds C is not a local maximum (B is in its window).
  const torch::Tensor plain = SimpleNms(s, 2, 0);
  EXPECT_FLOAT_EQ(plain[0][0][2][6].item<float>(), 0.0f);
  EXPECT_EQ((plain > 0).sum().item<int64_t>(), 2);
}

// The OpenCV path equals the tensor ops on maps with plateaus (ties), maxima at the border,
// -inf and exact zeros, for every radius and round count the options allow.
TEST(SimpleNms, OpenCvPathEqualsTheTensorOps) {
  torch::manual_seed(4);
  auto s = (torch::rand({2, 1, 37, 53}) * 8).floor() / 8;  // many equal neighbours
  s[0][0][0][0] = 2.0f;
  s[1][0][36][52] = 2.0f;
  s[0][0][10].fill_(0.0f);
  s[1][0][20][7] = -std::numeric_limits<float>::infinity();
  for (int radius : {1, 2, 4}) {
    for (int rounds : {0, 1, 2, 3}) {
      const auto fast = SimpleNms(s, radius, rounds);
      const auto ref = SimpleNmsTensors(s, radius, rounds);
      EXPECT_TRUE(torch::equal(fast, ref)) << "radius " << radius << " rounds " << rounds;
    }
  }
  // A transposed (non-contiguous) batch goes through the same path.
  const auto t = s.transpose(2, 3);
  EXPECT_TRUE(torch::equal(SimpleNms(t, 2, 2), SimpleNmsTensors(t, 2, 2)));
}

// The one-pass image conversion equals converting with OpenCV and tensor ops (cvtColor to
// RGB, float, / 255), bit for bit, for every byte value and 1, 3 and 4 channels, in both
// layouts.
TEST(ImageToTensor, EqualsCvtColorAndTensorOps) {
  for (const int channels : {1, 3, 4}) {
    cv::Mat img(16, 19, CV_8UC(channels));
    for (int y = 0; y < img.rows; ++y)
      for (int x = 0; x < img.cols; ++x)
        for (int c = 0; c < channels; ++c)
          img.ptr<uint8_t>(y)[x * channels + c] = uint8_t((y * img.cols + x + 85 * c) % 256);
    cv::Mat rgb;
    const int code = channels == 1 ? cv::COLOR_GRAY2RGB
                                   : (channels == 3 ? cv::COLOR_BGR2RGB : cv::COLOR_BGRA2RGB);
    cv::cvtColor(img, rgb, code);
    const auto ref = torch::from_blob(rgb.data, {rgb.rows, rgb.cols, 3}, torch::kUInt8)
                         .permute({2, 0, 1})
                         .unsqueeze(0)
                         .to(torch::kFloat)
                         .div_(255.0f);
    const auto t = ImageToTensor(img);
    ASSERT_EQ(t.sizes(), ref.sizes());
    EXPECT_TRUE(t.is_contiguous());
    EXPECT_TRUE(torch::equal(t, ref)) << channels << " channels";
    const auto cl = ImageToTensor(img, torch::MemoryFormat::ChannelsLast);  // interleaved
    EXPECT_TRUE(cl.is_contiguous(torch::MemoryFormat::ChannelsLast));
    EXPECT_TRUE(torch::equal(cl, ref)) << channels << " channels, channels-last";
  }
  EXPECT_THROW(ImageToTensor(cv::Mat(4, 4, CV_8UC2)), Error);
  EXPECT_THROW(ImageToTensor(cv::Mat(4, 4, CV_32FC3)), Error);
}

TEST(ZeroBorder, ZeroesAsymmetricBorders) {
  torch::Tensor m = torch::ones({1, 1, 10, 12});
  ZeroBorder(m, 3, 2);
  // Rows 0..2 and 8..9, cols 0..2 and 10..11 are zero; the rest is one.
  EXPECT_EQ(m.sum().item<float>(), float((10 - 5) * (12 - 5)));
  EXPECT_EQ(m[0][0][3][3].item<float>(), 1.0f);
  EXPECT_EQ(m[0][0][7][9].item<float>(), 1.0f);
  EXPECT_EQ(m[0][0][2][5].item<float>(), 0.0f);
  EXPECT_EQ(m[0][0][8][5].item<float>(), 0.0f);
  EXPECT_EQ(m[0][0][5][10].item<float>(), 0.0f);
}

TEST(SoftDetect, TopKOrderBorderAndThreshold) {
  torch::Tensor s = Map(16, 16);
  s[0][0][5][5] = 0.5f;
  s[0][0][10][12] = 0.9f;  // x = 12 = W-4: inside the 2-px right border
  s[0][0][8][2] = 0.99f;   // x = 2: inside the 3-px left border -> removed
  s[0][0][13][8] = 0.3f;   // y = 13 = H-3: kept; y = 14 would be removed
  s[0][0][14][4] = 0.95f;  // y = 14: removed
  DetectOptions o;
  o.top_k = 3;
  o.score_threshold = 0.31f;
  const Detections d = SoftDetect(s, o);
  ASSERT_EQ(d.peaks.size(1), 3);
  EXPECT_EQ(d.peaks[0][0].item<int64_t>(), 10 * 16 + 12);
  EXPECT_EQ(d.peaks[0][1].item<int64_t>(), 5 * 16 + 5);
  EXPECT_EQ(d.peaks[0][2].item<int64_t>(), 13 * 16 + 8);
  // Isolated peaks: the soft-argmax residual is 0 by symmetry and the score is the peak.
  EXPECT_NEAR(d.keypoints[0][0][0].item<float>(), 12.0f, 1e-5);
  EXPECT_NEAR(d.keypoints[0][0][1].item<float>(), 10.0f, 1e-5);
  EXPECT_NEAR(d.scores[0][0].item<float>(), 0.9f, 1e-6);
  EXPECT_TRUE(d.valid[0][1].item<bool>());
  EXPECT_FALSE(d.valid[0][2].item<bool>());  // 0.3 <= 0.31, applied after top-k
}

// The top-k ranks only the NMS map's positive entries when there are at least k of them
// (TopKOfPeaks), and the whole map otherwise: both give torch::topk's peaks, in its order,
// batch rows with many and with few peaks in the same call.
TEST(SoftDetect, TopKOfThePeaksEqualsTheFullTopK) {
  torch::manual_seed(3);
  auto s = torch::rand({2, 1, 48, 64});
  s[1].zero_();
  s[1][0][20][30] = 0.7f;  // row 1: two peaks, fewer than k
  s[1][0][30][10] = 0.4f;
  DetectOptions o;
  o.top_k = 40;
  const Detections d = SoftDetect(s, o);
  auto nms = SimpleNms(s, o.nms_radius, o.nms_rounds);
  ZeroBorder(nms, o.border_top_left, o.border_bottom_right);
  const auto flat = nms.view({2, -1});
  ASSERT_GT((flat[0] > 0).sum().item<int64_t>(), 2 * o.top_k);  // row 0: the candidate path
  const auto full = std::get<1>(torch::topk(flat, o.top_k, 1));
  EXPECT_TRUE(torch::equal(d.peaks[0], full[0]));
  EXPECT_EQ(d.peaks[1][0].item<int64_t>(), 20 * 64 + 30);
  EXPECT_EQ(d.peaks[1][1].item<int64_t>(), 30 * 64 + 10);
  EXPECT_TRUE(d.valid[1][1].item<bool>());
  EXPECT_FALSE(d.valid[1][2].item<bool>());  // a zero of the map: not a peak
}

TEST(SoftDetect, SoftArgmaxResidualMatchesHandComputation) {
  torch::Tensor s = Map(12, 12);
  s[0][0][6][6] = 1.0f;
  s[0][0][6][7] = 0.9f;  // right neighbour (dx = +1, dy = 0)
  s[0][0][7][5] = 0.8f;  // dx = -1, dy = +1
  DetectOptions o;
  o.top_k = 1;
  const Detections d = SoftDetect(s, o);
  ASSERT_EQ(d.peaks[0][0].item<int64_t>(), 6 * 12 + 6);
  const double t = 0.1;
  const double e_c = 1.0, e_r = std::exp((0.9 - 1) / t), e_d = std::exp((0.8 - 1) / t);
  const double e_0 = std::exp((0.0 - 1) / t);  // the other 22 cells of the 5x5 window
  // Sum of dx (and dy) over all 25 cells is 0; remove the three non-zero cells.
  const double sum_e = e_c + e_r + e_d + 22 * e_0;
  const double sx = e_r * 1 + e_d * -1 + e_0 * (0 - 1 - (-1) - 0);
  const double sy = e_d * 1 + e_0 * (0 - 0 - 1);
  const double rx = sx / sum_e, ry = sy / sum_e;
  EXPECT_NEAR(d.keypoints[0][0][0].item<float>(), 6 + rx, 1e-5);
  EXPECT_NEAR(d.keypoints[0][0][1].item<float>(), 6 + ry, 1e-5);
  // Score: bilinear sample of the map at (6+rx, 6+ry); rx > 0, ry > 0 here.
  ASSERT_GT(rx, 0);
  ASSERT_GT(ry, 0);
  const double v00 = 1.0, v10 = 0.9, v01 = 0.0, v11 = 0.0;  // (x,y): (6,6),(7,6),(6,7),(7,7)
  const double expect = v00 * (1 - rx) * (1 - ry) + v10 * rx * (1 - ry) +
                        v01 * (1 - rx) * ry + v11 * rx * ry;
  EXPECT_NEAR(d.scores[0][0].item<float>(), expect, 1e-5);
}

TEST(SoftDetect, KernelIndexOrderIsRowMajorDyThenDx) {
  // One off-centre value at (dx=+2, dy=-1) pulls the point there; a transposed kernel
  // order would pull it to (dx=-1, dy=+2) instead.
  torch::Tensor s = Map(12, 12);
  s[0][0][6][6] = 0.5f;
  s[0][0][5][8] = 0.49f;  // not a peak of its own (0.5 is in its window)
  DetectOptions o;
  o.top_k = 1;
  const Detections d = SoftDetect(s, o);
  const double e_off = std::exp(-0.1), e_0 = std::exp(-5.0);
  const double sum_e = 1 + e_off + 23 * e_0;
  const double rx = (2 * e_off + e_0 * -2) / sum_e, ry = (-1 * e_off + e_0 * 1) / sum_e;
  EXPECT_NEAR(d.keypoints[0][0][0].item<float>(), 6 + rx, 1e-5);
  EXPECT_NEAR(d.keypoints[0][0][1].item<float>(), 6 + ry, 1e-5);
}

// A Gaussian bump of the odds (logit = a - |p - c|^2 / (2 s^2)) centred between pixels: the
// parabola per axis on the logits finds the centre exactly, at any scale of the map. The
// soft-argmax's absolute temperature leaves the point on the pixel grid once the scores of
// the window differ by much less than 0.1, as those of a flat detector do.
TEST(SoftDetect, ParabolaOnLogitsFindsTheCentreOfAFlatOrSharpPeak) {
  const double cx = 9.3, cy = 6.8;
  for (const double sigma : {1.0, 3.0}) {
    for (const double base : {-6.0, -0.5}) {  // sigmoid(-0.5) = 0.38: a flat map's scores
      torch::Tensor s = Map(16, 20);
      for (int y = 0; y < 16; ++y) {
        for (int x = 0; x < 20; ++x) {
          const double l = base - ((x - cx) * (x - cx) + (y - cy) * (y - cy)) / (2 * sigma * sigma) *
                                      (base < -1 ? 1.0 : 0.02);
          s[0][0][y][x] = float(1 / (1 + std::exp(-l)));
        }
      }
      DetectOptions o;
      o.top_k = 1;
      o.subpixel = DetectOptions::Subpixel::kParabola;
      const Detections d = SoftDetect(s, o);
      ASSERT_EQ(d.peaks[0][0].item<int64_t>(), 7 * 20 + 9);
      EXPECT_NEAR(d.keypoints[0][0][0].item<float>(), cx, 1e-3) << sigma << " " << base;
      EXPECT_NEAR(d.keypoints[0][0][1].item<float>(), cy, 1e-3) << sigma << " " << base;
      o.subpixel = DetectOptions::Subpixel::kSoftArgmax;
      const Detections soft = SoftDetect(s, o);
      if (base > -1) {  // flat: scores within 0.01 of each other, the residual stays ~0
        EXPECT_LT(std::abs(soft.keypoints[0][0][0].item<float>() - 9.0f), 0.05f);
        EXPECT_LT(std::abs(soft.keypoints[0][0][1].item<float>() - 7.0f), 0.05f);
      }
    }
  }
}

// A plateau (equal neighbours, no curvature) or a peak next to the zero padding is not moved
// out of its half pixel.
TEST(SoftDetect, ParabolaStaysWithinHalfAPixel) {
  torch::Tensor s = Map(12, 12);
  s[0][0][5][5] = 0.6f;
  s[0][0][5][6] = 0.6f;  // a two-pixel plateau: NMS keeps one of them
  s[0][0][9][9] = 0.9f;
  s[0][0][9][10] = 0.89f;
  DetectOptions o;
  o.top_k = 2;
  o.border_top_left = 0;
  o.border_bottom_right = 0;
  o.nms_rounds = 0;
  o.subpixel = DetectOptions::Subpixel::kParabola;
  const Detections d = SoftDetect(s, o);
  for (int k = 0; k < 2; ++k) {
    const int64_t peak = d.peaks[0][k].item<int64_t>();
    EXPECT_LE(std::abs(d.keypoints[0][k][0].item<float>() - float(peak % 12)), 0.5f + 1e-6f);
    EXPECT_LE(std::abs(d.keypoints[0][k][1].item<float>() - float(peak / 12)), 0.5f + 1e-6f);
  }
  // The 0.9 peak leans towards its 0.89 neighbour, by less than half a pixel.
  EXPECT_GT(d.keypoints[0][0][0].item<float>(), 9.0f);
  EXPECT_LT(d.keypoints[0][0][0].item<float>(), 9.5f);
  EXPECT_NEAR(d.keypoints[0][0][1].item<float>(), 9.0f, 1e-6);
}

TEST(SoftDetect, TopKClampedToMapSize) {
  DetectOptions o;
  o.top_k = 1000;
  const Detections d = SoftDetect(torch::rand({2, 1, 8, 8}), o);
  EXPECT_EQ(d.keypoints.size(0), 2);
  EXPECT_EQ(d.keypoints.size(1), 64);
}

// A map with fewer maxima than top_k: only the maxima are valid; the reference behaviour
// (keep_suppressed) also returns suppressed pixels, whose refined scores are tiny but > 0.
TEST(SoftDetect, SuppressedPixelsAreNotDetections) {
  // Zero background (as where a sigmoid underflows): the refinement of a suppressed pixel
  // next to a peak picks up the peak's mass, so its refined score is > 0.
  auto map = torch::zeros({1, 1, 16, 16});
  map[0][0][5][6] = 0.9f;
  map[0][0][11][10] = 0.7f;
  DetectOptions o;
  o.top_k = 10;
  const Detections d = SoftDetect(map, o);
  EXPECT_EQ(d.valid.sum().item<int64_t>(), 2);
  EXPECT_TRUE(d.valid[0][0].item<bool>() && d.valid[0][1].item<bool>());
  EXPECT_NEAR(d.keypoints[0][0][0].item<float>(), 6.f, 1e-3);
  o.keep_suppressed = true;
  // Suppressed pixels within the refinement window of a peak pass the 0 threshold.
  EXPECT_GT(SoftDetect(map, o).valid.sum().item<int64_t>(), 2);
}

TEST(DetectOptions, RejectsBadValues) {
  DetectOptions o;
  o.top_k = 0;
  EXPECT_THROW(o.Check(), std::exception);
  o = DetectOptions();
  o.temperature = 0;
  EXPECT_THROW(o.Check(), std::exception);
  for (float r : {-1.0f, 0.5f, std::numeric_limits<float>::quiet_NaN(),
                  std::numeric_limits<float>::infinity()}) {
    o = DetectOptions();
    o.edge_ratio = r;
    EXPECT_THROW(o.Check(), std::exception) << r;
  }
  o = DetectOptions();
  o.edge_ratio = 10;
  o.edge_step = 0;
  EXPECT_THROW(o.Check(), std::exception);
}

// Scores whose logit is `logit` ([H,W]), as [1,1,H,W].
torch::Tensor ScoresOfLogit(const torch::Tensor& logit) {
  return torch::sigmoid(logit).view({1, 1, logit.size(0), logit.size(1)});
}

// A logit with an isotropic blob at (x 10, y 10) and a ridge along x at (x 34, y 22)
// (sigma 8 px along, 1.5 px across), on a background falling towards the bottom right (so
// that its only maximum is the top-left pixel, which the border removes).
torch::Tensor BlobAndRidge() {
  const auto y = torch::arange(32, torch::kFloat).view({32, 1});
  const auto x = torch::arange(48, torch::kFloat).view({1, 48});
  const auto blob = torch::exp(-((x - 10).pow(2) + (y - 10).pow(2)) / (2 * 2.0 * 2.0));
  const auto ridge =
      torch::exp(-(x - 34).pow(2) / (2 * 8.0 * 8.0) - (y - 22).pow(2) / (2 * 1.5 * 1.5));
  return -4 - 0.02 * (x + y) + 6 * blob + 6 * ridge;
}

// SIFT's test by hand on a quadratic logit 2 - a dx^2 - b dy^2 around the peak: the Hessian is
// diag(-2a, -2b), tr^2/det = (a + b)^2 / (a b), and r = 10 keeps it below 12.1: a/b = 9 gives
// 11.1 (kept), a/b = 10.5 gives 12.6 (dropped). A saddle (det < 0) and a flat peak (det = 0)
// are dropped; entries that are 0 stay 0.
TEST(RejectEdgePeaks, SiftsTestByHand) {
  const auto d = torch::arange(-4, 5, torch::kFloat);
  const auto dy = d.view({9, 1}), dx = d.view({1, 9});
  const auto test = [&](float a, float b) {
    const auto scores = ScoresOfLogit(2 - a * dx.pow(2) - b * dy.pow(2) + 0 * dx * dy);
    auto nms = torch::zeros_like(scores);
    nms[0][0][4][4] = scores[0][0][4][4];
    RejectEdgePeaks(scores, nms, 10.0f);
    EXPECT_LE((nms != 0).sum().item<int64_t>(), 1);
    return nms[0][0][4][4].item<float>() != 0;
  };
  EXPECT_TRUE(test(0.2f, 0.2f));
  EXPECT_TRUE(test(0.09f * 9, 0.09f));
  EXPECT_FALSE(test(0.09f * 10.5f, 0.09f));
  EXPECT_TRUE(test(0.09f, 0.09f * 9));  // either axis
  EXPECT_FALSE(test(0.09f, 0.09f * 10.5f));
  EXPECT_FALSE(test(0.3f, -0.1f));   // saddle
  EXPECT_FALSE(test(0.3f, 0.0f));    // flat along y
  EXPECT_FALSE(test(0.0f, 0.0f));    // flat map
  // A larger ratio keeps the 10.5:1 peak; a step of 2 px sees the same quadratic.
  const auto scores = ScoresOfLogit(2 - 0.945f * dx.pow(2) - 0.09f * dy.pow(2));
  auto nms = torch::zeros_like(scores);
  nms[0][0][4][4] = 1.0f;
  RejectEdgePeaks(scores, nms, 12.0f, 2);
  EXPECT_EQ(nms[0][0][4][4].item<float>(), 1.0f);
  RejectEdgePeaks(scores, nms, 10.0f, 2);
  EXPECT_EQ(nms[0][0][4][4].item<float>(), 0.0f);
}

TEST(RejectEdgePeaks, SoftDetectKeepsTheBlobAndDropsTheRidge) {
  const auto scores = ScoresOfLogit(BlobAndRidge());
  DetectOptions o;
  o.top_k = 10;
  o.nms_rounds = 0;  // the re-admission rounds would add maxima on the sloped background
  const Detections plain = SoftDetect(scores, o);
  ASSERT_EQ(plain.valid.sum().item<int64_t>(), 2);
  for (int step : {1, 2, 3}) {
    o.edge_ratio = 10;
    o.edge_step = step;
    const Detections d = SoftDetect(scores, o);
    ASSERT_EQ(d.valid.sum().item<int64_t>(), 1) << step;
    EXPECT_NEAR(d.keypoints[0][0][0].item<float>(), 10.0f, 0.05);
    EXPECT_NEAR(d.keypoints[0][0][1].item<float>(), 10.0f, 0.05);
  }
  // At r = 40 the ridge (tr^2/det ~ 30) passes.
  o.edge_ratio = 40;
  o.edge_step = 1;
  EXPECT_EQ(SoftDetect(scores, o).valid.sum().item<int64_t>(), 2);
}

// The loop over the peaks (CPU floats) and the whole-map tensor ops drop the same peaks, on a
// batch of blurred noise maps, for several steps, near the borders included.
TEST(RejectEdgePeaks, PeakLoopEqualsTheTensorOps) {
  torch::manual_seed(3);
  auto noise = torch::randn({2, 1, 60, 80});
  cv::Mat plane(60, 80, CV_32F);
  for (int b = 0; b < 2; ++b) {
    std::memcpy(plane.data, noise[b][0].contiguous().data_ptr<float>(), 60 * 80 * 4);
    cv::GaussianBlur(plane, plane, cv::Size(0, 0), 2.0);
    std::memcpy(noise[b][0].data_ptr<float>(), plane.data, 60 * 80 * 4);
  }
  const auto scores = torch::sigmoid(noise * 8);
  for (int step : {1, 2, 4}) {
    for (float r : {3.0f, 10.0f}) {
      const auto nms = SimpleNms(scores, 2, 2);
      auto loop = nms.clone(), tensors = nms.clone();
      RejectEdgePeaks(scores, loop, r, step);
      RejectEdgePeaksTensors(scores, tensors, r, step);
      const int64_t peaks = (nms != 0).sum().item<int64_t>();
      const int64_t kept = (loop != 0).sum().item<int64_t>();
      EXPECT_GT(peaks, 40);
      EXPECT_GT(kept, 0) << step << " " << r;
      EXPECT_LT(kept, peaks) << step << " " << r;
      EXPECT_TRUE(torch::equal(loop, tensors)) << step << " " << r;
    }
  }
  auto bad = torch::zeros({1, 1, 60, 81});
  EXPECT_THROW(RejectEdgePeaks(scores, bad, 10.0f), std::exception);
  auto nms = SimpleNms(scores, 2, 2);
  EXPECT_THROW(RejectEdgePeaks(scores, nms, 0.5f), std::exception);
  EXPECT_THROW(RejectEdgePeaks(scores, nms, 10.0f, 0), std::exception);
}

TEST(SampleDescriptors, CornersHitMapNodesAndOutputIsNormalised) {
  // Map 4x5 (h x w) of an image 16x20: the image corners map onto map corners.
  const torch::Tensor map = torch::randn({1, 8, 4, 5});
  const torch::Tensor kpts = torch::tensor({0.0f, 0.0f, 19.0f, 15.0f}).view({1, 2, 2});
  const torch::Tensor d = SampleDescriptors(map, kpts, 20, 16);
  ASSERT_EQ(d.sizes(), (std::vector<int64_t>{1, 2, 8}));
  const torch::Tensor n = map / map.norm(2, 1, true);
  EXPECT_TRUE(torch::allclose(d[0][0], n[0].select(1, 0).select(1, 0), 1e-5, 1e-5));
  EXPECT_TRUE(torch::allclose(d[0][1], n[0].select(1, 3).select(1, 4), 1e-5, 1e-5));
  EXPECT_NEAR(d[0][0].norm().item<float>(), 1.0f, 1e-5);
}

TEST(SampleDescriptors, BicubicDiffersFromBilinearBetweenNodes) {
  torch::manual_seed(0);
  const torch::Tensor map = torch::randn({1, 4, 6, 6});
  const torch::Tensor kpts = torch::tensor({7.3f, 9.1f}).view({1, 1, 2});
  const torch::Tensor d = SampleDescriptors(map, kpts, 24, 24);
  const torch::Tensor n = map / map.norm(2, 1, true);
  const torch::Tensor lin = SampleBilinear(n, kpts * (5.0f / 23.0f));
  const torch::Tensor lin_n = lin / lin.norm(2, -1, true);
  EXPECT_FALSE(torch::allclose(d, lin_n, 1e-4, 1e-4));
  EXPECT_NEAR(d.norm().item<float>(), 1.0f, 1e-5);
}

// The CPU path (pixel-major, one normalisation per pixel) against grid_sample on the
// normalised map, as SampleDescriptors computed it before: NCHW and channels-last maps, two
// images, keypoints on the border, between nodes and just outside the image.
TEST(SampleDescriptors, CpuPathEqualsGridSample) {
  namespace F = torch::nn::functional;
  torch::manual_seed(3);
  for (const int64_t d : {5, 64}) {
    for (const bool channels_last : {false, true}) {
      torch::Tensor map = torch::randn({2, d, 30, 40});
      if (channels_last) map = map.contiguous(torch::MemoryFormat::ChannelsLast);
      const torch::Tensor before = map.clone();
      const int W = 160, H = 120;
      torch::Tensor kpts = torch::rand({2, 300, 2}) * torch::tensor({float(W - 1), float(H - 1)});
      kpts[0][0] = torch::tensor({0.0f, 0.0f});
      kpts[0][1] = torch::tensor({float(W - 1), float(H - 1)});
      kpts[1][2] = torch::tensor({-1.5f, 60.0f});    // outside: taps partly padding
      kpts[1][3] = torch::tensor({80.0f, H + 3.0f});
      const torch::Tensor got = SampleDescriptors(map, kpts, W, H);
      const torch::Tensor n = F::normalize(map, F::NormalizeFuncOptions().dim(1));
      const torch::Tensor grid =
          (2 * (kpts / torch::tensor({float(W - 1), float(H - 1)})) - 1).unsqueeze(1);
      const torch::Tensor ref = F::normalize(
          torch::grid_sampler(n, grid, 2, 0, true).squeeze(2).permute({0, 2, 1}),
          F::NormalizeFuncOptions().dim(-1));
      ASSERT_EQ(got.sizes(), ref.sizes());
      EXPECT_LT((got - ref).abs().max().item<float>(), 2e-6) << d << " " << channels_last;
      EXPECT_TRUE(torch::equal(map, before)) << "the caller's map was modified";
    }
  }
}

TEST(MapToOriginal, GeometricAndQuirk) {
  const torch::Tensor p = torch::tensor({0.0f, 0.0f, 223.0f, 159.0f}).view({2, 2});
  // No resize: geometric mapping is the identity.
  EXPECT_TRUE(torch::allclose(MapToOriginal(p, 224, 160, 224, 160, false), p));
  // Quirk: x * w / (w - 1).
  const torch::Tensor q = MapToOriginal(p, 224, 160, 224, 160, true);
  EXPECT_NEAR(q[1][0].item<float>(), 224.0f, 1e-4);
  EXPECT_NEAR(q[1][1].item<float>(), 160.0f, 1e-4);
  // Halving resolution: pixel centre 0 of the small image is at 0.5 in the large one.
  const torch::Tensor g = MapToOriginal(p, 224, 160, 448, 320, false);
  EXPECT_NEAR(g[0][0].item<float>(), 0.5f, 1e-5);
  EXPECT_NEAR(g[1][0].item<float>(), 446.5f, 1e-4);
}

TEST(RoundedSize, FloorsToMultiple) {
  int w, h;
  RoundedSize(650, 481, 32, &w, &h);
  EXPECT_EQ(w, 640);
  EXPECT_EQ(h, 480);
  RoundedSize(20, 64, 32, &w, &h);
  EXPECT_EQ(w, 32);
  EXPECT_EQ(h, 64);
}

}  // namespace
}  // namespace traqpoint
