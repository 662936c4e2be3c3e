// Real-data geometry checks with OpenCV SIFT, essential matrices and depth reprojection.
#include "traqpoint/data/geometry_checks.h"

#include <Eigen/Dense>
#include <algorithm>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>

#include "traqpoint/data/text_table.h"
#include "traqpoint/geometry/camera.h"
#include "traqpoint/geometry/pose.h"
#include "traqpoint/geometry/projection.h"
#include "traqpoint/util/check.h"
#include "traqpoint/util/files.h"
#include "traqpoint/util/progress.h"
#include "traqpoint/util/timer.h"

namespace traqpoint {
namespace fs = std::filesystem;
namespace {

struct SiftImage {
  std::vector<cv::KeyPoint> keypoints;
  cv::Mat descriptors;
};

SiftImage DetectSift(const fs::path& path, const SiftMatchOptions& o) {
  CheckFileExists(path, "image");
  const cv::Mat gray = cv::imread(path.string(), cv::IMREAD_GRAYSCALE);
  if (gray.empty()) THROW_USER_ERROR(path.string(), ": cannot decode image");
  SiftImage s;
  cv::SIFT::create(o.max_features)->detectAndCompute(gray, cv::noArray(), s.keypoints, s.descriptors);
  return s;
}

// Ratio-test matches: pairs (index in a, index in b).
std::vector<std::pair<int, int>> MatchSift(const SiftImage& a, const SiftImage& b,
                                           const SiftMatchOptions& o) {
  std::vector<std::pair<int, int>> out;
  if (a.descriptors.empty() || b.descriptors.empty()) return out;
  std::vector<std::vector<cv::DMatch>> knn;
  cv::BFMatcher(cv::NORM_L2).knnMatch(a.descriptors, b.descriptors, knn, 2);
  for (const auto& m : knn)
    if (m.size() == 2 && m[0].distance < o.ratio * m[1].distance)
      out.emplace_back(m[0].queryIdx, m[0].trainIdx);
  return out;
}

}  // namespace

bool SiftMatchOptions::Check() const {
  THROW_CHECK_GT(max_features, 0);
  THROW_CHECK(ratio > 0 && ratio <= 1, "ratio ", ratio);
  return true;
}

bool KittiCheckOptions::Check() const {
  kitti.Check();
  if (gap < 1) THROW_USER_ERROR("--kitti-gap must be >= 1");
  THROW_CHECK_GT(ransac_px, 0.0);
  sift.Check();
  return true;
}

bool RgbdCheckOptions::Check() const {
  if (!fs::is_directory(dir)) THROW_USER_ERROR("--rgbd-dir: folder not found: ", dir.string());
  THROW_CHECK_GT(depth_scale, 0.0);
  sift.Check();
  return true;
}

Json KittiCheckResult::ToJson() const {
  Json j;
  j["max_rotation_error_deg"] = max_rotation_error_deg;
  j["median_rotation_error_deg"] = median_rotation_error_deg;
  j["median_translation_error_deg"] = median_translation_error_deg;
  for (const auto& p : pairs)
    j["pairs"].push_back({{"frame0", p.frame0}, {"frame1", p.frame1}, {"matches", p.matches},
                          {"inliers", p.inliers}, {"rotation_error_deg", p.rotation_error_deg},
                          {"translation_error_deg", p.translation_error_deg},
                          {"gt_rotation_deg", p.gt_rotation_deg}});
  return j;
}

Json RgbdCheckResult::ToJson() const {
  Json j;
  j["median_error_px"] = median_error_px;
  for (const auto& p : pairs)
    j["pairs"].push_back({{"frame0", p.frame0}, {"frame1", p.frame1}, {"matches", p.matches},
                          {"with_depth", p.with_depth}, {"median_error_px", p.median_error_px},
                          {"fraction_below_inlier_px", p.fraction_below_inlier_px},
                          {"median_error_px_inverted_poses", p.median_error_px_inverted_poses},
                          {"median_error_px_pnp", p.median_error_px_pnp},
                          {"pnp_inliers", p.pnp_inliers},
                          {"pnp_rotation_diff_deg", p.pnp_rotation_diff_deg},
                          {"pnp_translation_diff_m", p.pnp_translation_diff_m}});
  return j;
}

KittiCheckResult CheckKittiRelativePoses(const KittiCheckOptions& o) {
  o.Check();
  const FrameList frames = ReadKitti(o.kitti);
  const int n = static_cast<int>(frames.frames.size());
  std::vector<SiftImage> sift(n);
  ProgressBar bar("kitti sift", n, "img");
  for (int i = 0; i < n; ++i) {
    sift[i] = DetectSift(frames.frames[i].image, o.sift);
    bar.Tick();
  }
  bar.Finish();
  KittiCheckResult res;
  std::vector<double> rot, trans;
  for (int i = 0; i + o.gap < n; ++i) {
    const int j = i + o.gap;
    const FrameRecord& a = frames.frames[i];
    const FrameRecord& b = frames.frames[j];
    const auto matches = MatchSift(sift[i], sift[j], o.sift);
    RelativePoseCheck c;
    c.frame0 = a.name;
    c.frame1 = b.name;
    c.matches = static_cast<int>(matches.size());
    const Rigid3d gt = Relative(Rigid3d::FromMatrix(a.cam_from_world),
                                Rigid3d::FromMatrix(b.cam_from_world));
    c.gt_rotation_deg = RotationErrorDeg(Eigen::Matrix3d::Identity(), gt.R);
    if (matches.size() < 8) {
      c.rotation_error_deg = c.translation_error_deg = 180;
    } else {
      std::vector<cv::Point2f> p0, p1;
      for (const auto& [qa, qb] : matches) {
        p0.push_back(sift[i].keypoints[qa].pt);
        p1.push_back(sift[j].keypoints[qb].pt);
      }
      cv::Mat K;
      cv::eigen2cv(a.K, K);
      cv::Mat mask, R, t;
      const cv::Mat E = cv::findEssentialMat(p0, p1, K, cv::RANSAC, 0.99999, o.ransac_px, mask);
      if (E.rows != 3) {
        c.rotation_error_deg = c.translation_error_deg = 180;
      } else {
        c.inliers = cv::recoverPose(E, p0, p1, K, R, t, mask);
        Eigen::Matrix3d Re;
        Eigen::Vector3d te;
        cv::cv2eigen(R, Re);
        cv::cv2eigen(t, te);
        c.rotation_error_deg = RotationErrorDeg(Re, gt.R);
        c.translation_error_deg = TranslationAngleErrorDeg(te, gt.t);
      }
    }
    rot.push_back(c.rotation_error_deg);
    trans.push_back(c.translation_error_deg);
    res.pairs.push_back(c);
  }
  if (res.pairs.empty()) THROW_USER_ERROR("KITTI check: fewer than gap + 1 frames");
  res.max_rotation_error_deg = *std::max_element(rot.begin(), rot.end());
  res.median_rotation_error_deg = Median(rot);
  res.median_translation_error_deg = Median(trans);
  return res;
}

RgbdCheckResult CheckRgbdReprojection(const RgbdCheckOptions& o) {
  o.Check();
  const fs::path pose_file = o.dir / "pose.txt";
  const auto rows = ReadNumberRows(pose_file, 7);
  const int n = static_cast<int>(rows.size());
  std::vector<Rigid3d> cam_from_world;
  for (const auto& r : rows) {
    const Eigen::Quaterniond q(r[6], r[3], r[4], r[5]);
    cam_from_world.push_back(Rigid3d::FromQuaternion(q, {r[0], r[1], r[2]}).Inverse());
  }
  Camera cam;
  cam.fx = o.fx, cam.fy = o.fy, cam.cx = o.cx, cam.cy = o.cy;
  std::vector<SiftImage> sift(n);
  std::vector<cv::Mat> depth(n);
  for (int k = 0; k < n; ++k) {
    const fs::path color = o.dir / "color" / (std::to_string(k + 1) + ".png");
    fs::path d = o.dir / "depth" / (std::to_string(k + 1) + ".pgm");
    if (!fs::exists(d)) d = o.dir / "depth" / (std::to_string(k + 1) + ".png");
    sift[k] = DetectSift(color, o.sift);
    depth[k] = LoadDepthMap(d, o.depth_scale);
    cam.width = depth[k].cols;
    cam.height = depth[k].rows;
  }
  RgbdCheckResult res;
  std::vector<double> all;
  for (int i = 0; i < n; ++i) {
    for (int j = i + 1; j < n; ++j) {
      if (!o.all_pairs && j != i + 1) continue;
      const Rigid3d T = Relative(cam_from_world[i], cam_from_world[j]);
      const Rigid3d T_inv = Relative(cam_from_world[i].Inverse(), cam_from_world[j].Inverse());
      ReprojectionCheck c;
      c.frame0 = std::to_string(i + 1);
      c.frame1 = std::to_string(j + 1);
      std::vector<double> errs, errs_inv;
      std::vector<cv::Point3f> pts3;
      std::vector<cv::Point2f> pts2;
      for (const auto& [qa, qb] : MatchSift(sift[i], sift[j], o.sift)) {
        ++c.matches;
        const cv::Point2f pa = sift[i].keypoints[qa].pt, pb = sift[j].keypoints[qb].pt;
        const double d = DepthAtNearest(depth[i], {pa.x, pa.y});
        if (d <= 0) continue;
        Eigen::Vector2d proj;
        double z;
        if (!ProjectToView({pa.x, pa.y}, d, cam, cam, T, &proj, &z)) continue;
        errs.push_back((proj - Eigen::Vector2d(pb.x, pb.y)).norm());
        if (ProjectToView({pa.x, pa.y}, d, cam, cam, T_inv, &proj, &z))
          errs_inv.push_back((proj - Eigen::Vector2d(pb.x, pb.y)).norm());
        const Eigen::Vector3d X = cam.Unproject({pa.x, pa.y}, d);
        pts3.emplace_back(X.x(), X.y(), X.z());
        pts2.push_back(pb);
      }
      c.median_error_px_inverted_poses = Median(errs_inv);
      if (pts3.size() >= 6) {
        cv::Mat rvec, tvec, inliers, Kcv;
        cv::eigen2cv(cam.K(), Kcv);
        if (cv::solvePnPRansac(pts3, pts2, Kcv, cv::noArray(), rvec, tvec, false, 1000, 3.0,
                               0.999, inliers)) {
          cv::Mat Rcv;
          cv::Rodrigues(rvec, Rcv);
          Eigen::Matrix3d Rp;
          Eigen::Vector3d tp;
          cv::cv2eigen(Rcv, Rp);
          cv::cv2eigen(tvec, tp);
          const Rigid3d pnp(Rp, tp);
          c.pnp_inliers = inliers.rows;
          c.pnp_rotation_diff_deg = RotationErrorDeg(pnp.R, T.R);
          c.pnp_translation_diff_m = (pnp.t - T.t).norm();
          std::vector<double> e;
          for (size_t k = 0; k < pts3.size(); ++k) {
            const Eigen::Vector3d Xb = pnp.Apply({pts3[k].x, pts3[k].y, pts3[k].z});
            if (Xb.z() > 0)
              e.push_back((cam.Project(Xb) - Eigen::Vector2d(pts2[k].x, pts2[k].y)).norm());
          }
          c.median_error_px_pnp = Median(e);
        }
      }
      c.with_depth = static_cast<int>(errs.size());
      c.median_error_px = Median(errs);
      int below = 0;
      for (double e : errs) below += e < o.inlier_px;
      c.fraction_below_inlier_px = errs.empty() ? 0.0 : static_cast<double>(below) / errs.size();
      all.insert(all.end(), errs.begin(), errs.end());
      res.pairs.push_back(c);
    }
  }
  res.median_error_px = Median(all);
  return res;
}

}  // namespace traqpoint
