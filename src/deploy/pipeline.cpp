#include "deploy/pipeline.hpp"

#include <Eigen/LU>
#include <algorithm>
#include <chrono>
#include <cmath>

#include "core/error.hpp"
#include "core/limits.hpp"
#include "geometry/se3.hpp"
#include "hand/layout.hpp"

namespace hgf::deploy {

torch::Tensor network_crop(const render::Image& rgb, const render::CropBox& crop, int S,
                           bool mirror) {
  const auto px = render::crop_rgb(rgb, crop, S);
  return model::normalize_rgb(px.data(), S, mirror).unsqueeze(0);
}

std::vector<Eigen::Vector3d> points_near(const render::DepthImage& depth,
                                         const render::Intrinsics& K, const Eigen::Vector3d& centre,
                                         double radius, int stride) {
  // The image rectangle the sphere projects into bounds the pixels visited.
  const double z_near = std::max(centre.z() - radius, 1e-3);
  const double ru = radius * K.fx / z_near, rv = radius * K.fy / z_near;
  const Eigen::Vector2d c = K.project(centre);
  std::vector<Eigen::Vector3d> pts;
  for (const auto& p : render::observed_points(
           depth, K, {c.x() - ru, c.y() - rv, c.x() + ru, c.y() + rv}, centre.z(), radius, stride))
    if ((p - centre).norm() <= radius) pts.push_back(p);
  return pts;
}

namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point& t) {
  const auto now = Clock::now();
  const double ms = std::chrono::duration<double, std::milli>(now - t).count();
  t = now;
  return ms;
}

}  // namespace

void check_rank_memory(int64_t grasps, const std::string& where) {
  const double M = static_cast<double>(grasps);
  limits::check_memory(8.0 * M * M, where,
                       "ranking the pair distances of " + std::to_string(grasps) + " grasps");
}

