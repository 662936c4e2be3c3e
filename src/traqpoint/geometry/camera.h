// Pinhole camera intrinsics with resizing/cropping that keep K consistent with the image.
#pragma once

#include <Eigen/Core>

namespace traqpoint {

// How K follows an image resize.
//  kPixelCentres (default, exact): pixel centres at integer coordinates, so the continuous
//    image plane [-0.5, w-0.5] maps onto [-0.5, w'-0.5]: c' = (c + 0.5) * s - 0.5.
//  kNoHalfPixel (the reference implementation): K is scaled by diag(sx, sy, 1), c' = c * s,
//    which shifts the principal point by 0.5 * (s - 1) px. Use it for parity only.
enum class ResizeConvention { kPixelCentres, kNoHalfPixel };

// Pinhole intrinsics of an image of width x height pixels. Pixel centres are at integer
// coordinates (OpenCV): the top-left pixel's centre is (0, 0).
struct Camera {
  double fx = 1, fy = 1, cx = 0, cy = 0;
  int width = 0, height = 0;

  static Camera FromK(const Eigen::Matrix3d& K, int width, int height);
  Eigen::Matrix3d K() const;

  // Camera of the same view resized to new_width x new_height (anisotropic if the aspect
  // changes).
  Camera Resized(int new_width, int new_height,
                 ResizeConvention conv = ResizeConvention::kPixelCentres) const;
  // Camera of the crop whose top-left pixel is (x0, y0) of this image, size w x h.
  Camera Cropped(int x0, int y0, int w, int h) const;

  // Pixel of a camera-frame point (z > 0 assumed; returns NaN-free garbage for z <= 0, so
  // callers check z first).
  Eigen::Vector2d Project(const Eigen::Vector3d& p_cam) const {
    return {fx * p_cam.x() / p_cam.z() + cx, fy * p_cam.y() / p_cam.z() + cy};
  }
  // Camera-frame point at z-depth `depth` through pixel `px`.
  Eigen::Vector3d Unproject(const Eigen::Vector2d& px, double depth) const {
    return {(px.x() - cx) / fx * depth, (px.y() - cy) / fy * depth, depth};
  }
  // Inside the image, at least `margin` px from the border of the pixel grid
  // (valid centres span [0, w-1]; margin -0.5 accepts the whole continuous image).
  bool InBounds(const Eigen::Vector2d& px, double margin = 0.0) const {
    return px.x() >= margin && px.y() >= margin && px.x() <= width - 1 - margin &&
           px.y() <= height - 1 - margin;
  }
  double MeanFocal() const { return 0.5 * (fx + fy); }
};

}  // namespace traqpoint
