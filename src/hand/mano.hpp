// ManoModel: the real MANO layer (Romero et al. 2017), loaded from MANO_RIGHT.npz /
// MANO_LEFT.npz (convert the official pickle with tools/mano_pkl_to_npz.py) and, optionally,
// CPF's A-MANO region file (778 integers in 0..16, whitespace separated).
// Fields read: v_template (778,3), shapedirs (778,3,10), posedirs (778,3,135),
// J_regressor (16,778), weights (778,16), kintree_table (2,16), f (1538,3),
// hands_components (45,45), hands_mean (45,). Each is checked for presence, shape and finiteness.
//
// Conventions of the tools whose outputs we read (see also docs/hand.md):
//   WiLoR: rotation matrices, hand mean NOT added, metres, not wrist-centred.
//   HOGraspNet: 48-D axis-angle whose first 3 values are stored in the field `mano_trans`
//   (it is the global rotation despite its name), flat hand mean, millimetres, wrist-centred,
//   world = verts / mano_scale + mano_xyz_root.
#pragma once

#include <memory>
#include <string>

#include "hand/hand_model.hpp"

namespace hgf::hand {

enum class FingertipConvention {
  Smplx,      // vertices 744, 320, 443, 554, 671 (thumb..little)
  HOGraspNet  // vertices 745, 317, 444, 556, 673 (HOGraspNet's manopth copy)
};

class ManoModel : public HandModel {
 public:
  // regions_path may be empty: then data().regions is undefined and region users refuse.
  ManoModel(const std::string& npz_path, const std::string& regions_path = "",
            HandOptions opts = {}, FingertipConvention tips = FingertipConvention::Smplx);
  std::string name() const override { return "mano:" + path_; }

 private:
  std::string path_;
};

// The hand model a user names: "procedural" (the bundled ProceduralHand; `regions` must then be
// empty) or the path of a MANO .npz with an optional CPF region file. The one factory of the CLI,
// the labeller and the server, so they accept the same names.
std::unique_ptr<HandModel> make_hand_model(const std::string& spec, const std::string& regions = "",
                                           FingertipConvention tips = FingertipConvention::Smplx);

// Reads CPF's merged_vertex_assignment.txt: exactly 778 integers in [0, 17).
at::Tensor read_region_file(const std::string& path);

// --- Convention adapters -----------------------------------------------------------------

// WiLoR's MANO outputs: global_orient [B, 1, 3, 3], hand_pose [B, 15, 3, 3], betas [B, 10];
// cam_t [B, 3] (optional) is the camera-frame translation added to the vertices. Use with a
// model whose options have add_mean = false (WiLoR does not add the hand mean).
HandInput from_wilor(const at::Tensor& global_orient, const at::Tensor& hand_pose,
                     const at::Tensor& betas, const at::Tensor& cam_t = {});

// One HOGraspNet hand annotation (the per-frame JSON's Mesh[0] and hand{} fields).
struct HOGraspNetHand {
  at::Tensor mano_trans;     // [1, 3] global rotation, axis-angle (sic)
  at::Tensor mano_pose;      // [1, 45] axis-angle, flat hand mean
  at::Tensor mano_betas;     // [1, 10]
  double mano_scale = 1.0;   // world = verts / mano_scale + mano_xyz_root
  at::Tensor mano_xyz_root;  // [3], in `root_unit_m` units (1e-3: millimetres)
  double root_unit_m = 1e-3;
};

// Evaluates a HOGraspNet annotation with `model` (add_mean = false), returning world-frame
// vertices/joints/keypoints in metres and T_out_wrist = (R_global, root).
HandOutput hograspnet_forward(const HandModel& model, const HOGraspNetHand& h);
// The inverse direction, for tests and exporters: the annotation of a hand given as input.
HOGraspNetHand to_hograspnet(const HandModel& model, const HandInput& in, double mano_scale = 1.0);

}  // namespace hgf::hand
