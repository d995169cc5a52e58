#include "deploy/outputs.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <sstream>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "data/taxonomy.hpp"
#include "geometry/pose_io.hpp"
#include "render/gripper_draw.hpp"
#include "render/plot.hpp"

namespace hgf::deploy {

nlohmann::json frames_json() {
  return {{"units", "metres, radians"},
          {"T_a_b", "maps b coordinates into frame a (row-major 4x4, last row 0 0 0 1)"},
          {"cam", "C: OpenCV camera of the RGB image (x right, y down, z forward)"},
          {"base", "B: robot base, given by the extrinsics T_base_cam"},
          {"wrist",
           "W: MANO root joint of the (right-hand) model, canonical axes (docs/frames.md); for a "
           "left hand, the mirrored camera's wrist (docs/deployment.md)"},
          {"grasp", "G: gripper frame (gripper.frame)"}};
}

nlohmann::json hand_json(const HandResult& r, const std::optional<Eigen::Matrix4d>& T_base_cam,
                         int taxonomy_top) {
  const auto& d = r.detection;
  nlohmann::json h;
  h["is_right"] = d.right;
  h["box"] = d.box;
  h["detection_score"] = d.score;
  h["T_cam_wrist"] = pose_to_json(r.T_cam_wrist);
  h["T_cam_wrist_input"] = pose_to_json(r.T_cam_wrist_input);
  if (T_base_cam) h["T_base_wrist"] = pose_to_json(*T_base_cam * r.T_cam_wrist);
  h["icp"] = {{"status", r.icp_status},
              {"applied", r.icp.applied},
              {"shift", r.icp.shift},
              {"ray", {r.icp.ray.x(), r.icp.ray.y(), r.icp.ray.z()}},
              {"residual_before", r.icp.residual_before},
              {"residual", r.icp.residual},
              {"observed_points", r.icp.observed},
              {"model_points", r.icp.model},
              {"inliers", r.icp.inliers},
              {"iterations", r.icp.iterations},
              {"converged", r.icp.converged}};
  // A rigid registration's report; `vertices` which vertices it registered: the palm's when
  // asked for and enough of them faced the camera, else every camera-facing one.
  auto rigid_json = [](const std::string& status, const render::RigidIcpReport& g) {
    return nlohmann::json{{"status", status},
                          {"applied", g.applied},
                          {"T", pose_to_json(g.T)},
                          {"rotation", g.rotation},
                          {"translation", g.translation},
                          {"residual_before", g.residual_before},
                          {"residual", g.residual},
                          {"votes_before", g.votes_before},
                          {"votes", g.votes},
                          {"iterations", g.iterations},
                          {"converged", g.converged},
                          {"vertices", g.subset ? "palm" : "hand"},
                          {"model_points", g.model},
                          {"start", g.start},
                          {"solver", render::rigid_solver_name(g.solver)}};
  };
  if (!r.rigid_status.empty()) h["icp"]["rigid"] = rigid_json(r.rigid_status, r.rigid);
  if (!r.palm_status.empty()) h["icp"]["palm"] = rigid_json(r.palm_status, r.palm);
  h["scene_points"] = r.scene_points;
  h["hand_points"] = r.hand_points;
  h["taxonomy_top"] = data::taxonomy_top(r.class_probs, taxonomy_top);
  h["contact"] = r.contact;
  h["generated"] = r.T_cam_grasp.size();
  nlohmann::json gs = nlohmann::json::array();
  int rank = 0;
  for (const int i : r.ranking.order) {
    const auto& s = r.ranking.scores[static_cast<size_t>(i)];
    nlohmann::json g = {{"rank", rank++},
                        {"sample", i},
                        {"T_cam_grasp", pose_to_json(r.T_cam_grasp[static_cast<size_t>(i)])},
                        {"T_wrist_grasp", pose_to_json(r.T_wrist_grasp[static_cast<size_t>(i)])},
                        {"width", s.width},
                        {"width_source", s.width_source},
                        {"score", s.score},
                        {"density", s.density},
                        {"contact_score", s.contact},
                        {"collision_points", s.collision_points},
                        {"colliding", s.colliding},
                        {"contact_points", s.contact_points},
                        {"contact_colliding", s.contact_colliding},
                        {"too_wide", s.too_wide}};
    if (T_base_cam)
      g["T_base_grasp"] = pose_to_json(*T_base_cam * r.T_cam_grasp[static_cast<size_t>(i)]);
    gs.push_back(std::move(g));
  }
  h["kept"] = gs.size();
  h["grasps"] = std::move(gs);
  h["timing_ms"] = {{"crop", r.times.crop},       {"backbone", r.times.backbone},
                    {"encoder", r.times.encoder}, {"sampling", r.times.sampling},
                    {"icp", r.times.icp},         {"ranking", r.times.ranking},
                    {"total", r.times.total()}};
  return h;
}

namespace {

// The frame with every hand's box, contacts and best grasps, at the frame's own scale.
render::Image draw_full_frame(const render::Image& rgb, const render::Intrinsics& K,
                              const std::vector<HandResult>& hands, const labels::Gripper& g,
                              int max_grasps) {
  render::Image img = rgb;
  for (const auto& r : hands) {
    const auto& b = r.detection.box;
    const std::array<uint8_t, 3> yellow = {250, 210, 40};
    render::draw_line(img, b[0], b[1], b[2], b[1], yellow, 2);
    render::draw_line(img, b[2], b[1], b[2], b[3], yellow, 2);
    render::draw_line(img, b[2], b[3], b[0], b[3], yellow, 2);
    render::draw_line(img, b[0], b[3], b[0], b[1], yellow, 2);
    for (Eigen::Index i = 0; i < r.vertices_cam.rows(); ++i) {
      if (r.contact[static_cast<size_t>(i)] < 0.5 || r.vertices_cam(i, 2) <= 0) continue;
      const Eigen::Vector2d p = K.project(r.vertices_cam.row(i).transpose());
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx)
          img.set(static_cast<int>(p.x()) + dx, static_cast<int>(p.y()) + dy, {230, 30, 30});
    }
    const int n = std::min<int>(max_grasps, static_cast<int>(r.ranking.order.size()));
    for (int k = n - 1; k >= 0; --k) {  // best drawn last, on top
      const auto i = static_cast<size_t>(r.ranking.order[static_cast<size_t>(k)]);
      if (r.T_cam_grasp[i](2, 3) <= 0) continue;
      render::draw_gripper(img, r.T_cam_grasp[i], r.ranking.scores[i].width, g, K.K(), 0,
                           render::palette(k));
    }
  }
  return img;
}

// One hand's inset: a square around its box (1.5x the box's longer side) magnified to `side`
// pixels, bilinear, with the contacts and the best `top` grasps drawn through the magnified
// camera (K' = S K, S scales about the square's corner) and numbered by rank from 1.
render::Image draw_inset(const render::Image& rgb, const render::Intrinsics& K, const HandResult& r,
                         const labels::Gripper& g, int side, int top) {
  const auto& b = r.detection.box;
  const double cx = 0.5 * (b[0] + b[2]), cy = 0.5 * (b[1] + b[3]);
  const double half = std::max(16.0, 0.75 * std::max(b[2] - b[0], b[3] - b[1]));
  const double x0 = cx - half, y0 = cy - half, s = side / (2 * half);
  render::Image img(side, side, {40, 42, 48});
  for (int y = 0; y < side; ++y)
    for (int x = 0; x < side; ++x) {
      const double u = x0 + (x + 0.5) / s - 0.5, v = y0 + (y + 0.5) / s - 0.5;
      const int iu = static_cast<int>(std::floor(u)), iv = static_cast<int>(std::floor(v));
      if (iu < 0 || iv < 0 || iu + 1 >= rgb.width || iv + 1 >= rgb.height) continue;
      const double fu = u - iu, fv = v - iv;
      std::array<uint8_t, 3> c{};
      for (int ch = 0; ch < 3; ++ch) {
        const auto at = [&](int uu, int vv) {
          return rgb.rgb[3 * (static_cast<size_t>(vv) * static_cast<size_t>(rgb.width) +
                              static_cast<size_t>(uu)) +
                         static_cast<size_t>(ch)];
        };
        const double top_row = (1 - fu) * at(iu, iv) + fu * at(iu + 1, iv);
        const double bottom_row = (1 - fu) * at(iu, iv + 1) + fu * at(iu + 1, iv + 1);
        c[static_cast<size_t>(ch)] =
            static_cast<uint8_t>(std::lround((1 - fv) * top_row + fv * bottom_row));
      }
      img.set(x, y, c);
    }
  Eigen::Matrix3d Kc = K.K();
  Kc.row(0) = s * (Kc.row(0) - x0 * Kc.row(2));
  Kc.row(1) = s * (Kc.row(1) - y0 * Kc.row(2));
  for (Eigen::Index i = 0; i < r.vertices_cam.rows(); ++i) {
    const Eigen::Vector3d x = r.vertices_cam.row(i).transpose();
    if (r.contact[static_cast<size_t>(i)] < 0.5 || x.z() <= 0) continue;
    const Eigen::Vector3d p = Kc * x;
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx)
        img.set(static_cast<int>(p.x() / p.z()) + dx, static_cast<int>(p.y() / p.z()) + dy,
                {230, 30, 30});
  }
  const int n = std::min<int>(top, static_cast<int>(r.ranking.order.size()));
  std::vector<render::TextLabel> labels;
  for (int k = n - 1; k >= 0; --k) {
    const auto i = static_cast<size_t>(r.ranking.order[static_cast<size_t>(k)]);
    const Eigen::Matrix4d& T = r.T_cam_grasp[i];
    if (T(2, 3) <= 0) continue;
    render::draw_gripper(img, T, r.ranking.scores[i].width, g, Kc, 0, render::palette(k));
    // The number beside the palm end of the approach line, where it does not cover the fingers.
    const Eigen::Vector3d palm =
        (T * Eigen::Vector4d(0, 0, g.finger_tip_depth - g.finger_length - 0.04, 1)).head<3>();
    if (palm.z() <= 1e-3) continue;
    const Eigen::Vector3d p = Kc * palm;
    labels.push_back({p.x() / p.z() + 3, p.y() / p.z() - 3, std::to_string(k + 1),
                      std::max(12.0, side / 28.0), render::palette(k)});
  }
  labels.push_back({8,
                    8 + std::max(12.0, side / 30.0),
                    "hand crop x" + format_number(std::round(s * 10) / 10) + ", best " +
                        std::to_string(n) + " grasps by rank",
                    std::max(12.0, side / 30.0),
                    {240, 240, 240}});
  render::draw_text(img, labels);
  return img;
}

}  // namespace

