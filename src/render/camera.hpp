// Pinhole cameras and the hand crop. One crop rule is shared by the synthetic renderer and the
// deployment path, so a network sees the same framing in training and on a robot.
// Camera frame: OpenCV (x right, y down, z forward = optical axis), metres; pixel (u, v) has its
// centre at integer + 0.5 coordinates measured from the top-left image corner.
#pragma once

#include <Eigen/Core>

#include <string>
#include <vector>

namespace hgf::render {

struct Intrinsics {
  double fx = 600, fy = 600, cx = 320, cy = 240;
  int width = 640, height = 480;

  Eigen::Matrix3d K() const;
  // Pixel of a camera-frame point (z > 0).
  Eigen::Vector2d project(const Eigen::Vector3d& x_cam) const;
  // Unit-free ray direction (z = 1) through pixel coordinates (u, v).
  Eigen::Vector3d ray(double u, double v) const;
  // Finite, positive size, and focal lengths giving a field of view a camera has
  // (kMinFovDeg..kMaxFovDeg along each axis).
  void validate(const std::string& where) const;
  static constexpr double kMinFovDeg = 0.1, kMaxFovDeg = 175.0;
};

// A square crop of the full image: top-left corner (x0, y0) and side, in full-image pixels; it may
// extend past the image border (those pixels are black, as in WiLoR's padded crop).
struct CropBox {
  double x0 = 0, y0 = 0, side = 1;
};

// WiLoR's rule: a square centred on the box centre whose side is `rescale` times the larger box
// extent (2.0 in WiLoR's demo). Box as (xmin, ymin, xmax, ymax) pixels.
CropBox wilor_crop(const Eigen::Vector4d& box, double rescale = 2.0);
// Tight box of projected points (camera frame, z > 0).
Eigen::Vector4d bounding_box(const Intrinsics& cam, const std::vector<Eigen::Vector3d>& points);
// Intrinsics of the crop resized to `size` x `size` pixels.
Intrinsics crop_intrinsics(const Intrinsics& cam, const CropBox& crop, int size);

}  // namespace hgf::render
