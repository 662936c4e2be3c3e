// CPU ray caster: analytic ray-primitive intersections, per-tile culling, mip-mapped photo
// textures, Lambertian sun + sky light and shadow rays.
#include "traqpoint/data/render.h"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/core/utility.hpp>

#include "traqpoint/util/check.h"

namespace traqpoint {

using Eigen::Vector2d;
using Eigen::Vector3d;
using Eigen::Vector3f;

bool RenderOptions::Check() const {
  return tile >= 1 && slant_exponent >= 0.0 && slant_exponent <= 1.0;
}

Primitive Primitive::Quad(const Vector3d& centre, const Vector3d& axis_u, const Vector3d& axis_v,
                          double half_u, double half_v) {
  THROW_CHECK(half_u > 0 && half_v > 0);
  THROW_CHECK_LT(std::abs(axis_u.dot(axis_v)), 1e-9, "quad axes must be orthogonal");
  Primitive p;
  p.type = PrimitiveType::kQuad;
  p.centre = centre;
  p.axis_u = axis_u.normalized();
  p.axis_v = axis_v.normalized();
  p.half_u = half_u;
  p.half_v = half_v;
  p.bound_centre = centre;
  p.bound_radius = std::hypot(half_u, half_v);
  return p;
}

Primitive Primitive::Box(const Vector3d& centre, const Vector3d& size, double yaw) {
  THROW_CHECK(size.minCoeff() > 0);
  Primitive p;
  p.type = PrimitiveType::kConvex;
  const Vector3d ax(std::cos(yaw), std::sin(yaw), 0.0);
  const Vector3d ay(-std::sin(yaw), std::cos(yaw), 0.0);
  const Vector3d az = Vector3d::UnitZ();
  const Vector3d axes[3] = {ax, ay, az};
  for (int i = 0; i < 3; ++i) {
    for (int sign : {1, -1}) {
      const Vector3d n = sign * axes[i];
      p.planes.emplace_back(n.x(), n.y(), n.z(), n.dot(centre) + 0.5 * size[i]);
    }
  }
  p.centre = centre;
  p.bound_centre = centre;
  p.bound_radius = 0.5 * size.norm();
  return p;
}

Primitive Primitive::Prism(const Vector3d& base_centre, int sides, double radius, double height,
                           double yaw) {
  THROW_CHECK_GE(sides, 3);
  THROW_CHECK(radius > 0 && height > 0);
  Primitive p;
  p.type = PrimitiveType::kConvex;
  const double apothem = radius * std::cos(M_PI / sides);
  for (int i = 0; i < sides; ++i) {
    const double a = yaw + (i + 0.5) * 2.0 * M_PI / sides;
    const Vector3d n(std::cos(a), std::sin(a), 0.0);
    p.planes.emplace_back(n.x(), n.y(), n.z(), n.dot(base_centre) + apothem);
  }
  p.planes.emplace_back(0, 0, 1, base_centre.z() + height);
  p.planes.emplace_back(0, 0, -1, -base_centre.z());
  p.centre = base_centre + Vector3d(0, 0, 0.5 * height);
  p.bound_centre = p.centre;
  p.bound_radius = std::hypot(radius, 0.5 * height);
  return p;
}

Primitive Primitive::Cylinder(const Vector3d& base_centre, double radius, double height,
                              bool inside) {
  THROW_CHECK(radius > 0 && height > 0);
  Primitive p;
  p.type = PrimitiveType::kCylinder;
  p.centre = base_centre;
  p.radius = radius;
  p.z0 = base_centre.z();
  p.z1 = base_centre.z() + height;
  p.inside = inside;
  p.bound_centre = base_centre + Vector3d(0, 0, 0.5 * height);
  p.bound_radius = std::hypot(radius, 0.5 * height);
  if (inside) p.casts_shadow = false;
  return p;
}

namespace {

// Tangent axes for a planar face with unit normal n: horizontal s and downward t on walls
// (so photos stand upright), world x/y on floors and roofs.
inline void FaceAxes(const Vector3d& n, Vector3d* tu, Vector3d* tv) {
  if (std::abs(n.z()) < 0.9) {
    *tu = Vector3d(-n.y(), n.x(), 0.0).normalized();  // z x n
    *tv = tu->cross(n);
    if (tv->z() > 0) *tv = -*tv;
  } else {
    *tu = Vector3d::UnitX();
    *tv = n.cross(*tu).normalized();
  }
}

bool IntersectQuad(const Primitive& p, const Vector3d& o, const Vector3d& d, double t_min,
                   double t_max, RayHit* hit) {
  const Vector3d n = p.axis_u.cross(p.axis_v);
  const double denom = n.dot(d);
  if (std::abs(denom) < 1e-12) return false;
  const double t = n.dot(p.centre - o) / denom;
  if (!(t > t_min && t < t_max)) return false;
  const Vector3d q = o + t * d - p.centre;
  const double su = q.dot(p.axis_u), sv = q.dot(p.axis_v);
  if (std::abs(su) > p.half_u || std::abs(sv) > p.half_v) return false;
  hit->t = t;
  hit->normal = denom < 0 ? n : Vector3d(-n);
  hit->st = Vector2d(su, sv);
  return true;
}

bool IntersectConvex(const Primitive& p, const Vector3d& o, const Vector3d& d, double t_min,
                     double t_max, RayHit* hit) {
  double t_enter = -std::numeric_limits<double>::infinity();
  double t_exit = std::numeric_limits<double>::infinity();
  int face = -1;
  for (size_t i = 0; i < p.planes.size(); ++i) {
    const Eigen::Vector4d& pl = p.planes[i];
    const double denom = pl[0] * d.x() + pl[1] * d.y() + pl[2] * d.z();
    const double dist = pl[3] - (pl[0] * o.x() + pl[1] * o.y() + pl[2] * o.z());
    if (std::abs(denom) < 1e-15) {
      if (dist < 0) return false;  // parallel and outside this face
      continue;
    }
    const double t = dist / denom;
    if (denom < 0) {
      if (t > t_enter) {
        t_enter = t;
        face = int(i);
      }
    } else {
      t_exit = std::min(t_exit, t);
    }
    if (t_enter > t_exit) return false;
  }
  // Origin inside the solid (face < 0 or t_enter <= t_min) is not a visible surface hit.
  if (face < 0 || !(t_enter > t_min && t_enter < t_max)) return false;
  const Vector3d n = p.planes[face].head<3>();
  Vector3d tu, tv;
  FaceAxes(n, &tu, &tv);
  const Vector3d x = o + t_enter * d;
  hit->t = t_enter;
  hit->normal = n;
  hit->st = Vector2d(x.dot(tu), x.dot(tv));
  return true;
}

bool IntersectCylinder(const Primitive& p, const Vector3d& o, const Vector3d& d, double t_min,
                       double t_max, RayHit* hit) {
  const double ex = o.x() - p.centre.x(), ey = o.y() - p.centre.y();
  const double a = d.x() * d.x() + d.y() * d.y();
  const double b = 2.0 * (d.x() * ex + d.y() * ey);
  const double c = ex * ex + ey * ey - p.radius * p.radius;
  double best = t_max;
  bool found = false;
  Vector3d normal;
  Vector2d st;
  if (a > 1e-15) {
    const double disc = b * b - 4 * a * c;
    if (disc >= 0) {
      const double sq = std::sqrt(disc);
      // Seen from outside the near root is the surface; from inside (background) the far one.
      const double roots[2] = {(-b - sq) / (2 * a), (-b + sq) / (2 * a)};
      for (int k = p.inside ? 1 : 0; k < 2; ++k) {
        const double t = roots[k];
        if (!(t > t_min && t < best)) continue;
        const double z = o.z() + t * d.z();
        if (z < p.z0 || z > p.z1) continue;
        const double hx = ex + t * d.x(), hy = ey + t * d.y();
        best = t;
        found = true;
        normal = Vector3d(hx, hy, 0.0) / p.radius;
        if (p.inside) normal = -normal;
        st = Vector2d(std::atan2(hy, hx) * p.radius, -z);
        break;
      }
    }
  }
  if (!p.inside && std::abs(d.z()) > 1e-15) {
    for (int cap = 0; cap < 2; ++cap) {
      const double zc = cap ? p.z1 : p.z0;
      const double t = (zc - o.z()) / d.z();
      if (!(t > t_min && t < best)) continue;
      const double hx = ex + t * d.x(), hy = ey + t * d.y();
      if (hx * hx + hy * hy > p.radius * p.radius) continue;
      // Only the cap facing the ray is visible from outside.
      const Vector3d n(0, 0, cap ? 1.0 : -1.0);
      if (n.dot(d) >= 0) continue;
      best = t;
      found = true;
      normal = n;
      st = Vector2d(o.x() + t * d.x(), o.y() + t * d.y());
    }
  }
  if (!found) return false;
  hit->t = best;
  hit->normal = normal;
  hit->st = st;
  return true;
}

// Does the sphere intersect the ray (origin o, unit direction u, t > 0)?
inline bool RayMayHitSphere(const Vector3d& o, const Vector3d& u, const Vector3d& c, double r) {
  const Vector3d v = c - o;
  const double tc = v.dot(u);
  if (tc < -r) return false;
  return v.squaredNorm() - tc * tc <= r * r;
}

}  // namespace

bool IntersectPrimitive(const Primitive& p, const Vector3d& origin, const Vector3d& dir,
                        double t_min, double t_max, RayHit* hit) {
  switch (p.type) {
    case PrimitiveType::kQuad:
      return IntersectQuad(p, origin, dir, t_min, t_max, hit);
    case PrimitiveType::kConvex:
      return IntersectConvex(p, origin, dir, t_min, t_max, hit);
    case PrimitiveType::kCylinder:
      return IntersectCylinder(p, origin, dir, t_min, t_max, hit);
  }
  return false;
}

bool CastRay(const Scene& scene, const Vector3d& origin, const Vector3d& dir, RayHit* hit) {
  double best = std::numeric_limits<double>::infinity();
  bool found = false;
  RayHit h;
  for (size_t i = 0; i < scene.primitives.size(); ++i) {
    if (IntersectPrimitive(scene.primitives[i], origin, dir, 0.0, best, &h)) {
      best = h.t;
      *hit = h;
      hit->primitive = int(i);
      found = true;
    }
  }
  return found;
}

RenderOutput Render(const Scene& scene, const RenderCamera& cam, const RenderOptions& options) {
  THROW_CHECK(options.Check());
  THROW_CHECK(cam.width > 0 && cam.height > 0);
  for (const auto& p : scene.primitives) {
    THROW_CHECK(p.material.texture >= 0 && p.material.texture < int(scene.textures.size()),
                "primitive refers to a missing texture");
  }
  RenderOutput out;
  out.image.create(cam.height, cam.width, CV_32FC3);
  out.depth.create(cam.height, cam.width, CV_32F);
  out.primitive.create(cam.height, cam.width, CV_32S);

  const Eigen::Matrix3d Kinv = cam.K.inverse();
  const Eigen::Matrix3d Rt = cam.R.transpose();
  const Vector3d C = cam.Centre();
  const double focal = 0.5 * (cam.K(0, 0) + cam.K(1, 1));
  const Vector3d sun = scene.sun_direction.normalized();
  const int T = options.tile;
  const int tiles_x = (cam.width + T - 1) / T, tiles_y = (cam.height + T - 1) / T;

  std::vector<int> casters;
  for (size_t i = 0; i < scene.primitives.size(); ++i) {
    if (scene.primitives[i].casts_shadow && !scene.primitives[i].material.emissive) {
      casters.push_back(int(i));
    }
  }
  // World direction of the ray through pixel (x, y), scaled so its camera z is 1: the hit
  // parameter is then the depth.
  auto ray = [&](double x, double y) { return Vector3d(Rt * (Kinv * Vector3d(x, y, 1.0))); };

  auto render_tile = [&](int tile_index) {
    const int tx = tile_index % tiles_x, ty = tile_index / tiles_x;
    const int x0 = tx * T, y0 = ty * T;
    const int x1 = std::min(cam.width, x0 + T), y1 = std::min(cam.height, y0 + T);
    // Frustum of this tile (half a pixel margin): keep primitives whose bounding sphere
    // reaches inside all four side planes.
    const Vector3d corners[4] = {ray(x0 - 0.5, y0 - 0.5), ray(x1 - 0.5, y0 - 0.5),
                                 ray(x1 - 0.5, y1 - 0.5), ray(x0 - 0.5, y1 - 0.5)};
    Vector3d normals[4];
    const Vector3d mid = corners[0] + corners[1] + corners[2] + corners[3];
    for (int k = 0; k < 4; ++k) {
      normals[k] = corners[k].cross(corners[(k + 1) % 4]).normalized();
      if (normals[k].dot(mid) < 0) normals[k] = -normals[k];
    }
    const Vector3d forward = Rt.col(2);
    std::vector<int> visible;
    for (size_t i = 0; i < scene.primitives.size(); ++i) {
      const Primitive& p = scene.primitives[i];
      const Vector3d v = p.bound_centre - C;
      bool in = v.dot(forward) > -p.bound_radius;
      for (int k = 0; k < 4 && in; ++k) in = normals[k].dot(v) > -p.bound_radius;
      if (in) visible.push_back(int(i));
    }
    RayHit h, best_hit, shadow_hit;
    for (int y = y0; y < y1; ++y) {
      float* img = out.image.ptr<float>(y);
      float* dep = out.depth.ptr<float>(y);
      int* prim = out.primitive.ptr<int>(y);
      for (int x = x0; x < x1; ++x) {
        const Vector3d d = ray(x, y);
        double best = std::numeric_limits<double>::infinity();
        int hit_index = -1;
        for (int i : visible) {
          if (IntersectPrimitive(scene.primitives[i], C, d, 0.0, best, &h)) {
            best = h.t;
            best_hit = h;
            hit_index = i;
          }
        }
        Vector3f colour;
        if (hit_index < 0) {
          const double elev = std::max(0.0, d.normalized().z());
          colour = scene.sky_horizon + float(std::sqrt(elev)) * (scene.sky_zenith - scene.sky_horizon);
          dep[x] = 0.0f;
        } else {
          const Primitive& p = scene.primitives[hit_index];
          const SurfaceMaterial& m = p.material;
          const double dn = d.norm();
          const double cos_inc = std::max(0.05, std::abs(best_hit.normal.dot(d)) / dn);
          const double footprint = best / focal * m.texels_per_metre /
                                   std::pow(cos_inc, options.slant_exponent);
          const double ca = std::cos(m.angle), sa = std::sin(m.angle);
          const Vector2d& st = best_hit.st;
          const double u = (ca * st.x() - sa * st.y()) * m.texels_per_metre + m.offset.x();
          const double v = (sa * st.x() + ca * st.y()) * m.texels_per_metre + m.offset.y();
          const Vector3f albedo =
              scene.textures[m.texture]->Sample(u, v, footprint).cwiseProduct(m.tint);
          if (m.emissive) {
            colour = albedo;
          } else {
            double lambert = best_hit.normal.dot(sun);
            if (lambert > 0 && options.shadows) {
              const Vector3d xw = C + best * d;
              const Vector3d origin = xw + best_hit.normal * (1e-4 * (1.0 + best));
              for (int i : casters) {
                if (i == hit_index) continue;  // convex solids cannot shadow themselves
                const Primitive& q = scene.primitives[i];
                if (!RayMayHitSphere(origin, sun, q.bound_centre, q.bound_radius)) continue;
                if (IntersectPrimitive(q, origin, sun, 0.0, 1e9, &shadow_hit)) {
                  lambert = 0.0;
                  break;
                }
              }
            }
            const Vector3f light =
                scene.ambient_colour + float(std::max(0.0, lambert)) * scene.sun_colour;
            colour = albedo.cwiseProduct(light);
          }
          dep[x] = float(best);
        }
        prim[x] = hit_index;
        img[3 * x + 0] = colour[0];
        img[3 * x + 1] = colour[1];
        img[3 * x + 2] = colour[2];
      }
    }
  };
  const int num_tiles = tiles_x * tiles_y;
  if (options.parallel) {
    cv::parallel_for_(cv::Range(0, num_tiles), [&](const cv::Range& r) {
      for (int i = r.start; i < r.end; ++i) render_tile(i);
    });
  } else {
    for (int i = 0; i < num_tiles; ++i) render_tile(i);
  }
  return out;
}

}  // namespace traqpoint
