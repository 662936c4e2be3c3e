// Gated mutual-nearest-neighbour tracker (30 px, cosine > 0.5, one missing frame allowed).
#include "traqpoint/eval/tracker.h"

#include <cmath>

#include "traqpoint/geometry/point_grid.h"
#include "traqpoint/util/check.h"

namespace traqpoint {
namespace {

double Similarity(const cv::Mat& a, const cv::Mat& b) {
  if (a.type() == CV_8U) {
    const double ham = cv::norm(a, b, cv::NORM_HAMMING);
    return 1.0 - 2.0 * ham / (8.0 * a.cols);
  }
  const double n = cv::norm(a) * cv::norm(b);
  return n > 0 ? a.dot(b) / n : 0.0;
}

}  // namespace

bool TrackerOptions::Check() const {
  if (!(max_displacement_px > 0))
    THROW_USER_ERROR("tracker max displacement must be > 0, got ", max_displacement_px);
  if (!(min_cosine >= -1 && min_cosine < 1))
    THROW_USER_ERROR("tracker min cosine must be in [-1, 1), got ", min_cosine);
  if (max_missing_frames < 0) THROW_USER_ERROR("tracker max missing frames must be >= 0");
  return true;
}

Tracker::Tracker(const TrackerOptions& options) : options_(options) { options_.Check(); }

std::vector<int> Tracker::AddFrame(const cv::Mat& keypoints, const cv::Mat& descriptors) {
  const int n = keypoints.rows;
  THROW_CHECK(n == 0 || (keypoints.type() == CV_32F && keypoints.cols == 2), "keypoints [N,2]");
  THROW_CHECK_EQ(descriptors.rows, n, "one descriptor per keypoint");
  THROW_CHECK(n == 0 || descriptors.type() == CV_32F || descriptors.type() == CV_8U);
  const int t = num_frames_++;
  const double r = options_.max_displacement_px;

  // Bucket the new keypoints on a grid of cell size r: gated pairs lie in adjacent cells.
  const PointGrid grid(n > 0 ? keypoints : cv::Mat(), r);
  std::vector<int> best_track_of_kp(n, -1);
  std::vector<double> best_sim_of_kp(n, -2);
  std::vector<std::pair<int, double>> best_kp_of_track;  // (track, kp) per candidate track
  std::vector<int> candidate_tracks;
  for (int id = 0; id < int(tracks_.size()); ++id) {
    const auto& last = tracks_[id].observations.back();
    if (t - 1 - last.frame > options_.max_missing_frames) continue;
    int best_kp = -1;
    double best_sim = -2;
    grid.ForEachNear(last.xy.x, last.xy.y, [&](int i) {
      const auto* p = keypoints.ptr<float>(i);
      const double d = std::hypot(p[0] - last.xy.x, p[1] - last.xy.y);
      if (d > r) return;
      const double s = Similarity(head_desc_[id], descriptors.row(i));
      if (s > best_sim) {
        best_sim = s;
        best_kp = i;
      }
      if (s > best_sim_of_kp[i]) {
        best_sim_of_kp[i] = s;
        best_track_of_kp[i] = id;
      }
    });
    if (best_kp >= 0) {
      candidate_tracks.push_back(id);
      best_kp_of_track.emplace_back(best_kp, best_sim);
    }
  }
  std::vector<int> track_of(n, -1);
  for (size_t k = 0; k < candidate_tracks.size(); ++k) {
    const int id = candidate_tracks[k];
    const auto [kp, sim] = best_kp_of_track[k];
    if (best_track_of_kp[kp] == id && sim > options_.min_cosine) track_of[kp] = id;
  }
  double live_sum = 0;
  int live = 0;
  for (int i = 0; i < n; ++i) {
    const auto* p = keypoints.ptr<float>(i);
    if (track_of[i] < 0) {
      track_of[i] = int(tracks_.size());
      tracks_.emplace_back();
      head_desc_.emplace_back();
    }
    Track& tr = tracks_[track_of[i]];
    tr.observations.push_back({t, i, cv::Point2f(p[0], p[1])});
    head_desc_[track_of[i]] = descriptors.row(i).clone();
    if (tr.length() >= 2) {
      live_sum += tr.length();
      ++live;
    }
  }
  if (t >= 1) live_length_.push_back(live ? live_sum / live : 0.0);
  return track_of;
}

double Tracker::Aktl() const {
  if (live_length_.empty()) return 0.0;
  double s = 0;
  for (double v : live_length_) s += v;
  return s / live_length_.size();
}

double Tracker::MeanTrackLength() const {
  double s = 0;
  int n = 0;
  for (const auto& tr : tracks_)
    if (tr.length() >= 2) {
      s += tr.length();
      ++n;
    }
  return n ? s / n : 0.0;
}

std::vector<int> Tracker::LengthHistogram() const {
  std::vector<int> hist(1, 0);
  for (const auto& tr : tracks_) {
    if (int(hist.size()) <= tr.length()) hist.resize(tr.length() + 1, 0);
    ++hist[tr.length()];
  }
  return hist;
}

}  // namespace traqpoint
