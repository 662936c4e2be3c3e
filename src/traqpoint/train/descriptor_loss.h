// Stage-1 descriptor pre-training: ground-truth coarse correspondences from depth + pose, the
// dual-softmax loss with a focal term on the positives and the matchability focal BCE
// (DESIGN.md §3, paper §3.1).
#pragma once

#include <torch/torch.h>

#include <array>
#include <cstdint>
#include <utility>

namespace traqpoint {

struct CoarseCorrespondenceOptions {
  int stride = 4;              // descriptor-map stride in px
  double max_error = 1.5;      // mutual reprojection error bound, in coarse pixels
  int max_matches = 10000;     // random subset above this
  bool Check() const;
};

// Coarse ground-truth correspondences of one pair. Cells are the descriptor-map pixels; a
// cell's centre in image pixels is stride*c + (stride-1)/2. A cell of image 0 with valid depth
// projects into image 1; the nearest cell there must have valid depth and project back within
// max_error of the start cell, and the forward projection must land within max_error of that
// cell. depth [H,W] (<= 0 missing), K [3,3], T_1from0 [4,4]. Returns int64 [M,2] (x,y) cell
// indices for each image (row i of both is one match).
struct Correspondences {
  torch::Tensor cells0;  // [M,2]
  torch::Tensor cells1;  // [M,2]
};
Correspondences CoarseCorrespondences(const torch::Tensor& depth0, const torch::Tensor& depth1,
                                      const torch::Tensor& K0, const torch::Tensor& K1,
                                      const torch::Tensor& T_1from0,
                                      const CoarseCorrespondenceOptions& options,
                                      c10::optional<at::Generator> gen = c10::nullopt);

// Coarse correspondences of a pair related by a homography: H (row-major 3x3, image-0
// pixels -> image-1 pixels) for images of height x width. A cell of image 0 matches the
// image-1 cell nearest to where H takes its centre when that cell lies inside image 1, its
// centre maps back (H^-1) inside image 0 and to the start cell when rounded (so the matches
// are one-to-one under any scale change), and both errors are below max_error. Same output
// and subsetting as CoarseCorrespondences.
Correspondences HomographyCorrespondences(const std::array<double, 9>& H, int height, int width,
                                          const CoarseCorrespondenceOptions& options,
                                          c10::optional<at::Generator> gen = c10::nullopt);

struct DescriptorLossOptions {
  double temperature = 20.0;        // dual-softmax scale on the cosine similarities
  double focal_alpha = 0.25;        // focal weighting (positives and matchability)
  double focal_gamma = 2.0;
  double focal_weight = 5.0;        // weight of the dual-softmax focal term (reference)
  double matchability_weight = 1.0; // weight of the matchability focal BCE
  // The positives through the fused DualSoftmaxDiagonal (true) or, as before session 7 and in
  // the reference, as the diagonal of the full M x M product (kept as the speed baseline of
  // `bench train`; same numbers to float rounding).
  bool fused_diagonal = true;
  // Ours, 0 = off (the reference): each positive pair also competes with the 8 cells at
  // +-local_negatives cells around its match, in image 1 for its row of the dual softmax and
  // in image 0 for its column (DualSoftmaxDiagonalWithNegatives). The reference's negatives
  // are the other sampled matches, a few cells apart at the closest, so nothing teaches the
  // map to tell a point from the one 4 px away.
  int local_negatives = 0;
  bool Check() const;
};

// Dual-softmax matrix P = softmax_rows(S) * softmax_cols(S), S = T * d0 d1^T on
// L2-normalised descriptors d0 [M,D], d1 [K,D]. Returns [M,K].
torch::Tensor DualSoftmax(const torch::Tensor& d0, const torch::Tensor& d1, double temperature);

// The diagonal of DualSoftmax(d0, d1) (rows paired: d0 [M,D], d1 [M,D]): what the stage-1 loss
// needs. For unit rows (the loss's case) a fused forward/backward with one M x M buffer; the
// generic log-sum-exp graph otherwise. Same values and gradients as DualSoftmax's diagonal.
torch::Tensor DualSoftmaxDiagonal(const torch::Tensor& d0, const torch::Tensor& d1,
                                  double temperature);

// The diagonal of the dual softmax with extra negatives per pair: row i of the row softmax
// runs over d1's M rows and the K rows of neg1[i], column i of the column softmax over d0's
// M rows and the K rows of neg0[i]. neg0, neg1 [M,K,D] (unit rows), valid0, valid1 [M,K]
// bool (false: left out). Generic log-sum-exp graph. With K = 0 it equals DualSoftmaxDiagonal.
torch::Tensor DualSoftmaxDiagonalWithNegatives(const torch::Tensor& d0, const torch::Tensor& d1,
                                               const torch::Tensor& neg0,
                                               const torch::Tensor& neg1,
                                               const torch::Tensor& valid0,
                                               const torch::Tensor& valid1, double temperature);

// The 8 cells at +-radius cells (x, y and diagonals) around each of `cells` [M,2] (x, y) of a
// map of h x w cells: desc [D,h,w] sampled there and L2-normalised, [M,8,D], and whether each
// lies inside the map, [M,8] bool (outside ones hold the clamped cell).
std::pair<torch::Tensor, torch::Tensor> NeighbourDescriptors(const torch::Tensor& desc,
                                                             const torch::Tensor& cells,
                                                             int radius);

// mean_i -alpha (1 - p_i)^gamma log p_i over the positive probabilities p [M].
torch::Tensor FocalPositiveLoss(const torch::Tensor& p, double alpha, double gamma);

// Focal BCE of probabilities prob (in (0,1)) against binary targets, mean over elements:
// -alpha y (1-p)^g log p - (1-alpha)(1-y) p^g log(1-p).
torch::Tensor FocalBce(const torch::Tensor& prob, const torch::Tensor& target, double alpha,
                       double gamma);

struct DescriptorLossParts {
  torch::Tensor total;          // scalar, focal_weight * dual + matchability_weight * match
  torch::Tensor dual_softmax;   // scalar focal term
  torch::Tensor matchability;   // scalar focal BCE
  double mean_positive_prob = 0;
};

// Loss of one pair: desc [D,h,w] dense maps, match [1,h,w] matchability maps, the pair's
// correspondences. The matchability target is 1 at cells with a correspondence, 0 elsewhere.
DescriptorLossParts DescriptorPairLoss(const torch::Tensor& desc0, const torch::Tensor& desc1,
                                       const torch::Tensor& match0, const torch::Tensor& match1,
                                       const Correspondences& corr,
                                       const DescriptorLossOptions& options);

}  // namespace traqpoint
