// Camera intrinsics: construction from K, resizing and cropping.
#include "traqpoint/geometry/camera.h"

#include "traqpoint/util/check.h"

namespace traqpoint {

Camera Camera::FromK(const Eigen::Matrix3d& K, int width, int height) {
  THROW_CHECK(K(0, 0) > 0 && K(1, 1) > 0, "focal lengths must be positive: fx ", K(0, 0),
              " fy ", K(1, 1));
  Camera c;
  c.fx = K(0, 0);
  c.fy = K(1, 1);
  c.cx = K(0, 2);
  c.cy = K(1, 2);
  c.width = width;
  c.height = height;
  return c;
}

Eigen::Matrix3d Camera::K() const {
  Eigen::Matrix3d K;
  K << fx, 0, cx, 0, fy, cy, 0, 0, 1;
  return K;
}

Camera Camera::Resized(int new_width, int new_height, ResizeConvention conv) const {
  THROW_CHECK(width > 0 && height > 0 && new_width > 0 && new_height > 0, "bad sizes ", width,
              "x", height, " -> ", new_width, "x", new_height);
  const double sx = static_cast<double>(new_width) / width;
  const double sy = static_cast<double>(new_height) / height;
  Camera c = *this;
  c.fx = fx * sx;
  c.fy = fy * sy;
  if (conv == ResizeConvention::kPixelCentres) {
    c.cx = (cx + 0.5) * sx - 0.5;
    c.cy = (cy + 0.5) * sy - 0.5;
  } else {
    c.cx = cx * sx;
    c.cy = cy * sy;
  }
  c.width = new_width;
  c.height = new_height;
  return c;
}

Camera Camera::Cropped(int x0, int y0, int w, int h) const {
  THROW_CHECK(w > 0 && h > 0, "bad crop size ", w, "x", h);
  Camera c = *this;
  c.cx = cx - x0;
  c.cy = cy - y0;
  c.width = w;
  c.height = h;
  return c;
}

}  // namespace traqpoint
