// Ranking and filtering of generated grasps (camera frame, metres), torch-free.
//
// Each grasp G = T_cam_grasp (gripper frame: labels/gripper.hpp) gets
//   * density: a leave-one-out Gaussian kernel density of G among the generated set, with the
//     EMD's pose distance |p_a - p_b| + |Log(R_aᵀ R_b)| made symmetric under the gripper's half
//     turn about its approach axis (a finger swap is the same grasp); bandwidth h = median
//     distance to the k-th nearest neighbour, k = round(√M); scaled so the densest grasp has 1.
//     High density is where the taxonomy-conditioned model puts its mass (a mode), not an
//     outlier sample.
//   * contact: agreement with the predicted contact map (which the taxonomy head shapes): the
//     labels keep grasps whose two jaws touch the object near two hand contacts, so with d+ and
//     d- the distances from the contact vertices on either side of the jaw line (x > 0, x < 0 in
//     G) to the closing segment, contact = exp(-(d+² + d-²) / (2σ²)); 0 when a side has none.
//   * width, from the depth points between (or under) the fingers: 2 max |x| + 2 margin; wider
//     than max_opening marks the grasp too wide; with no such points the gripper opens fully
//     (width_source says which).
//   * collision: depth points inside the gripper's finger and palm boxes opened to that width
//     (or fully, collision_at_max_opening), each grown by box_inflation; more than
//     `max_collision_points` marks the grasp as colliding.
//   * contact collision (contact_obstacles): the predicted contact vertices inside the same
//     boxes (opened fully without depth), since the object touches the hand there — inferred
//     where the camera sees the hand, not the object (and where the hand clearance removes the
//     depth points); more than `max_collision_points` marks the grasp contact_colliding, which
//     demotes it behind the clear ones instead of dropping it: an inference, not an observation.
//   score = density^p · contact, p = density_power (no depth: the same, widths at max_opening,
//   and no depth check).
// Kept: non-colliding grasps whose object fits the opening, best score first with the contact-
// colliding ones after the others, at most top_k.
// RankOptions' defaults are the library's; a model folder's ranking.json (chosen by
// sweep-ranking, eval/rank_sweep.hpp) is what infer, serve and eval rank that model with.
#pragma once

#include <Eigen/Core>
#include <nlohmann/json_fwd.hpp>

#include <string>
#include <vector>

#include "labels/gripper.hpp"

namespace hgf::eval {

struct RankOptions {
  double contact_sigma = 0.015;    // m
  double contact_threshold = 0.5;  // contact probability that makes a vertex a contact
  int max_collision_points = 3;    // depth noise tolerated inside the gripper boxes
  bool collision_check = true;     // the depth check and the contact obstacles
  bool keep_infeasible = false;    // keep colliding / too-wide grasps (flagged) in the output
  int top_k = 0;                   // 0: keep all
  // Depth points within this distance (m) of a vertex of the reconstructed hand are the
  // demonstrating hand's and are removed before widths and collisions (drop_hand_points): the
  // hand is gone when the robot grasps, as in the simulator. 0 keeps them as obstacles (a hand
  // that stays, e.g. a handover).
  double hand_clearance = 0.01;
  // score = density^density_power · contact: 0 ranks by the contact agreement alone; a larger
  // power weighs the density more (the score stays a product: a grasp with no contact on one
  // side scores 0 whatever its density).
  double density_power = 1.0;
  // The collision boxes opened fully (max_opening) instead of at the planned width: how a
  // gripper that opens before its approach moves, and how the simulator's trial starts.
  bool collision_at_max_opening = false;
  // The predicted contact vertices (contact_threshold) stand for the object in a second
  // collision check, with and without depth (the boxes then opened fully: no width); a grasp
  // that hits them is ranked after the clear ones, not dropped. An RGB frame's only evidence of
  // where the object is.
  bool contact_obstacles = false;
  // Every collision box grown by this much (m) on each side: room for depth noise and for the
  // object surface the camera does not see.
  double box_inflation = 0.0;
  // Throws (naming `where` and the field) on a value rank_grasps cannot use.
  void validate(const std::string& where) const;
  nlohmann::json to_json() const;
  // The inverse of to_json (a model folder's ranking.json, written by sweep-ranking): every
  // field optional (absent: the default), an unknown one refused, then validated; errors name
  // `where` and the field.
  static RankOptions from_json(const nlohmann::json& j, const std::string& where);
};

struct GraspScore {
  double density = 0, contact = 0, score = 0;
  double width = 0;           // m, within [0, max_opening]
  std::string width_source;   // "depth", "max_opening: no depth", "max_opening: no points ..."
  int collision_points = -1;  // depth points in the boxes; -1: not checked
  int contact_points = -1;    // contact vertices in the boxes (contact_obstacles); -1: not checked
  bool colliding = false, too_wide = false;
  bool contact_colliding = false;  // demoted behind the clear grasps, not dropped
};

struct Ranking {
  std::vector<GraspScore> scores;  // one per input grasp, input order
  std::vector<int> order;          // kept grasp indices, best first
};

// grasps: T_cam_grasp; contact_vertices: hand vertices (camera frame) with predicted contact;
// observed: depth points near the hand (camera frame), empty without depth.
Ranking rank_grasps(const std::vector<Eigen::Matrix4d>& grasps,
                    const std::vector<Eigen::Vector3d>& contact_vertices,
                    const std::vector<Eigen::Vector3d>& observed, bool have_depth,
                    const labels::Gripper& gripper, const RankOptions& o = {});

// The kept grasps of `scores` best first (what rank_grasps' `order` is): feasible ones (neither
// colliding nor too wide; all with keep_infeasible, feasible first), those clear of the contacts
// before the contact-colliding ones, each by descending score, ties in input order, at most
// top_k.
std::vector<int> ranked_order(const std::vector<GraspScore>& scores, const RankOptions& o);

// The density term of every grasp (in [0, 1], input order): what rank_grasps computes first, for
// a caller that ranks one set under many options (the ranking sweep) and passes it back in.
std::vector<double> grasp_density(const std::vector<Eigen::Matrix4d>& grasps);
Ranking rank_grasps(const std::vector<Eigen::Matrix4d>& grasps, const std::vector<double>& density,
                    const std::vector<Eigen::Vector3d>& contact_vertices,
                    const std::vector<Eigen::Vector3d>& observed, bool have_depth,
                    const labels::Gripper& gripper, const RankOptions& o);

// The depth points farther than `clearance` (m) from every hand vertex: the points of the
// demonstrating hand are removed before widths and collisions, since the hand is gone when the
// robot grasps (as in the simulator). clearance <= 0 keeps every point. Any frame, one for both.
std::vector<Eigen::Vector3d> drop_hand_points(const std::vector<Eigen::Vector3d>& points,
                                              const std::vector<Eigen::Vector3d>& hand_vertices,
                                              double clearance);

// The symmetric pose distance used by the density (metres + radians).
double grasp_distance(const Eigen::Matrix4d& a, const Eigen::Matrix4d& b);

}  // namespace hgf::eval
