#include "hand/mano.hpp"

#include <ATen/ATen.h>

#include <fstream>
#include <sstream>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/limits.hpp"
#include "core/message.hpp"
#include "core/npy.hpp"
#include "hand/mano_fields.hpp"
#include "hand/procedural.hpp"

namespace hgf::hand {

namespace {

at::Tensor tensor(const npy::Array& a) {
  return at::tensor(a.data, at::TensorOptions().dtype(at::kDouble)).view(a.shape);
}

LbsData load(const std::string& path, const std::string& regions_path, FingertipConvention tips) {
  const auto m = read_mano_npz(path);  // every field checked (hand/mano_fields.hpp)
  const auto& z = m.arrays;
  LbsData d;
  d.v_template = tensor(z.at("v_template"));
  d.shapedirs = tensor(z.at("shapedirs"));
  d.posedirs = tensor(z.at("posedirs"));
  d.J_regressor = tensor(z.at("J_regressor"));
  d.weights = tensor(z.at("weights"));
  d.faces = tensor(z.at("f")).to(at::kLong);
  d.hands_components = tensor(z.at("hands_components"));
  d.hands_mean = tensor(z.at("hands_mean"));
  d.parents = m.parents;
  if (!regions_path.empty()) d.regions = read_region_file(regions_path);
  d.fingertips = tips == FingertipConvention::Smplx
                     ? std::array<int64_t, 5>{744, 320, 443, 554, 671}
                     : std::array<int64_t, 5>{745, 317, 444, 556, 673};
  return d;
}

}  // namespace

at::Tensor read_region_file(const std::string& path) {
  std::istringstream f(fs::read_input_file(path, "the region file", limits::kMaxJsonBytes));
  std::vector<int64_t> v;
  std::string tok;
  while (f >> tok) {
    size_t used = 0;
    long long x = 0;
    try {
      x = std::stoll(tok, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    check(used == tok.size(), path,
          "entry " + std::to_string(v.size()) + " is not an integer: " + quoted_input(tok));
    check(x >= 0 && x < kNumRegions, path,
          "entry " + std::to_string(v.size()) + " = " + tok + " is outside [0, 17)");
    v.push_back(x);
  }
  check(static_cast<int64_t>(v.size()) == kNumVerts, path,
        "expected 778 region ids, found " + std::to_string(v.size()));
  return at::tensor(v, at::TensorOptions().dtype(at::kLong));
}

ManoModel::ManoModel(const std::string& npz_path, const std::string& regions_path, HandOptions opts,
                     FingertipConvention tips)
    : HandModel(load(npz_path, regions_path, tips), opts), path_(npz_path) {}

HandInput from_wilor(const at::Tensor& global_orient, const at::Tensor& hand_pose,
                     const at::Tensor& betas, const at::Tensor& cam_t) {
  check(global_orient.dim() == 4 && global_orient.size(1) == 1 && global_orient.size(2) == 3 &&
            global_orient.size(3) == 3,
        "WiLoR 'global_orient'", "expected [B, 1, 3, 3], got " + c10::str(global_orient.sizes()));
  const int64_t B = global_orient.size(0);
  check(hand_pose.dim() == 4 && hand_pose.size(0) == B && hand_pose.size(1) == 15 &&
            hand_pose.size(2) == 3 && hand_pose.size(3) == 3,
        "WiLoR 'hand_pose'", "expected [B, 15, 3, 3], got " + c10::str(hand_pose.sizes()));
  check(betas.dim() == 2 && betas.size(0) == B && betas.size(1) == kShapeDim, "WiLoR 'betas'",
        "expected [B, 10], got " + c10::str(betas.sizes()));
  HandInput in{hand_pose, betas, global_orient.squeeze(1), {}};
  if (cam_t.defined()) {
    check(cam_t.dim() == 2 && cam_t.size(0) == B && cam_t.size(1) == 3, "WiLoR 'cam_t'",
          "expected [B, 3], got " + c10::str(cam_t.sizes()));
    in.transl = cam_t;
  }
  return in;
}

HandOutput hograspnet_forward(const HandModel& model, const HOGraspNetHand& h) {
  check(h.mano_trans.defined() && h.mano_trans.numel() == 3, "HOGraspNet 'mano_trans'",
        "expected 1x3 (the global axis-angle rotation)");
  check(h.mano_pose.defined() && h.mano_pose.numel() == 45, "HOGraspNet 'mano_pose'",
        "expected 1x45");
  check(h.mano_betas.defined() && h.mano_betas.numel() == 10, "HOGraspNet 'mano_betas'",
        "expected 1x10");
  check(h.mano_xyz_root.defined() && h.mano_xyz_root.numel() == 3, "HOGraspNet 'mano_xyz_root'",
        "expected 3 values");
  check(std::isfinite(h.mano_scale) && h.mano_scale > 0, "HOGraspNet 'mano_scale'",
        "expected a positive finite value, got " + std::to_string(h.mano_scale));
  const auto dt = at::kDouble;
  HandInput in{h.mano_pose.to(dt).reshape({1, 45}),
               h.mano_betas.to(dt).reshape({1, 10}),
               h.mano_trans.to(dt).reshape({1, 3}),
               {}};
  auto out = model.forward(in);
  // Wrist-centred, scaled, then placed at the root: world = (v - J0) / s + root.
  const auto J0 = out.joints.select(1, 0).unsqueeze(1);
  const auto root = (h.mano_xyz_root.to(dt).reshape({1, 1, 3}) * h.root_unit_m);
  out.vertices = (out.vertices - J0) / h.mano_scale + root;
  out.joints = (out.joints - J0) / h.mano_scale + root;
  out.keypoints = (out.keypoints - J0) / h.mano_scale + root;
  out.T_out_wrist = out.T_out_wrist.clone();
  out.T_out_wrist.narrow(1, 0, 3).select(2, 3).copy_(root.reshape({1, 3}));
  return out;
}

HOGraspNetHand to_hograspnet(const HandModel& model, const HandInput& in, double mano_scale) {
  check(in.pose.dim() == 2 && in.pose.size(0) == 1 && in.pose.size(1) == 45, "to_hograspnet",
        "expects a single hand with a 45-D axis-angle pose");
  const auto out = model.forward(in);
  HOGraspNetHand h;
  h.mano_trans = in.global_orient.defined() ? in.global_orient.reshape({1, 3})
                                            : at::zeros({1, 3}, in.pose.options());
  h.mano_pose = in.pose;
  h.mano_betas = in.shape;
  h.mano_scale = mano_scale;
  h.mano_xyz_root = out.joints.select(1, 0).reshape({3}) / h.root_unit_m;
  return h;
}

std::unique_ptr<HandModel> make_hand_model(const std::string& spec, const std::string& regions,
                                           FingertipConvention tips) {
  if (spec == "procedural") {
    check(regions.empty(), regions,
          "a region file is for a MANO hand model; the procedural hand has its own regions");
    return std::make_unique<ProceduralHand>();
  }
  return std::make_unique<ManoModel>(spec, regions, HandOptions{}, tips);
}

}  // namespace hgf::hand
