#include "data/preview.hpp"

#include <algorithm>

#include "render/camera.hpp"
#include "render/gripper_draw.hpp"

namespace hgf::data {

render::Image preview_samples(const std::vector<Sample>& samples, int S,
                              const labels::Gripper& gripper, int max_grasps) {
  const int rows = static_cast<int>(samples.size());
  render::Image img(3 * S + 8, std::max(1, rows) * (S + 4), {255, 255, 255});
  for (int r = 0; r < rows; ++r) {
    const Sample& s = samples[static_cast<size_t>(r)];
    const int y0 = r * (S + 4);
    float dmax = 0, dmin = 1e9f;
    for (float d : s.depth)
      if (d > 0) dmax = std::max(dmax, d), dmin = std::min(dmin, d);
    for (int y = 0; y < S; ++y)
      for (int x = 0; x < S; ++x) {
        const size_t p = static_cast<size_t>(y) * static_cast<size_t>(S) + static_cast<size_t>(x);
        img.set(x, y0 + y, {s.rgb[3 * p], s.rgb[3 * p + 1], s.rgb[3 * p + 2]});
        const float d = s.depth[p];
        const auto g =
            static_cast<uint8_t>(d > 0 ? 40 + 200 * (dmax - d) / std::max(1e-6f, dmax - dmin) : 0);
        img.set(S + 4 + x, y0 + y, {g, g, g});
        const uint8_t m = s.mask[p];
        img.set(2 * S + 8 + x, y0 + y,
                m == 1 ? std::array<uint8_t, 3>{230, 170, 140}
                       : (m == 2 ? std::array<uint8_t, 3>{70, 120, 220}
                                 : std::array<uint8_t, 3>{20, 20, 20}));
      }
    Eigen::Matrix3d K = crop_K(s, S);
    K(1, 2) += y0;
    const int n = std::min<int>(max_grasps, static_cast<int>(s.num_grasps()));
    for (int g = 0; g < n; ++g) {
      const auto gi = static_cast<size_t>(g * s.num_grasps() / std::max(1, n));
      render::draw_gripper(img, s.T_cam_wrist * s.T_wrist_grasp[gi], s.grasp_width[gi], gripper, K,
                           0, render::palette(g));
    }
  }
  return img;
}

Eigen::Matrix3d crop_K(const Sample& s, int S, double scale) {
  render::Intrinsics full;
  full.fx = s.K(0, 0);
  full.fy = s.K(1, 1);
  full.cx = s.K(0, 2);
  full.cy = s.K(1, 2);
  const auto ci = render::crop_intrinsics(full, {s.crop_box[0], s.crop_box[1], s.crop_box[2]}, S);
  Eigen::Matrix3d K = ci.K();
  // Pixel centres: a pixel (u, v) of the crop covers [u·scale, (u+1)·scale) when magnified.
  K.row(0) *= scale;
  K.row(1) *= scale;
  K(0, 2) += 0.5 * (scale - 1);
  K(1, 2) += 0.5 * (scale - 1);
  return K;
}

render::Image grasp_panel(const Sample& s, int S, const std::vector<Eigen::Matrix4d>& T_wrist_grasp,
                          const std::vector<double>& widths, const labels::Gripper& gripper,
                          int scale, const std::vector<float>& contact,
                          std::optional<std::array<uint8_t, 3>> color) {
  render::Image img(S * scale, S * scale);
  for (int y = 0; y < S * scale; ++y)
    for (int x = 0; x < S * scale; ++x) {
      const size_t p =
          static_cast<size_t>(y / scale) * static_cast<size_t>(S) + static_cast<size_t>(x / scale);
      img.set(x, y, {s.rgb[3 * p], s.rgb[3 * p + 1], s.rgb[3 * p + 2]});
    }
  const Eigen::Matrix3d K = crop_K(s, S, scale);
  if (!contact.empty())
    for (size_t v = 0; v < contact.size() && 3 * v + 2 < s.hand_vertices.size(); ++v) {
      if (contact[v] < 0.5f) continue;
      const Eigen::Vector4d xw(s.hand_vertices[3 * v], s.hand_vertices[3 * v + 1],
                               s.hand_vertices[3 * v + 2], 1.0);
      const Eigen::Vector3d xc = (s.T_cam_wrist * xw).head<3>();
      if (xc.z() <= 1e-3) continue;
      const Eigen::Vector3d uv = K * xc;
      const int u = static_cast<int>(uv.x() / uv.z()), w = static_cast<int>(uv.y() / uv.z());
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) img.set(u + dx, w + dy, {230, 30, 30});
    }
  for (size_t g = 0; g < T_wrist_grasp.size(); ++g)
    render::draw_gripper(img, s.T_cam_wrist * T_wrist_grasp[g], g < widths.size() ? widths[g] : 0.0,
                         gripper, K, 0, color ? *color : render::palette(static_cast<int64_t>(g)));
  return img;
}

}  // namespace hgf::data
