#include "render/scene_render.hpp"

#include <algorithm>
#include <cmath>

#include "core/error.hpp"
#include "core/rng.hpp"
#include "labels/raycast.hpp"

namespace hgf::render {

RenderedCrop render_crop(const std::vector<SceneObject>& scene, const Intrinsics& cam,
                         const CropBox& crop, int size, const Lighting& light) {
  check(!scene.empty(), "render_crop", "the scene has no objects");
  check(size > 0 && crop.side > 0, "render_crop", "crop size and side must be positive");
  // One Embree scene holding every object in the camera frame; face ranges tell them apart.
  labels::TriMesh all;
  std::vector<Eigen::Index> face_end;
  Eigen::Index nv = 0, nf = 0;
  for (const auto& o : scene) {
    nv += o.mesh.vertices.rows();
    nf += o.mesh.faces.rows();
  }
  all.vertices.resize(nv, 3);
  all.normals.resize(nv, 3);
  all.faces.resize(nf, 3);
  nv = nf = 0;
  for (const auto& o : scene) {
    const Eigen::Matrix3d R = o.T_cam_obj.linear();
    for (Eigen::Index i = 0; i < o.mesh.vertices.rows(); ++i) {
      all.vertices.row(nv + i) =
          (o.T_cam_obj * Eigen::Vector3d(o.mesh.vertices.row(i))).transpose();
      all.normals.row(nv + i) = (R * Eigen::Vector3d(o.mesh.normals.row(i))).transpose();
    }
    all.faces.middleRows(nf, o.mesh.faces.rows()) = o.mesh.faces.array() + static_cast<int>(nv);
    nv += o.mesh.vertices.rows();
    nf += o.mesh.faces.rows();
    face_end.push_back(nf);
  }
  const labels::RayCaster caster(all);
  std::vector<Eigen::Isometry3d> T_obj_cam;
  for (const auto& o : scene) T_obj_cam.push_back(o.T_cam_obj.inverse());

  RenderedCrop out;
  out.size = size;
  const size_t px = static_cast<size_t>(size) * static_cast<size_t>(size);
  out.rgb.assign(px * 3, 0);
  out.depth.assign(px, 0.f);
  out.mask.assign(px, 0);
  const Eigen::Vector3d l = light.direction.normalized();
  Rng noise(light.noise_seed, 7);
  const double step = crop.side / size;
  for (int r = 0; r < size; ++r) {
    for (int c = 0; c < size; ++c) {
      const size_t p = static_cast<size_t>(r) * static_cast<size_t>(size) + static_cast<size_t>(c);
      const double u = crop.x0 + (c + 0.5) * step, v = crop.y0 + (r + 0.5) * step;
      const double jitter = light.background_noise * (2 * noise.uniform() - 1);
      if (u < 0 || v < 0 || u >= cam.width || v >= cam.height) continue;  // padded: black
      const Eigen::Vector3d dir = cam.ray(u, v);
      Eigen::Vector3d color;
      const auto hit = caster.closest(Eigen::Vector3d::Zero(), dir);
      if (!hit) {
        const double a = v / cam.height;
        color = (1 - a) * light.background[0] + a * light.background[1];
        color.array() += jitter;
      } else {
        const auto k = static_cast<size_t>(std::upper_bound(face_end.begin(), face_end.end(),
                                                            static_cast<Eigen::Index>(hit->face)) -
                                           face_end.begin());
        const SceneObject& o = scene[k];
        Eigen::Vector3d n = hit->normal;
        const Eigen::Vector3d view = -dir.normalized();
        if (n.dot(view) < 0) n = -n;  // shade the side we see
        const Eigen::Vector3d albedo = o.albedo(T_obj_cam[k] * hit->point);
        const double diff = std::max(0.0, n.dot(-l));
        const Eigen::Vector3d h = (view - l).normalized();
        const double spec = light.specular * std::pow(std::max(0.0, n.dot(h)), 32.0);
        color = albedo * (light.ambient + light.diffuse * diff) + Eigen::Vector3d::Constant(spec);
        color.array() += 0.3 * jitter;
        out.depth[p] = static_cast<float>(hit->point.z());
        out.mask[p] = o.label;
      }
      for (int ch = 0; ch < 3; ++ch)
        out.rgb[3 * p + static_cast<size_t>(ch)] =
            static_cast<uint8_t>(std::lround(255.0 * std::clamp(color(ch), 0.0, 1.0)));
    }
  }
  return out;
}

}  // namespace hgf::render
