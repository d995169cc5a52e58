#include "render/gripper_draw.hpp"

namespace hgf::render {

void draw_gripper(Image& img, const Eigen::Matrix4d& T, double width, const labels::Gripper& g,
                  const Eigen::Matrix3d& K, double xo, std::array<uint8_t, 3> color) {
  // Gripper frame G: origin at the TCP, z approach, x closing (docs/gripper.md).
  const double h = 0.5 * width, tip = g.finger_tip_depth, base = tip - g.finger_length;
  const std::array<Eigen::Vector3d, 6> P = {
      Eigen::Vector3d(-h, 0, tip), Eigen::Vector3d(-h, 0, base),
      Eigen::Vector3d(h, 0, base), Eigen::Vector3d(h, 0, tip),
      Eigen::Vector3d(0, 0, base), Eigen::Vector3d(0, 0, base - 0.04)};
  std::array<Eigen::Vector2d, 6> uv;
  for (size_t i = 0; i < P.size(); ++i) {
    const Eigen::Vector3d x = T.topLeftCorner<3, 3>() * P[i] + T.topRightCorner<3, 1>();
    if (x.z() <= 1e-3) return;  // behind the camera
    const Eigen::Vector3d p = K * x;
    uv[i] = {p.x() / p.z() + xo, p.y() / p.z()};
  }
  const std::array<std::pair<int, int>, 4> E = {{{0, 1}, {1, 2}, {2, 3}, {4, 5}}};
  for (auto [a, b] : E) draw_line(img, uv[a].x(), uv[a].y(), uv[b].x(), uv[b].y(), color, 2);
}

}  // namespace hgf::render
