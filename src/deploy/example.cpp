#include "deploy/example.hpp"

#include <Eigen/Geometry>
#include <filesystem>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "deploy/frames.hpp"
#include "geometry/pose_io.hpp"
#include "geometry/so3_eigen.hpp"
#include "hand/procedural.hpp"
#include "render/image_io.hpp"

namespace hgf::deploy {

namespace {

nlohmann::json matrix3(const Eigen::Matrix3d& R) {
  nlohmann::json m = nlohmann::json::array();
  for (int r = 0; r < 3; ++r) m.push_back({R(r, 0), R(r, 1), R(r, 2)});
  return m;
}

}  // namespace

void write_example(const std::string& dir, const data::Sample& s, const data::FullFrame& f,
                   double depth_error, bool left) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  check(!ec, dir, "cannot create the output folder: " + ec.message());
  const int W = f.cam.width, H = f.cam.height;
  // Mirroring the image maps pixel u to W - u and camera x to -x (M = diag(-1, 1, 1)).
  render::Intrinsics K = f.cam;
  if (left) K.cx = W - K.cx;
  const Eigen::Matrix4d Mx = Eigen::Vector4d(-1, 1, 1, 1).asDiagonal();
  const Eigen::Matrix4d T_cam_wrist = s.T_cam_wrist;  // of the unmirrored (right-hand) scene
  render::Image rgb(W, H);
  render::DepthImage depth;
  depth.width = W;
  depth.height = H;
  depth.metres.resize(static_cast<size_t>(W) * static_cast<size_t>(H));
  double x0 = W, y0 = H, x1 = 0, y1 = 0;
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u) {
      const size_t src = static_cast<size_t>(v) * W + static_cast<size_t>(left ? W - 1 - u : u);
      const size_t dst = static_cast<size_t>(v) * W + static_cast<size_t>(u);
      for (int c = 0; c < 3; ++c)
        rgb.rgb[3 * dst + static_cast<size_t>(c)] = f.rgb[3 * src + static_cast<size_t>(c)];
      depth.metres[dst] = f.depth[src];
      if (f.mask[src] == 1) {
        x0 = std::min<double>(x0, u), y0 = std::min<double>(y0, v);
        x1 = std::max<double>(x1, u + 1), y1 = std::max<double>(y1, v + 1);
      }
    }
  check(x1 > x0 && y1 > y0, dir, "the hand is not visible in the frame");
  render::write_png(dir + "/rgb.png", rgb);
  render::write_depth_png16(dir + "/depth.png", depth);
  fs::write_file_atomic(dir + "/intrinsics.json", nlohmann::json({{"fx", K.fx},
                                                                  {"fy", K.fy},
                                                                  {"cx", K.cx},
                                                                  {"cy", K.cy},
                                                                  {"width", K.width},
                                                                  {"height", K.height}})
                                                          .dump(1) +
                                                      "\n");
  // WiLoR's outputs: the sample's estimated hand (data/hand_noise.hpp; the true hand in a dataset
  // without hand noise), T_cam_wrist = (R, J_0(β) + cam_t) in the right-hand scene.
  const hand::ProceduralHand hand;
  const auto& est = s.estimate;
  HandDetection d;
  d.global_orient = est.T_cam_wrist.topLeftCorner<3, 3>();
  for (size_t k = 0; k < 15; ++k) {
    const Eigen::Vector3d w(est.hand_pose[3 * k], est.hand_pose[3 * k + 1],
                            est.hand_pose[3 * k + 2]);
    d.hand_pose[k] = so3::exp(w);
  }
  d.betas = est.hand_shape;
  const Eigen::Vector3d j0 = wrist_pose(d, hand).topRightCorner<3, 1>();  // cam_t = 0
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  const size_t nv = s.hand_vertices.size() / 3;
  for (size_t v = 0; v < nv; ++v)
    centre += (T_cam_wrist * Eigen::Vector4d(s.hand_vertices[3 * v], s.hand_vertices[3 * v + 1],
                                             s.hand_vertices[3 * v + 2], 1.0))
                  .head<3>() /
              static_cast<double>(nv);
  // WiLoR's depth error keeps the projection: a shift along the ray through the hand centre.
  Eigen::Vector3d cam_t =
      est.T_cam_wrist.topRightCorner<3, 1>() - j0 + depth_error * centre.normalized();
  if (left) cam_t.x() = -cam_t.x();
  nlohmann::json pose = nlohmann::json::array();
  for (const auto& R : d.hand_pose) pose.push_back(matrix3(R));
  const nlohmann::json hands = {{"image_size", {W, H}},
                                {"focal_length", 5000.0 / 256.0 * std::max(W, H)},
                                {"hands",
                                 {{{"is_right", !left},
                                   {"box", {x0, y0, x1, y1}},
                                   {"score", 1.0},
                                   {"global_orient", {matrix3(d.global_orient)}},
                                   {"hand_pose", pose},
                                   {"betas", est.hand_shape},
                                   {"cam_t", {cam_t.x(), cam_t.y(), cam_t.z()}}}}}};
  fs::write_file_atomic(dir + "/hands.json", hands.dump(1) + "\n");
  // A camera 0.7 m above the base origin, looking straight down (camera x = -y_base, y = -x_base).
  Eigen::Matrix4d T_base_cam = Eigen::Matrix4d::Identity();
  T_base_cam.topLeftCorner<3, 3>() << 0, -1, 0, -1, 0, 0, 0, 0, -1;
  T_base_cam.topRightCorner<3, 1>() << 0.45, 0.0, 0.70;
  fs::write_file_atomic(dir + "/extrinsics.json",
                        nlohmann::json({{"T_base_cam", pose_to_json(T_base_cam)}}).dump(1) + "\n");
  // Ground truth in the frame as written (mirrored for a left hand: T -> M T M).
  auto cam_of = [&](const Eigen::Matrix4d& T) { return left ? Eigen::Matrix4d(Mx * T * Mx) : T; };
  nlohmann::json gt = {{"schema", "hograspflow.example_truth/1"},
                       {"class_id", s.class_id},
                       {"is_right", !left},
                       {"depth_error", depth_error},
                       {"T_cam_wrist", pose_to_json(cam_of(T_cam_wrist))},
                       {"grasps", nlohmann::json::array()}};
  for (size_t g = 0; g < s.T_wrist_grasp.size(); ++g)
    gt["grasps"].push_back({{"T_cam_grasp", pose_to_json(cam_of(T_cam_wrist * s.T_wrist_grasp[g]))},
                            {"width", s.grasp_width[g]}});
  fs::write_file_atomic(dir + "/ground_truth.json", gt.dump(1) + "\n");
}

}  // namespace hgf::deploy
