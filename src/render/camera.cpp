#include "render/camera.hpp"

#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <tuple>

#include "core/error.hpp"

namespace hgf::render {

Eigen::Matrix3d Intrinsics::K() const {
  Eigen::Matrix3d k;
  k << fx, 0, cx, 0, fy, cy, 0, 0, 1;
  return k;
}

Eigen::Vector2d Intrinsics::project(const Eigen::Vector3d& x) const {
  return {fx * x.x() / x.z() + cx, fy * x.y() / x.z() + cy};
}

Eigen::Vector3d Intrinsics::ray(double u, double v) const {
  return {(u - cx) / fx, (v - cy) / fy, 1.0};
}

void Intrinsics::validate(const std::string& where) const {
  const bool finite =
      std::isfinite(fx) && std::isfinite(fy) && std::isfinite(cx) && std::isfinite(cy);
  check(finite, where, "intrinsics must be finite numbers");
  check(fx > 0 && fy > 0, where, "focal lengths fx, fy must be positive pixels");
  check(width > 0 && height > 0, where, "image width and height must be positive");
  // A focal length of 1e300 or 1e-300 pixels is finite and positive but no camera: every ray
  // would be the optical axis (or the image plane). Bound the fields of view instead of the
  // numbers, which scale with the resolution.
  for (const auto& [name, f, side] : {std::tuple{"fx", fx, width}, std::tuple{"fy", fy, height}}) {
    const double fov = 2 * std::atan(0.5 * side / f) * 180 / std::numbers::pi;
    if (fov >= kMinFovDeg && fov <= kMaxFovDeg) continue;
    char msg[256];
    std::snprintf(msg, sizeof msg,
                  "%s = %g pixels gives a field of view of %.3g degrees over %d pixels; a camera "
                  "has %g to %g degrees (%s in [%.3g, %.3g] pixels)",
                  name, f, fov, side, kMinFovDeg, kMaxFovDeg, name,
                  0.5 * side / std::tan(0.5 * kMaxFovDeg * std::numbers::pi / 180),
                  0.5 * side / std::tan(0.5 * kMinFovDeg * std::numbers::pi / 180));
    throw Error(where + ": " + msg);
  }
}

CropBox wilor_crop(const Eigen::Vector4d& box, double rescale) {
  check(box.allFinite() && box(2) >= box(0) && box(3) >= box(1), "wilor_crop",
        "box must be finite with xmin <= xmax and ymin <= ymax");
  check(rescale > 0, "wilor_crop", "rescale must be positive");
  const double cx = 0.5 * (box(0) + box(2)), cy = 0.5 * (box(1) + box(3));
  const double side = std::max(1.0, rescale * std::max(box(2) - box(0), box(3) - box(1)));
  return {cx - 0.5 * side, cy - 0.5 * side, side};
}

Eigen::Vector4d bounding_box(const Intrinsics& cam, const std::vector<Eigen::Vector3d>& points) {
  check(!points.empty(), "bounding_box", "no points to bound");
  const double inf = std::numeric_limits<double>::infinity();
  Eigen::Vector4d b(inf, inf, -inf, -inf);
  for (const auto& p : points) {
    check(p.z() > 0, "bounding_box", "a point lies behind the camera (z <= 0)");
    const Eigen::Vector2d uv = cam.project(p);
    b(0) = std::min(b(0), uv.x());
    b(1) = std::min(b(1), uv.y());
    b(2) = std::max(b(2), uv.x());
    b(3) = std::max(b(3), uv.y());
  }
  return b;
}

Intrinsics crop_intrinsics(const Intrinsics& cam, const CropBox& crop, int size) {
  const double s = size / crop.side;
  Intrinsics c;
  c.fx = cam.fx * s;
  c.fy = cam.fy * s;
  c.cx = (cam.cx - crop.x0) * s;
  c.cy = (cam.cy - crop.y0) * s;
  c.width = c.height = size;
  return c;
}

}  // namespace hgf::render
