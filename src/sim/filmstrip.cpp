#include "sim/filmstrip.hpp"

#include <algorithm>
#include <cstdio>

#include "core/error.hpp"
#include "render/plot.hpp"
#include "render/raster.hpp"

namespace hgf::sim {

namespace {

void append(render::Mesh& out, const labels::TriMesh& m, const Eigen::Isometry3d& T,
            std::array<uint8_t, 3> color) {
  const auto base = static_cast<int64_t>(out.vertices.size());
  for (Eigen::Index i = 0; i < m.vertices.rows(); ++i) {
    const Eigen::Vector3d v = T * Eigen::Vector3d(m.vertices.row(i).transpose());
    out.vertices.push_back({v.x(), v.y(), v.z()});
  }
  for (Eigen::Index f = 0; f < m.faces.rows(); ++f) {
    out.faces.push_back({base + m.faces(f, 0), base + m.faces(f, 1), base + m.faces(f, 2)});
    out.face_colors.push_back(color);
  }
}

std::array<uint8_t, 3> outcome_color(Outcome o) {
  switch (o) {
    case Outcome::Success:
      return {30, 140, 60};
    case Outcome::Collision:
      return {200, 40, 40};
    case Outcome::Missed:
      return {120, 120, 120};
    case Outcome::Slipped:
      return {220, 130, 20};
    case Outcome::Ejected:
      return {150, 40, 160};
    default:
      return {20, 20, 20};
  }
}

}  // namespace

void write_filmstrip(const std::string& path, const labels::Gripper& g,
                     const labels::TriMesh& object, const std::vector<FilmstripRow>& rows,
                     int panel) {
  check(!rows.empty(), path, "no trials to draw");
  check(panel >= 64 && panel <= 1024, path, "panel size must be in [64, 1024] pixels");
  size_t cols = 1;
  for (const auto& r : rows) cols = std::max(cols, r.result.frames.size());
  const int label_w = 150, header = 18;
  const int W = label_w + static_cast<int>(cols) * panel;
  const int H = static_cast<int>(rows.size()) * (panel + header);
  render::Image img(W, H);
  std::vector<render::TextLabel> text;
  const Eigen::Vector3d lo = object.vertices.colwise().minCoeff(),
                        hi = object.vertices.colwise().maxCoeff();
  const double obj_radius = 0.5 * (hi - lo).norm();
  const labels::TriMesh palm = labels::make_box(g.palm_size);
  const labels::TriMesh finger =
      labels::make_box({g.finger_thickness, g.finger_width, g.finger_length});
  for (size_t r = 0; r < rows.size(); ++r) {
    const auto& row = rows[r];
    const int y0 = static_cast<int>(r) * (panel + header);
    const auto c = outcome_color(row.result.outcome);
    text.push_back({6, y0 + header + 16.0, row.label, 13, {0, 0, 0}});
    text.push_back({6, y0 + header + 34.0, outcome_name(row.result.outcome), 13, c});
    char buf[96];
    std::snprintf(buf, sizeof buf, "t = %.2f s", row.result.time);
    text.push_back({6, y0 + header + 52.0, buf, 11, {60, 60, 60}});
    std::snprintf(buf, sizeof buf, "offset %.1f mm", 1e3 * row.result.final_offset);
    text.push_back({6, y0 + header + 68.0, buf, 11, {60, 60, 60}});
    if (row.result.frames.empty()) continue;
    const auto& f0 = row.result.frames.front();
    const Eigen::Matrix3d R0 = f0.T_world_grasp.linear();
    const double reach = (f0.T_world_obj.translation() - f0.T_world_grasp.translation()).norm();
    const double extent = 1.15 * std::max({obj_radius + reach, g.finger_length + g.palm_size.z(),
                                           0.5 * g.palm_size.x() + 0.01});
    for (size_t k = 0; k < row.result.frames.size(); ++k) {
      const auto& f = row.result.frames[k];
      render::Mesh scene;
      append(scene, object, f.T_world_obj, {120, 150, 190});
      const Eigen::Isometry3d& G = f.T_world_grasp;
      Eigen::Isometry3d P = Eigen::Isometry3d::Identity();
      P.translation() =
          Eigen::Vector3d(0, 0, g.finger_tip_depth - g.finger_length - g.palm_size.z() / 2);
      append(scene, palm, G * P, {70, 70, 75});
      for (int s : {-1, 1}) {
        Eigen::Isometry3d F = Eigen::Isometry3d::Identity();
        F.translation() = Eigen::Vector3d(s * (f.opening / 2 + g.finger_thickness / 2), 0,
                                          g.finger_tip_depth - g.finger_length / 2);
        append(scene, finger, G * F, {235, 140, 40});
      }
      // Seen along the start pose's y axis, centred on the current TCP, approach pointing down.
      const Eigen::Vector3d tcp = G.translation();
      // Slightly oblique (from +x and behind the palm) so the solids read as 3-D.
      const Eigen::Vector3d eye =
          tcp + 0.5 * (R0.col(1) + 0.35 * R0.col(0) - 0.3 * R0.col(2)).normalized();
      const Eigen::Vector3d up = -R0.col(2);
      render::View view;
      view.eye = {eye.x(), eye.y(), eye.z()};
      view.target = {tcp.x(), tcp.y(), tcp.z()};
      view.up = {up.x(), up.y(), up.z()};
      view.extent = extent;
      const int x0 = label_w + static_cast<int>(k) * panel;
      render::draw(img, scene, view, x0, y0 + header, panel, panel);
      std::snprintf(buf, sizeof buf, "%s  %.2f s", f.phase.c_str(), f.time);
      text.push_back({x0 + 4.0, y0 + 13.0, buf, 11, {40, 40, 40}});
      // Panel frame.
      for (int e = 0; e < panel; ++e) {
        img.set(x0 + e, y0 + header, {210, 210, 210});
        img.set(x0, y0 + header + e, {210, 210, 210});
      }
    }
  }
  render::draw_text(img, text);
  render::write_png(path, img);
}

}  // namespace hgf::sim
