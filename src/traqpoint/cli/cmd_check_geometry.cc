// `traqpoint check-geometry`: checks the pose/depth conventions on real data (KITTI GT vs
// essential matrices; RGB-D depth reprojection vs SIFT matches).
#include <cstdio>

#include "traqpoint/cli/command.h"
#include "traqpoint/data/geometry_checks.h"
#include "traqpoint/util/check.h"

namespace traqpoint::cli {
namespace {

TRAQPOINT_COMMAND(
    "check-geometry", "Check pose/depth conventions on real data (KITTI, RGB-D)",
    [](CLI::App& app) {
      auto kitti = std::make_shared<KittiCheckOptions>();
      auto rgbd = std::make_shared<RgbdCheckOptions>();
      auto out = std::make_shared<std::string>();
      auto max_rot = std::make_shared<double>(2.0);
      app.add_option("--kitti-images", kitti->kitti.image_dir,
                     "KITTI image folder (e.g. .../kitti_00_100-119/images)");
      app.add_option("--kitti-poses", kitti->kitti.poses_file,
                     "KITTI poses file (12 numbers per line, camera-to-world)");
      app.add_option("--kitti-calib", kitti->kitti.calib_file, "KITTI calib.txt (P0)");
      app.add_option("--kitti-fx", kitti->kitti.fx, "intrinsics when no calib file")
          ->capture_default_str();
      app.add_option("--kitti-fy", kitti->kitti.fy)->capture_default_str();
      app.add_option("--kitti-cx", kitti->kitti.cx)->capture_default_str();
      app.add_option("--kitti-cy", kitti->kitti.cy)->capture_default_str();
      app.add_option("--kitti-gap", kitti->gap, "frame gap of the compared pairs")
          ->capture_default_str();
      app.add_option("--max-rotation-error", *max_rot,
                     "fail (exit 1) when a KITTI pair's rotation error exceeds this (deg)")
          ->capture_default_str();
      app.add_option("--rgbd-dir", rgbd->dir,
                     "RGB-D folder with color/, depth/, pose.txt (e.g. slambook2_rgbd/ch5/rgbd)");
      app.add_option("--rgbd-depth-scale", rgbd->depth_scale)->capture_default_str();
      app.add_option("--rgbd-fx", rgbd->fx)->capture_default_str();
      app.add_option("--rgbd-fy", rgbd->fy)->capture_default_str();
      app.add_option("--rgbd-cx", rgbd->cx)->capture_default_str();
      app.add_option("--rgbd-cy", rgbd->cy)->capture_default_str();
      app.add_option("--out", *out, "write the results as JSON");
      return [=]() {
        if (kitti->kitti.image_dir.empty() && rgbd->dir.empty())
          THROW_USER_ERROR("give --kitti-images/--kitti-poses and/or --rgbd-dir");
        Json j;
        int rc = 0;
        if (!kitti->kitti.image_dir.empty()) {
          const KittiCheckResult r = CheckKittiRelativePoses(*kitti);
          std::printf("KITTI relative poses, gap %d (GT vs SIFT essential matrix):\n", kitti->gap);
          std::printf("  %-8s %-8s %7s %7s %9s %9s %9s\n", "frame0", "frame1", "matches", "inliers",
                      "gt_rot", "rot_err", "t_err");
          for (const auto& p : r.pairs)
            std::printf("  %-8s %-8s %7d %7d %9.3f %9.3f %9.3f\n", p.frame0.c_str(), p.frame1.c_str(),
                        p.matches, p.inliers, p.gt_rotation_deg, p.rotation_error_deg,
                        p.translation_error_deg);
          std::printf("  rotation error: max %.3f deg, median %.3f deg; translation direction "
                      "error median %.3f deg -> %s (< %.1f deg)\n",
                      r.max_rotation_error_deg, r.median_rotation_error_deg,
                      r.median_translation_error_deg,
                      r.max_rotation_error_deg < *max_rot ? "PASS" : "FAIL", *max_rot);
          if (r.max_rotation_error_deg >= *max_rot) rc = 1;
          j["kitti"] = r.ToJson();
        }
        if (!rgbd->dir.empty()) {
          const RgbdCheckResult r = CheckRgbdReprojection(*rgbd);
          std::printf("RGB-D depth reprojection with the given poses vs SIFT matches:\n");
          // inv_px: same with the poses read as world-to-camera (the wrong convention);
          // pnp_*: relative pose re-estimated by PnP-RANSAC from the matches.
          std::printf("  %-6s %-6s %7s %7s %10s %6s %9s %8s %8s %8s\n", "frame0", "frame1",
                      "matches", "depth", "median_px", "<5px", "inv_px", "pnp_px", "pnp_dR",
                      "pnp_dt_m");
          for (const auto& p : r.pairs)
            std::printf("  %-6s %-6s %7d %7d %10.2f %6.2f %9.2f %8.2f %8.2f %8.3f\n",
                        p.frame0.c_str(), p.frame1.c_str(), p.matches, p.with_depth,
                        p.median_error_px, p.fraction_below_inlier_px,
                        p.median_error_px_inverted_poses, p.median_error_px_pnp,
                        p.pnp_rotation_diff_deg, p.pnp_translation_diff_m);
          std::printf("  median reprojection error over all matches with depth: %.2f px\n",
                      r.median_error_px);
          j["rgbd"] = r.ToJson();
        }
        if (!out->empty()) WriteJsonFile(*out, j);
        return rc;
      };
    });

}  // namespace
}  // namespace traqpoint::cli
