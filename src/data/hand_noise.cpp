#include "data/hand_noise.hpp"

#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <iterator>

#include "core/error.hpp"
#include "geometry/so3_eigen.hpp"

namespace hgf::data {

namespace {
constexpr double kDeg = 3.14159265358979323846 / 180.0;

Eigen::Vector3d normal3(Rng& rng, double sigma) {
  // Three draws in a fixed order (x, y, z): the estimate is reproducible for a seed.
  const double x = rng.normal(), y = rng.normal(), z = rng.normal();
  return sigma * Eigen::Vector3d(x, y, z);
}
}  // namespace

nlohmann::json HandNoise::to_json() const {
  return {{"level", level},
          {"joint_sigma", joint_sigma},
          {"contact_factor", contact_factor},
          {"orient_sigma", orient_sigma},
          {"shape_sigma", shape_sigma},
          {"depth_sigma", depth_sigma}};
}

const std::vector<std::string>& hand_noise_levels() {
  static const std::vector<std::string> k = {"none", "wilor", "2x", "4x"};
  return k;
}

HandNoise hand_noise(const std::string& level) {
  HandNoise n;
  n.level = level;
  if (level == "none") return n;
  // Calibrated against published errors of WiLoR-class reconstructors on hand-object images;
  // docs/dataset.md ("Estimated hands") derives each number and states what the procedural hand
  // measures under it (PA-MPJPE / PA-MPVPE in synth's summary.md).
  n.joint_sigma = 6.0 * kDeg;
  n.contact_factor = 1.6;
  n.orient_sigma = 10.0 * kDeg;
  n.shape_sigma = 0.5;
  n.depth_sigma = 0.15;
  // The stress levels scale those errors (not the contact factor: the occlusion's share stays
  // WiLoR's), one row per level. 4x is not a reconstructor's error: it is where the hand-only
  // taxonomy accuracy falls to about the paper's 69 %, to measure what the image adds once the
  // hand no longer names the grasp type (docs/dataset.md, "Estimated hands"). Its depth error
  // stays 2x's: four times (60 %) would put the estimated hand behind the camera for 5 % of the
  // samples (ε < −1), and the depth does not enter the wrist-frame metrics that level is for.
  struct Scale {
    const char* level;
    double pose, depth;  // multiplies the joint, orientation and shape σ; the depth σ
  };
  static constexpr Scale kScales[] = {{"wilor", 1, 1}, {"2x", 2, 2}, {"4x", 4, 2}};
  const auto* sc = std::find_if(std::begin(kScales), std::end(kScales),
                                [&](const Scale& x) { return level == x.level; });
  // Every level of hand_noise_levels() has its row (the HandNoise tests call each).
  check(sc != std::end(kScales), "--hand-noise",
        "unknown level '" + level + "' (none, wilor, 2x or 4x)");
  n.joint_sigma *= sc->pose;
  n.orient_sigma *= sc->pose;
  n.shape_sigma *= sc->pose;
  n.depth_sigma *= sc->depth;
  return n;
}

std::array<bool, 5> fingers_in_contact(const std::vector<float>& contact,
                                       const std::vector<int>& regions, double threshold) {
  check(contact.size() == regions.size(), "fingers_in_contact",
        "contact and region lists differ in length");
  std::array<bool, 5> touch{};
  for (size_t v = 0; v < contact.size(); ++v) {
    if (!(contact[v] > threshold)) continue;
    for (size_t f = 0; f < 5; ++f)
      if (regions[v] >= kFingerRegion0[f] && regions[v] < kFingerRegion0[f] + 3) touch[f] = true;
  }
  return touch;
}

Sample::HandEstimate perturb_hand(const HandNoise& noise, const std::array<double, 45>& pose,
                                  const std::array<double, 10>& shape,
                                  const Eigen::Matrix4d& T_cam_wrist,
                                  const std::array<bool, 5>& finger_contact,
                                  const Eigen::Vector3d& centre_cam, Rng& rng) {
  Sample::HandEstimate e{pose, shape, T_cam_wrist};
  if (!noise.enabled()) return e;
  // Joint order 1..15 fixed, so the draws do not depend on which fingers touch.
  std::array<double, 16> sigma{};
  for (size_t f = 0; f < 5; ++f)
    for (int j : kFingerJoints[f])
      sigma[static_cast<size_t>(j)] =
          noise.joint_sigma * (finger_contact[f] ? noise.contact_factor : 1.0);
  for (size_t j = 1; j <= 15; ++j) {
    const size_t o = 3 * (j - 1);
    const Eigen::Vector3d w(pose[o], pose[o + 1], pose[o + 2]);
    const Eigen::Vector3d we = so3::log(so3::exp(w) * so3::exp(normal3(rng, sigma[j])));
    for (size_t a = 0; a < 3; ++a) e.hand_pose[o + a] = we[static_cast<Eigen::Index>(a)];
  }
  for (auto& b : e.hand_shape) b += noise.shape_sigma * rng.normal();
  const Eigen::Matrix3d dR = so3::exp(normal3(rng, noise.orient_sigma));
  e.T_cam_wrist.topLeftCorner<3, 3>() = dR * T_cam_wrist.topLeftCorner<3, 3>();
  const double eps = noise.depth_sigma * rng.normal();
  e.T_cam_wrist.topRightCorner<3, 1>() += eps * centre_cam;  // ε |c| along c / |c|
  return e;
}

double procrustes_error(const Eigen::MatrixX3d& truth, const Eigen::MatrixX3d& estimate) {
  check(truth.rows() == estimate.rows() && truth.rows() >= 3, "procrustes_error",
        "need two point sets of the same size (>= 3 points)");
  const Eigen::Matrix3Xd X = estimate.transpose(), Y = truth.transpose();
  const Eigen::Matrix4d T = Eigen::umeyama(X, Y, true);  // similarity estimate -> truth
  const Eigen::Matrix3Xd A = (T.topLeftCorner<3, 3>() * X).colwise() + T.topRightCorner<3, 1>();
  return (A - Y).colwise().norm().mean();
}

}  // namespace hgf::data