HandResult infer_hand(model::GraspModel& m, const hand::HandModel& hand, const render::Image& rgb,
                      const render::DepthImage* depth, const render::Intrinsics& K,
                      const HandDetection& d, const InferOptions& o) {
  // Before the networks run: the palm's vertices come from the hand model's regions (only
  // where a registration will read them: a MANO hand without regions still runs without depth).
  const auto palm =
      depth && o.icp && o.icp_rigid && o.icp_rigid_vertices != render::RigidVertices::Hand
          ? hand::palm_vertices(hand)
          : std::vector<bool>();
  check(rgb.width == K.width && rgb.height == K.height, "infer",
        "the RGB image is " + std::to_string(rgb.width) + "x" + std::to_string(rgb.height) +
            " but the intrinsics are for " + std::to_string(K.width) + "x" +
            std::to_string(K.height));
  if (depth)
    check(depth->width == K.width && depth->height == K.height, "infer",
          "the depth image is " + std::to_string(depth->width) + "x" +
              std::to_string(depth->height) + " but the intrinsics are for " +
              std::to_string(K.width) + "x" + std::to_string(K.height));
  check(m->config().perception.variant != model::Variant::ContactOracle, "infer",
        "a contact-oracle model needs ground-truth contacts and cannot be deployed");
  // Before sampling, not after (callers check it first, naming their option).
  check_rank_memory(o.sampler.grasps, "InferOptions: sampler.grasps");
  torch::NoGradGuard no_grad;
  m->eval();
  HandResult r;
  r.detection = d;
  auto clock = Clock::now();
  r.crop =
      render::wilor_crop(Eigen::Vector4d(d.box[0], d.box[1], d.box[2], d.box[3]), o.crop_rescale);
  // The network input: θ (axis-angle), β and the crop, all of a right hand.
  sampling::HandInputs in;
  const auto aa = d.pose_axis_angle();
  std::vector<float> hv(aa.begin(), aa.end());
  hv.insert(hv.end(), d.betas.begin(), d.betas.end());
  // Built on the host and moved once to the model's device (--device).
  in.hand = torch::tensor(hv).reshape({1, hand::kHandInputDim}).to(m->device());
  const bool uses_image = m->config().perception.uses_image();
  torch::Tensor image;
  if (uses_image) image = network_crop(rgb, r.crop, o.crop_size, !d.right).to(m->device());
  r.times.crop = ms_since(clock);
  if (uses_image) in.tokens = m->perception->backbone_tokens(image);
  r.times.backbone = ms_since(clock);
  const auto perception = m->perception->forward(in.hand, {}, {}, in.tokens);
  r.times.encoder = ms_since(clock);
  const auto gs = sampling::sample_grasps(m, perception, o.sampler);
  r.T_wrist_grasp = se3::to_pose_set(gs.T_wrist_grasp[0]);
  r.times.sampling = ms_since(clock);
  const auto probs = torch::sigmoid(gs.perception.contact_logits[0]).contiguous();
  r.contact.assign(probs.data_ptr<float>(), probs.data_ptr<float>() + probs.numel());
  const auto cls = torch::softmax(gs.perception.class_logits[0], 0).contiguous();
  r.class_probs.assign(cls.data_ptr<float>(), cls.data_ptr<float>() + cls.numel());
  // Wrist pose (in the mirrored camera for a left hand) and the hand mesh in the real camera.
  const Eigen::Matrix4d T_net = wrist_pose(d, hand);
  r.T_cam_wrist_input = d.right ? T_net : mirror(T_net);
  {
    const auto opts = at::TensorOptions().dtype(at::kDouble);
    hand::HandInput hi;
    hi.pose = at::tensor(std::vector<double>(aa.begin(), aa.end()), opts).reshape({1, 45});
    hi.shape =
        at::tensor(std::vector<double>(d.betas.begin(), d.betas.end()), opts).reshape({1, 10});
    const auto out = hand.forward(hi);  // vertices in the model frame (no global transform)
    const auto V = out.vertices[0].contiguous();
    const auto T0 = out.T_out_wrist[0].contiguous();
    const Eigen::Matrix4d T_model_wrist =
        Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(T0.data_ptr<double>());
    // Vertices in the camera: T_cam_wrist · T_model_wrist⁻¹ · v_model (x mirrored for a left
    // hand, which mirroring T_model_wrist accounts for).
    const Eigen::Matrix4d T_cam_model =
        r.T_cam_wrist_input * (d.right ? T_model_wrist : mirror(T_model_wrist)).inverse();
    r.vertices_cam.resize(V.size(0), 3);
    const double* vp = V.data_ptr<double>();
    for (Eigen::Index i = 0; i < r.vertices_cam.rows(); ++i) {
      Eigen::Vector4d x(vp[3 * i], vp[3 * i + 1], vp[3 * i + 2], 1.0);
      if (!d.right) x.x() = -x.x();
      r.vertices_cam.row(i) = (T_cam_model * x).head<3>().transpose();
    }
    const auto Ft = hand.data().faces.contiguous();
    r.faces.resize(Ft.size(0), 3);
    const auto* fp = Ft.data_ptr<int64_t>();
    for (Eigen::Index i = 0; i < r.faces.rows(); ++i) {
      r.faces(i, 0) = static_cast<int>(fp[3 * i]);
      // Mirroring reverses the winding; keep the normals pointing out.
      r.faces(i, 1) = static_cast<int>(fp[3 * i + (d.right ? 1 : 2)]);
      r.faces(i, 2) = static_cast<int>(fp[3 * i + (d.right ? 2 : 1)]);
    }
  }
  // Z-only ICP: the hand model's camera-facing vertices against the depth inside the box; then,
  // asked for, the rigid refinement from there. T_fix maps the reconstruction into the camera
  // where the depth puts it (a translation along the ray, then the rigid motion).
  Eigen::Matrix4d T_fix = Eigen::Matrix4d::Identity();
  if (!depth) {
    r.icp_status = "skipped: no depth";
  } else if (!o.icp) {
    r.icp_status = "skipped: disabled";
  } else {
    const Eigen::Vector3d centre = r.vertices_cam.colwise().mean().transpose();
    const auto obs = render::observed_points(*depth, K, d.box, centre.z(), o.icp_options.max_shift);
    const auto reg = render::register_hand(r.vertices_cam, r.faces, obs, o.icp_options,
                                           o.icp_rigid ? &o.rigid_options : nullptr,
                                           o.icp_rigid_vertices, palm.empty() ? nullptr : &palm);
    r.icp = reg.icp;
    r.rigid = reg.rigid;
    r.palm = reg.palm;
    T_fix = reg.T;
    r.icp_status = r.icp.applied ? "applied" : "refused: " + r.icp.reason;
    if (o.icp_rigid)
      r.rigid_status = !reg.rigid_ran    ? "skipped: the Z-only ICP was not applied"
                       : r.rigid.applied ? "applied"
                                         : "refused: " + r.rigid.reason;
    if (reg.palm_ran) r.palm_status = r.palm.applied ? "applied" : "refused: " + r.palm.reason;
  }
  if (o.icp_rigid && r.rigid_status.empty())
    r.rigid_status = depth ? "skipped: the ICP is disabled" : "skipped: no depth";
  if (o.icp_rigid && o.icp_rigid_vertices == render::RigidVertices::HandThenPalm &&
      r.palm_status.empty())
    r.palm_status = "skipped: the hand's registration did not run";
  r.rigid.solver = r.palm.solver = o.rigid_options.solver;  // the one asked for, also unrun
  r.T_cam_wrist = T_fix * r.T_cam_wrist_input;
  const Eigen::Matrix3d R_fix = T_fix.topLeftCorner<3, 3>();
  const Eigen::Vector3d t_fix = T_fix.topRightCorner<3, 1>();
  for (Eigen::Index i = 0; i < r.vertices_cam.rows(); ++i)
    r.vertices_cam.row(i) = (R_fix * r.vertices_cam.row(i).transpose() + t_fix).transpose();
  for (const auto& P : r.T_wrist_grasp)
    r.T_cam_grasp.push_back(T_fix * grasp_in_camera(d, T_net, P));
  r.times.icp = ms_since(clock);
  // Ranking: contact vertices and the depth around the hand.
  std::vector<Eigen::Vector3d> contacts;
  for (Eigen::Index i = 0; i < r.vertices_cam.rows(); ++i)
    if (r.contact[static_cast<size_t>(i)] >= o.rank.contact_threshold)
      contacts.push_back(r.vertices_cam.row(i).transpose());
  std::vector<Eigen::Vector3d> scene;
  if (depth) {
    scene = points_near(*depth, K, r.vertices_cam.colwise().mean().transpose(), o.scene_radius,
                        o.scene_stride);
    std::vector<Eigen::Vector3d> hand_vertices;
    for (Eigen::Index i = 0; i < r.vertices_cam.rows(); ++i)
      hand_vertices.push_back(r.vertices_cam.row(i).transpose());
    r.scene_points = static_cast<int64_t>(scene.size());
    scene = eval::drop_hand_points(scene, hand_vertices, o.rank.hand_clearance);
    r.hand_points = r.scene_points - static_cast<int64_t>(scene.size());
  }
  r.ranking =
      eval::rank_grasps(r.T_cam_grasp, contacts, scene, depth != nullptr, o.gripper, o.rank);
  r.times.ranking = ms_since(clock);
  return r;
}

}  // namespace hgf::deploy
