// data/: datasets. This header reads HOGraspNet (Cho et al., ECCV 2024) annotations: the
// per-frame JSON (UTF-8 with BOM), sequence folder names, object scales and the official
// split setups s0-s4. Torch-free; hand parameters go through hand::hograspnet_forward.
#pragma once

#include <Eigen/Core>

#include <array>
#include <string>
#include <vector>

namespace hgf::data {

struct HOGraspNetFrame {
  std::string source;  // file (or label) the frame was read from, for error messages
  int actor_id = 0;
  int image_width = 0, image_height = 0, frame_num = 0;
  std::string image_file;
  int object_id = 0;  // 1..30
  std::string object_name;
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();                              // intrinsics
  Eigen::Matrix<double, 3, 4> extrinsic = Eigen::Matrix<double, 3, 4>::Zero();  // world -> camera
  double calibration_error = 0;
  int class_id = 0;  // GRASP taxonomy id, 1..33
  std::string class_name;
  std::vector<Eigen::Vector2d> joints_2d;  // annotations[0].data, 21 keypoints (pixels)
  std::string object_file;
  Eigen::Matrix4d object_mat = Eigen::Matrix4d::Identity();
  std::string mano_side;               // "right" or "left"
  std::array<double, 3> mano_trans{};  // the GLOBAL ROTATION, axis-angle (sic)
  std::array<double, 45> mano_pose{};  // axis-angle, flat hand mean
  std::array<double, 10> mano_betas{};
  double mano_scale = 1;
  std::array<double, 3> mano_xyz_root{};   // millimetres
  std::vector<Eigen::Vector3d> joints_3d;  // hand.3D_pose_per_cam, 21 x 3
  std::vector<double> contact;             // 778 values in [0, 1]
};

// Parses one per-frame JSON text (a leading UTF-8 BOM is accepted). Every field is required and
// checked (type, length, range); errors read "<where>: field '<path>': <what>".
HOGraspNetFrame parse_hograspnet_frame(const std::string& text, const std::string& where);
HOGraspNetFrame read_hograspnet_frame(const std::string& path);

// "[date]_S[subject]_obj_[obj]_grasp_[grasp]" (the sequence folder name).
struct SequenceId {
  std::string date;
  int subject = 0, object = 0, grasp = 0;
};
SequenceId parse_sequence_name(const std::string& name);

// Object mesh scale of the official table: 1 except ids 5, 11, 13, 16.
double object_scale(int object_id);

// Official split setups: s0 unseen trial (trial 0 = test), s1 unseen subjects (first 73
// train), s2 unseen camera (sub3 = test), s3 unseen objects, s4 unseen grasps.
enum class Split { Train, Test };
Split official_split(int setup, const SequenceId& seq, int trial, const std::string& camera);

}  // namespace hgf::data