render::Image draw_overlay(const render::Image& rgb, const render::Intrinsics& K,
                           const std::vector<HandResult>& hands, const labels::Gripper& g,
                           int max_grasps) {
  const auto full = draw_full_frame(rgb, K, hands, g, max_grasps);
  if (hands.empty()) return full;
  // Beside the frame, one square inset per hand, stacked: the frame's height shared among them.
  const int side = std::max(64, rgb.height / static_cast<int>(hands.size()));
  render::Image out(rgb.width + side, std::max(rgb.height, side * static_cast<int>(hands.size())),
                    {30, 32, 38});
  for (int y = 0; y < full.height; ++y)
    std::copy_n(&full.rgb[3 * static_cast<size_t>(y) * static_cast<size_t>(full.width)],
                3 * static_cast<size_t>(full.width),
                &out.rgb[3 * static_cast<size_t>(y) * static_cast<size_t>(out.width)]);
  for (size_t k = 0; k < hands.size(); ++k) {
    const auto inset = draw_inset(rgb, K, hands[k], g, side, std::min(5, max_grasps));
    for (int y = 0; y < side; ++y)
      std::copy_n(&inset.rgb[3 * static_cast<size_t>(y) * static_cast<size_t>(side)],
                  3 * static_cast<size_t>(side),
                  &out.rgb[3 * ((static_cast<size_t>(y) + k * static_cast<size_t>(side)) *
                                    static_cast<size_t>(out.width) +
                                static_cast<size_t>(rgb.width))]);
  }
  return out;
}

