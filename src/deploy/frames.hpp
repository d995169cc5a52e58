// Frames of deployment. The network works with RIGHT hands in their wrist frame W; a detection's
// wrist pose in the camera C follows from WiLoR's outputs with MANO's convention
// (hand/hand_model.hpp): T_cam_wrist = (R_global, J_0(β) + cam_t).
//
// Left hands: WiLoR runs its network on the mirrored crop and reports right-hand MANO
// parameters; the left hand in the camera is M · MANO_right(θ, β, R) + cam_t with the reflection
// M = diag(-1, 1, 1) (its demo flips the vertices' x). We therefore work in the mirrored camera
// C' = M C, where the hand is a right hand at T_c'_wrist = (R, J_0(β) + M cam_t), generate grasps
// there with the mirrored crop, and map each grasp back with T ↦ M T M (a proper rigid transform;
// the parallel-jaw gripper is symmetric under x ↦ -x of its own frame, so it is the same grasp).
#pragma once

#include <Eigen/Core>

#include "deploy/inputs.hpp"
#include "hand/hand_model.hpp"

namespace hgf::deploy {

// M T M with M = diag(-1, 1, 1): its own inverse.
Eigen::Matrix4d mirror(const Eigen::Matrix4d& T);

// The wrist pose of the detection's hand for the right-hand model: T_cam_wrist for right hands,
// T_c'_wrist (mirrored camera) for left hands; `hand` gives J_0(β).
Eigen::Matrix4d wrist_pose(const HandDetection& d, const hand::HandModel& hand);

// Grasps generated in the wrist frame -> camera frame of the real (unmirrored) image.
Eigen::Matrix4d grasp_in_camera(const HandDetection& d, const Eigen::Matrix4d& T_cam_wrist,
                                const Eigen::Matrix4d& T_wrist_grasp);

}  // namespace hgf::deploy
