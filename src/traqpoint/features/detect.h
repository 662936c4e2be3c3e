// Keypoint detection on a dense score map and descriptor sampling: free functions over
// tensors (DESIGN.md §2), testable on their own against hand-made maps and the parity fixtures.
#pragma once

#include <torch/types.h>

namespace traqpoint {

struct DetectOptions {
  int nms_radius = 2;           // NMS window is (2r+1)^2; the reference uses 2 (5x5)
  int nms_rounds = 2;           // suppression rounds of simple NMS (SuperPoint/ALIKED)
  int border_top_left = 3;      // rows/cols zeroed at the top and left (reference: 3)
  int border_bottom_right = 2;  // rows/cols zeroed at the bottom and right (reference: 2)
  int top_k = 4096;             // peaks kept; must be > 0
  float score_threshold = 0.0f; // keep refined points with score > this (after top-k)
  int refine_radius = 2;        // soft-argmax window is (2r+1)^2 (reference: 5x5)
  float temperature = 0.1f;     // soft-argmax temperature (reference: 0.1)
  // How the peak is refined below the pixel:
  //  kSoftArgmax: the reference's soft-argmax of the score map over the (2r+1)^2 window. Its
  //    temperature is absolute, so on a map whose scores vary by much less than it within a
  //    window (a detector trained at small scale) the weights are near uniform and the
  //    residual is ~0: keypoints stay on the pixel grid.
  //  kParabola: a parabola per axis through the peak and its two neighbours on the LOGIT of
  //    the score map (a Gaussian fit of the detector's odds), offset clamped to +-0.5 px.
  //    Invariant to the map's scale, so it refines flat and sharp maps alike.
  enum class Subpixel { kSoftArgmax, kParabola };
  Subpixel subpixel = Subpixel::kSoftArgmax;
  // The reference's top-k also returns suppressed pixels (NMS value 0, picked in row-major
  // order) when the map has fewer than top_k maxima; their refined scores are tiny but > 0,
  // so they pass a 0 threshold. Off (default): only NMS maxima are detections.
  bool keep_suppressed = false;
  // Ours (0 = off, the reference): drops NMS peaks that lie on an edge or ridge of the map
  // before top-k, as SIFT's edge test does on its DoG. With the Hessian H of the map's logit
  // at the peak (central differences with taps edge_step px apart), a peak is kept when
  // det H > 0 and tr(H)^2 / det(H) < (r + 1)^2 / r, r = edge_ratio (SIFT: 10). A peak on a
  // line (a cable, a horizon) has one small curvature along the line; its descriptor cannot
  // tell positions along the line apart, so its matches slide. The detector's map is smooth
  // over a few px (its pooled levels), so at a step of 1 px a line can look like blobs.
  float edge_ratio = 0.0f;
  int edge_step = 1;
  bool Check() const;           // throws naming the bad field
};

// Simple NMS: keeps a pixel when it is the maximum of its (2r+1)^2 window, then runs
// `rounds` rounds that re-admit maxima hidden by a suppressed neighbour.
// scores: [B,1,H,W] float. Returns the map with non-maxima set to 0.
// CPU float maps without gradients go through OpenCV dilations and 8-bit masks; the result
// equals SimpleNmsTensors, the tensor-op version (any device and dtype).
torch::Tensor SimpleNms(const torch::Tensor& scores, int radius, int rounds);
torch::Tensor SimpleNmsTensors(const torch::Tensor& scores, int radius, int rounds);

// Sets the peaks of `nms` [B,1,H,W] (entries != 0) that fail the edge test of
// DetectOptions::edge_ratio / edge_step on `scores` [B,1,H,W] (the map the peaks came from)
// to 0, in place.
// Reads outside the map repeat its edge pixels. CPU float maps run one loop over the peaks;
// other devices and types, tensor ops over the whole map (the same test).
void RejectEdgePeaks(const torch::Tensor& scores, torch::Tensor& nms, float edge_ratio,
                     int step = 1);
void RejectEdgePeaksTensors(const torch::Tensor& scores, torch::Tensor& nms, float edge_ratio,
                            int step = 1);

// Zeroes `top_left` rows/cols at the top and left and `bottom_right` at the bottom and
// right, in place. map: [B,1,H,W].
void ZeroBorder(torch::Tensor& map, int top_left, int bottom_right);

// Detections of one batch. Points are in pixels of the score map (pixel centres at integer
// coordinates). Entries after `counts[b]` are padding (score threshold removed them).
struct Detections {
  torch::Tensor keypoints;   // [B,K,2] float (x, y), peak + soft-argmax residual
  torch::Tensor scores;      // [B,K] bilinear sample of the score map at the keypoint
  torch::Tensor dispersity;  // [B,K] soft-argmax spread around the soft-argmax point (in
                             // either subpixel mode)
  torch::Tensor peaks;       // [B,K] int64 flat index y*W+x of the NMS peak, top-k order
  torch::Tensor valid;       // [B,K] bool, score > options.score_threshold (and an NMS
                             // maximum unless keep_suppressed)
};

// Soft detection: NMS, border, top-k on the NMS map, 5x5 soft-argmax refinement on the
// score map (max subtracted, zero padding, kernel index k = (dy+r)*(2r+1) + (dx+r)), score =
// bilinear sample (align_corners=True) of `score_map` at the refined point.
// score_map: [B,1,H,W], e.g. sigmoid of the detector logits. top_k is clamped to H*W.
Detections SoftDetect(const torch::Tensor& score_map, const DetectOptions& options);

// Bilinear sample (align_corners=True) of map [B,C,H,W] at pixel points [B,K,2] (x,y) of
// that map. Returns [B,K,C].
torch::Tensor SampleBilinear(const torch::Tensor& map, const torch::Tensor& points);

// Descriptors at keypoints: bicubic grid_sample (align_corners=True) of the L2-normalised
// descriptor map [B,D,h,w] with grid = 2*kpt/(image_size-1) - 1, i.e. keypoints in pixels of
// the IMAGE the map was computed from (image_width x image_height), as the reference does.
// The samples are L2-normalised. kpts: [B,K,2]. Returns [B,K,D].
torch::Tensor SampleDescriptors(const torch::Tensor& desc_map, const torch::Tensor& kpts,
                                int image_width, int image_height);

// Maps points from a resized image (net_w x net_h) back to the original (orig_w x orig_h).
// Default: the geometrically correct mapping of a resize with pixel centres at integers,
// x_orig = (x + 0.5) * orig_w / net_w - 0.5. With `reference_quirk` it reproduces the
// reference code, which normalises by (net_w - 1) but denormalises by net_w:
// x_orig = x * net_w / (net_w - 1) * orig_w / net_w. points: [..., 2].
torch::Tensor MapToOriginal(const torch::Tensor& points, int net_w, int net_h, int orig_w,
                            int orig_h, bool reference_quirk);

// Network input size for an image: each side floored to a multiple of `multiple` (at least
// `multiple`), as the reference does before running the model.
void RoundedSize(int width, int height, int multiple, int* out_width, int* out_height);

}  // namespace traqpoint