namespace {

struct Ply {
  std::vector<Eigen::Vector3d> v;
  std::vector<std::array<uint8_t, 3>> c;
  std::vector<std::array<int64_t, 3>> f;
};

void add_box(Ply& ply, const Eigen::Matrix4d& T, const labels::Box& b, std::array<uint8_t, 3> col) {
  const auto base = static_cast<int64_t>(ply.v.size());
  for (int k = 0; k < 8; ++k) {
    const Eigen::Vector3d corner((k & 1 ? 0.5 : -0.5) * b.size.x(),
                                 (k & 2 ? 0.5 : -0.5) * b.size.y(),
                                 (k & 4 ? 0.5 : -0.5) * b.size.z());
    const Eigen::Vector3d x = b.pose * corner;
    ply.v.push_back((T * x.homogeneous()).head<3>());
    ply.c.push_back(col);
  }
  // Outward-facing triangles of the 6 faces (corner index bits: x = 1, y = 2, z = 4).
  constexpr int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                               {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& q : quads) {
    ply.f.push_back({base + q[0], base + q[1], base + q[2]});
    ply.f.push_back({base + q[0], base + q[2], base + q[3]});
  }
}

}  // namespace

void write_scene_ply(const std::string& path, const render::Image& rgb,
                     const render::DepthImage* depth, const render::Intrinsics& K,
                     const std::vector<HandResult>& hands, const labels::Gripper& g, int max_grasps,
                     int stride) {
  Ply ply;
  for (const auto& r : hands) {
    const auto base = static_cast<int64_t>(ply.v.size());
    for (Eigen::Index i = 0; i < r.vertices_cam.rows(); ++i) {
      ply.v.push_back(r.vertices_cam.row(i).transpose());
      ply.c.push_back(r.contact[static_cast<size_t>(i)] >= 0.5
                          ? std::array<uint8_t, 3>{230, 40, 40}
                          : std::array<uint8_t, 3>{225, 180, 150});
    }
    for (Eigen::Index i = 0; i < r.faces.rows(); ++i)
      ply.f.push_back({base + r.faces(i, 0), base + r.faces(i, 1), base + r.faces(i, 2)});
    const int n = std::min<int>(max_grasps, static_cast<int>(r.ranking.order.size()));
    for (int k = 0; k < n; ++k) {
      const auto i = static_cast<size_t>(r.ranking.order[static_cast<size_t>(k)]);
      for (const auto& b : g.boxes(r.ranking.scores[i].width))
        add_box(ply, r.T_cam_grasp[i], b, render::palette(k));
    }
  }
  if (depth)
    for (int v = 0; v < depth->height; v += stride)
      for (int u = 0; u < depth->width; u += stride) {
        const size_t p =
            static_cast<size_t>(v) * static_cast<size_t>(depth->width) + static_cast<size_t>(u);
        const float z = depth->metres[p];
        if (!(z > 0)) continue;
        ply.v.push_back(K.ray(u + 0.5, v + 0.5) * z);
        ply.c.push_back({rgb.rgb[3 * p], rgb.rgb[3 * p + 1], rgb.rgb[3 * p + 2]});
      }
  std::ostringstream o;
  o << "ply\nformat ascii 1.0\ncomment hograspflow infer scene: camera frame (OpenCV), metres\n"
    << "element vertex " << ply.v.size()
    << "\nproperty float x\nproperty float y\nproperty float z\n"
    << "property uchar red\nproperty uchar green\nproperty uchar blue\n"
    << "element face " << ply.f.size() << "\nproperty list uchar int vertex_indices\nend_header\n";
  o.precision(6);
  for (size_t i = 0; i < ply.v.size(); ++i)
    o << ply.v[i].x() << ' ' << ply.v[i].y() << ' ' << ply.v[i].z() << ' ' << int{ply.c[i][0]}
      << ' ' << int{ply.c[i][1]} << ' ' << int{ply.c[i][2]} << '\n';
  for (const auto& f : ply.f) o << "3 " << f[0] << ' ' << f[1] << ' ' << f[2] << '\n';
  fs::write_file_atomic(path, o.str());
}

}  // namespace hgf::deploy
