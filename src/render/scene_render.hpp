// RGB-D rendering of a hand-object scene by Embree ray casting, straight into the hand crop: each
// crop pixel's ray goes through the matching full-image pixel, so the crop is exactly what cutting
// a full render would give (pixels outside the full image are black with depth 0, as WiLoR pads).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <array>
#include <cstdint>
#include <functional>
#include <vector>

#include "labels/mesh.hpp"
#include "render/camera.hpp"

namespace hgf::render {

struct SceneObject {
  labels::TriMesh mesh;         // in its own frame
  Eigen::Isometry3d T_cam_obj;  // its frame -> camera
  uint8_t label = 0;            // mask value (1 hand, 2 object)
  // Albedo (RGB in [0, 1]) at a point given in the object's own frame.
  std::function<Eigen::Vector3d(const Eigen::Vector3d&)> albedo;
};

struct Lighting {
  Eigen::Vector3d direction{0.3, 0.4, 1.0};  // camera frame, from the light into the scene
  double ambient = 0.35, diffuse = 0.65, specular = 0.15;
  std::array<Eigen::Vector3d, 2> background{Eigen::Vector3d(0.6, 0.6, 0.6),
                                            Eigen::Vector3d(0.3, 0.3, 0.3)};  // top, bottom
  double background_noise = 0.03;
  uint64_t noise_seed = 0;
};

struct RenderedCrop {
  int size = 0;
  std::vector<uint8_t> rgb;   // [S, S, 3]
  std::vector<float> depth;   // [S, S] z in the camera frame (m), 0 where nothing was hit
  std::vector<uint8_t> mask;  // [S, S] SceneObject::label of the hit, 0 for none
};

RenderedCrop render_crop(const std::vector<SceneObject>& scene, const Intrinsics& cam,
                         const CropBox& crop, int size, const Lighting& light);

}  // namespace hgf::render
