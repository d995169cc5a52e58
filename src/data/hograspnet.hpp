// data/: datasets. This header reads HOGraspNet (Cho et al., ECCV 2024) annotations: the
// per-frame JSON (UTF-8 with BOM), sequence folder names, object scales, the fixed 640x480 crop
// box of the cropped release and the official split setups s0-s4 with their validation sets.
// Torch-free; hand parameters go through hand::hograspnet_forward.
#pragma once

#include <Eigen/Core>

#include <array>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "data/sample.hpp"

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
  std::vector<Eigen::Vector2d> joints_2d;     // annotations[0].data, 21 keypoints (pixels)
  std::vector<Eigen::Vector2d> projected_2d;  // hand.projected_2D_pose_per_cam, 21 (pixels)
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

// A number in a HOGraspNet folder name (subject, object, grasp, trial): decimal digits, at most
// 9 of them; anything else is an error naming the folder and the field (std::stoi would throw
// a bare "stoi" or wrap).
int parse_name_number(const std::string& digits, const std::string& folder,
                      const std::string& field);

// "[date]_S[subject]_obj_[obj]_grasp_[grasp]" (the sequence folder name).
struct SequenceId {
  std::string date;
  int subject = 0, object = 0, grasp = 0;
};
SequenceId parse_sequence_name(const std::string& name);
// Whether a folder name has the sequence pattern ([date]_S[subject]_obj_[obj]_grasp_[grasp]);
// parse_sequence_name may still refuse its numbers.
bool is_sequence_name(const std::string& name);

// Object mesh scale of the official table: 1 except ids 5, 11, 13, 16.
double object_scale(int object_id);

// The cropped release (source_augmented/…/{rgb_crop,rgb_aug,depth_crop}): a fixed 640x480 box
// centred on the mean of the min and max of hand.projected_2D_pose_per_cam, clamped into the
// full image: x0 = max(0, cx - 320), then W - 640 if the box would overflow (same for y with 480).
// The official loader slices with int(x0), so the offset is the truncated integer. The
// annotation's intrinsics are for the full image: a crop's principal point is (cx - x0, cy - y0).
inline constexpr int kCropWidth = 640, kCropHeight = 480;
struct HOGraspNetCrop {
  int x0 = 0, y0 = 0;  // top-left corner in full-image pixels
  int width = kCropWidth, height = kCropHeight;
};
// Errors (naming `where`) when there are no keypoints or the image is smaller than the box.
HOGraspNetCrop hograspnet_crop(const std::vector<Eigen::Vector2d>& keypoints, int image_width,
                               int image_height, const std::string& where);

// The official split setups (scripts/HOG_dataloader.py), mined like the official loader from
// the sequence names found under labeling_data/ (their subjects and (object, grasp) pairs):
//   s0 unseen trial:    test = trial 0, train = the other trials; no val (the official loader
//                       defines none that is disjoint from its train split).
//   s1 unseen subjects: the sorted subject list; train = the first 73, test = the rest,
//                       val = the first 10.
//   s2 unseen camera:   test = sub3, val = mas, train = the other cameras.
//   s3 unseen objects:  test = objects 10, 02, 12, 20, 04, 06, 11; s4 unseen grasps: test =
//                       grasps 23, 25, 29, 16; for both, val = the first fifth (rounded down)
//                       of the train (object, grasp) pairs in order of first appearance in the
//                       sorted sequence list.
// The official val sets are subsets of its train sets; a sample carries one tag here, so val
// is taken OUT of train (a held-out set, as a validation set must be): e.g. s1 trains on
// subjects 11..73 of the sorted list.
class OfficialSplit {
 public:
  OfficialSplit(int setup, const std::vector<std::string>& sequence_names);
  SplitTag operator()(const SequenceId& seq, int trial, const std::string& camera) const;
  int setup() const { return setup_; }
  // For the manifest: val/test subjects (s1) or (object, grasp) pairs (s3, s4), in order.
  const std::vector<int>& val_subjects() const { return val_subjects_; }
  const std::vector<int>& test_subjects() const { return test_subjects_; }
  const std::vector<std::pair<int, int>>& val_pairs() const { return val_pairs_; }

 private:
  int setup_;
  std::vector<int> val_subjects_, test_subjects_;
  std::set<int> val_subject_set_, test_subject_set_;
  std::vector<std::pair<int, int>> val_pairs_;
};

}  // namespace hgf::data
