// A CPU ray caster for procedural scenes of textured solids: exact per-pixel depth, the
// primitive seen at each pixel, and a shaded image with cast shadows.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "traqpoint/data/render_texture.h"

namespace traqpoint {

// How a photo is laid on a surface. Surface coordinates (s, t) are metres along the
// surface's tangent axes; texel = Rot(angle) * (s, t) * texels_per_metre + offset.
struct SurfaceMaterial {
  int texture = 0;                         // index into Scene::textures
  double texels_per_metre = 200.0;         // level-0 texels per metre of surface
  double angle = 0.0;                      // rotation of the photo on the surface (radians)
  Eigen::Vector2d offset = {0.0, 0.0};     // texel offset (which part of the photo shows)
  Eigen::Vector3f tint = {1.0f, 1.0f, 1.0f};  // BGR albedo multiplier
  bool emissive = false;                   // far background: no shading and no shadows
};

enum class PrimitiveType {
  kQuad,      // a two-sided rectangle (walls, boards, the ground)
  kConvex,    // an intersection of half-spaces (boxes, prisms, wedges)
  kCylinder,  // a vertical cylinder with caps; `inside` = seen from inside (background)
};

struct Primitive {
  PrimitiveType type = PrimitiveType::kQuad;
  SurfaceMaterial material;
  bool casts_shadow = true;

  // kQuad: centre, orthonormal in-plane axes, half extents along them.
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis_u = Eigen::Vector3d::UnitX(), axis_v = Eigen::Vector3d::UnitY();
  double half_u = 1.0, half_v = 1.0;

  // kConvex: faces n . x <= d as (n, d) with unit n.
  std::vector<Eigen::Vector4d> planes;

  // kCylinder: axis is vertical through `centre` (x, y); z in [z0, z1].
  double radius = 1.0, z0 = 0.0, z1 = 1.0;
  bool inside = false;

  // Bounding sphere, for culling (set by the factories below).
  Eigen::Vector3d bound_centre = Eigen::Vector3d::Zero();
  double bound_radius = 0.0;

  static Primitive Quad(const Eigen::Vector3d& centre, const Eigen::Vector3d& axis_u,
                        const Eigen::Vector3d& axis_v, double half_u, double half_v);
  // Box of the given full size, rotated by `yaw` about the vertical axis, resting with its
  // centre at `centre`.
  static Primitive Box(const Eigen::Vector3d& centre, const Eigen::Vector3d& size, double yaw);
  // Vertical prism over a regular `sides`-gon of circumradius `radius`, z in [z0, z1].
  static Primitive Prism(const Eigen::Vector3d& base_centre, int sides, double radius,
                         double height, double yaw);
  static Primitive Cylinder(const Eigen::Vector3d& base_centre, double radius, double height,
                            bool inside = false);
};

// Everything the renderer needs. World frame: z up, metres.
struct Scene {
  std::vector<Primitive> primitives;
  std::vector<std::shared_ptr<const MipTexture>> textures;
  Eigen::Vector3d sun_direction = Eigen::Vector3d(0.3, 0.2, 0.9).normalized();  // to the sun
  Eigen::Vector3f sun_colour = {1.0f, 1.0f, 1.0f};        // BGR, direct light
  Eigen::Vector3f ambient_colour = {0.45f, 0.42f, 0.4f};  // BGR, sky light
  Eigen::Vector3f sky_horizon = {0.95f, 0.85f, 0.75f};    // BGR
  Eigen::Vector3f sky_zenith = {0.85f, 0.55f, 0.3f};      // BGR
};

// Pinhole camera, OpenCV axes (x right, y down, z forward); pixel centres at integer
// coordinates; x_cam = R * x_world + t (cam_from_world).
struct RenderCamera {
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  int width = 640, height = 480;
  Eigen::Vector3d Centre() const { return -R.transpose() * t; }
};

struct RenderOptions {
  bool shadows = true;   // trace a shadow ray per pixel towards the sun
  int tile = 16;         // tile size (pixels) for per-tile frustum culling
  bool parallel = false; // split tiles over OpenCV threads (off when frames run in parallel)
  // Texture footprint = pixel size on the surface / |cos(incidence)|^exponent: 1 = never
  // aliases but blurs grazing surfaces, 0 = ignores slant (aliases on the ground).
  double slant_exponent = 0.75;
  bool Check() const;
};

struct RenderOutput {
  cv::Mat image;      // CV_32FC3, BGR, linear, about [0, 1]
  cv::Mat depth;      // CV_32F, camera z in metres (exact ray hit), 0 where only sky
  cv::Mat primitive;  // CV_32S, index into Scene::primitives, -1 for sky
};

RenderOutput Render(const Scene& scene, const RenderCamera& camera,
                    const RenderOptions& options = {});

// One ray-primitive hit. `t` is the ray parameter (camera z when dir has unit camera z).
struct RayHit {
  double t = 0.0;
  int primitive = -1;
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();  // unit, facing the ray origin
  Eigen::Vector2d st = Eigen::Vector2d::Zero();      // surface coordinates (metres)
};

// Nearest hit with t in (t_min, t_max), or false.
bool IntersectPrimitive(const Primitive& p, const Eigen::Vector3d& origin,
                        const Eigen::Vector3d& dir, double t_min, double t_max, RayHit* hit);
// Nearest hit over the whole scene.
bool CastRay(const Scene& scene, const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
             RayHit* hit);

}  // namespace traqpoint
