// One training/evaluation sample, whatever its source (the synthetic benchmark or HOGraspNet), in
// the project's frames: a RIGHT hand (left hands are mirrored on the way in, `mirrored` says so),
// grasps in the hand's wrist frame, the camera in OpenCV convention. Torch-free.
#pragma once

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace hgf::data {

enum class SplitTag : uint8_t { Train = 0, Val = 1, Test = 2 };
const char* split_name(SplitTag s);
SplitTag parse_split(const std::string& name);  // "train" | "val" | "test"

// What identifies an object across datasets: its family (synth) or object id (HOGraspNet) and
// its analytic solid (Sample::object_shape: synth draws every instance's dimensions; kind −1
// for a scanned mesh, whose id is then the identity). Two datasets hold the same object when
// both are equal. Synth catalogues of one seed do share objects: the first family's first
// instances come from the same random stream whatever --instances says, so a test split of one
// catalogue size can hold training objects of another (data/objects.hpp counts them).
struct ObjectId {
  // shape[0] of an object read from a shard before version 2, which stored no shape: shape[1]
  // is then its instance id, which tells objects apart within that dataset only.
  static constexpr double kNoShape = -2;
  int family = 0;
  std::array<double, 4> shape{-1, 0, 0, 0};
  auto operator<=>(const ObjectId&) const = default;
};

struct Sample {
  int64_t index = 0;  // position in the generating run (synth) or frame counter
  SplitTag split = SplitTag::Train;
  int class_id = 0;         // GRASP taxonomy id 1..33 (data/taxonomy.hpp)
  int object_family = 0;    // synth: family index; HOGraspNet: object id 1..30
  int object_instance = 0;  // unique per object instance within the dataset (the split key)
  bool mirrored = false;    // the source hand was a left hand
  // The object as an analytic solid, for simulating grasps on it (sim/): kind (the value of
  // labels::Primitive::Kind: 0 box, 1 cylinder, 2 sphere, 3 capsule, 4 torus) and dims (metres,
  // as labels::Primitive). kind −1: not an analytic solid (e.g. a scanned HOGraspNet mesh).
  std::array<double, 4> object_shape{-1, 0, 0, 0};
  ObjectId object_id() const { return {object_family, object_shape}; }

  std::array<double, 45> hand_pose{};   // axis-angle, flat hand mean (add_mean = false)
  std::array<double, 10> hand_shape{};  // β
  Eigen::Matrix4d T_cam_wrist = Eigen::Matrix4d::Identity();  // wrist -> camera
  Eigen::Matrix4d T_wrist_obj = Eigen::Matrix4d::Identity();  // object -> wrist
  std::vector<float> hand_vertices;                           // [778 * 3], wrist frame, metres
  std::vector<float> contact;                                 // [778] in [0, 1]
  std::array<float, 2> penetration{};  // deepest hand-object interpenetration (m), fraction inside

  // The hand a reconstructor would report for this one (data/hand_noise.hpp): what the networks
  // read (training, eval, example frames). The true hand above stays the frame of the labels, the
  // vertices and the contacts. Equal to the true hand in a dataset without hand noise (and in
  // shards before version 3).
  struct HandEstimate {
    std::array<double, 45> hand_pose{};
    std::array<double, 10> hand_shape{};
    Eigen::Matrix4d T_cam_wrist = Eigen::Matrix4d::Identity();
  };
  HandEstimate estimate;

  // Grasps: T_wrist_grasp maps the gripper frame G (docs/gripper.md) into the wrist frame.
  std::vector<Eigen::Matrix4d> T_wrist_grasp;
  std::vector<double> grasp_width;                    // metres between the jaw contacts
  std::vector<std::array<int32_t, 2>> grasp_regions;  // hand region matched by each jaw

  // Image crop (square, crop_size^2 pixels) and the full image it was cut from.
  // The camera image the network crop was cut from: the full frame, or for HOGraspNet's cropped
  // release its 640x480 crop (same camera, principal point shifted by the crop corner).
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();  // intrinsics of that image
  std::array<int32_t, 2> image_size{};              // that image's (width, height)
  std::array<double, 3> crop_box{};                 // x0, y0, side in that image's pixels
  std::vector<uint8_t> rgb;                         // [S, S, 3]
  std::vector<float> depth;   // [S, S] metres along the optical axis, 0 = none
  std::vector<uint8_t> mask;  // [S, S] 0 background, 1 hand, 2 object

  int64_t num_grasps() const { return static_cast<int64_t>(T_wrist_grasp.size()); }
  // Shapes and ranges; throws naming `where` and the field.
  void validate(const std::string& where, int crop_size) const;
};

}  // namespace hgf::data
