// The hand a reconstructor would report: a documented noise model applied to the true hand of a
// synthetic (or annotated) sample, so the benchmark conditions the networks on an *estimate*, as
// the paper's WiLoR input is (docs/dataset.md, "Estimated hands", has the calibration and the
// published figures it follows). Torch-free.
//
// Per level (none | wilor | 2x | 4x), all errors independent and zero-mean:
//   * finger joints: R_est = R_true · Exp(δ), δ ~ N(0, σ_j² I₃) per joint (MANO's 15 axis-angle
//     joints, flat-hand-relative), σ_j multiplied by `contact_factor` for the three joints of
//     every finger touching the object (contact is what occludes a finger in hand–object
//     images; monocular estimators' error grows there);
//   * global orientation: R_cam_wrist,est = Exp(δ_g) · R_cam_wrist, δ_g ~ N(0, σ_g² I₃);
//   * shape: β_est = β + N(0, σ_β² I₁₀);
//   * depth: the wrist moved along the camera ray through the hand centre c by ε |c|,
//     ε ~ N(0, σ_z²) (a monocular estimate keeps the 2D projection and misjudges the depth;
//     render/icp.hpp corrects exactly this). The estimated wrist origin is otherwise the true one.
// 2x doubles every σ of wilor; 4x quadruples them but the depth's, which stays 2x's (the contact
// factor stays in both): 4x is no
// reconstructor's error but the level where the hand-only taxonomy accuracy falls to about the
// paper's, a stress level for what the image adds.
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "core/rng.hpp"
#include "data/sample.hpp"

namespace hgf::data {

struct HandNoise {
  std::string level = "none";
  double joint_sigma = 0;     // rad per axis, joints of fingers away from the object
  double contact_factor = 1;  // σ multiplier for joints of fingers touching the object
  double orient_sigma = 0;    // rad per axis, global orientation
  double shape_sigma = 0;     // per β component (β is unit-variance in MANO's PCA)
  double depth_sigma = 0;     // relative depth error along the ray (fraction of |c|)
  bool enabled() const { return level != "none"; }
  nlohmann::json to_json() const;
};

// The levels, in increasing noise: none, wilor, 2x, 4x (the CLI's choices).
const std::vector<std::string>& hand_noise_levels();
// One of hand_noise_levels(); anything else is an error naming the allowed values.
HandNoise hand_noise(const std::string& level);

// The five fingers (index, middle, ring, little, thumb) as MANO joint ids 1..15 (proximal ->
// distal) and their first hand region (three per finger, hand/hand_model.hpp kNumRegions).
inline constexpr std::array<std::array<int, 3>, 5> kFingerJoints = {
    {{1, 2, 3}, {4, 5, 6}, {10, 11, 12}, {7, 8, 9}, {13, 14, 15}}};
inline constexpr std::array<int, 5> kFingerRegion0 = {3, 6, 9, 12, 0};

// The estimate of a true hand (pose, shape, T_cam_wrist) whose fingers touching the object are
// `finger_contact` (order of kFingerJoints); `centre_cam` is the hand's centre in the camera
// frame (the ray of the depth error). Draws from `rng` only when noise is enabled.
Sample::HandEstimate perturb_hand(const HandNoise& noise, const std::array<double, 45>& pose,
                                  const std::array<double, 10>& shape,
                                  const Eigen::Matrix4d& T_cam_wrist,
                                  const std::array<bool, 5>& finger_contact,
                                  const Eigen::Vector3d& centre_cam, Rng& rng);

// Which fingers touch: a finger touches when any vertex of one of its regions has a contact
// value above `threshold`.
std::array<bool, 5> fingers_in_contact(const std::vector<float>& contact,
                                       const std::vector<int>& regions, double threshold = 0.5);

// Procrustes-aligned mean per-point error (PA-MPJPE / PA-MPVPE, the reconstruction papers'
// metric): the estimate aligned to the truth by the similarity (scale, rotation, translation)
// of least squares (Umeyama 1991), then the mean Euclidean distance. Points [N, 3], metres.
double procrustes_error(const Eigen::MatrixX3d& truth, const Eigen::MatrixX3d& estimate);

}  // namespace hgf::data
