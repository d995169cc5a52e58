// sim/: simulated grasp execution (MuJoCo 2.2). A scene is built in memory from our own
// descriptions (gripper JSON, analytic primitive or triangle mesh) as MJCF text through MuJoCo's
// virtual file system; a trial runs the protocol of sim/options.hpp and reports one outcome.
//
// Frames: the world frame of a trial is the object frame O at the start (metres, right-handed,
// gravity along −z of O). A grasp is T_obj_grasp: the gripper frame G of labels/gripper.hpp
// (TCP origin, z approach, x closing) in O. MuJoCo stays out of this header.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "labels/gripper.hpp"
#include "labels/mesh.hpp"
#include "labels/primitive.hpp"
#include "sim/options.hpp"

namespace hgf {
class Progress;
}

namespace hgf::sim {

// The simulated object. Box, cylinder, sphere and capsule primitives become exact MuJoCo
// geoms; a torus and every triangle mesh are collided by their CONVEX HULL (MuJoCo's rule), so
// a far-from-convex object behaves as its hull: `convexity` says how far (below).
struct SimObject {
  std::string name;
  std::optional<labels::Primitive> primitive;  // set: an analytic solid
  labels::TriMesh mesh;                        // always set: the surface, object frame, metres

  static SimObject from_primitive(const labels::Primitive& p);
  static SimObject from_mesh(labels::TriMesh mesh, const std::string& name);
  // True when MuJoCo collides the convex hull rather than the exact shape.
  bool uses_convex_hull() const;
  // Geometry checks before anything reaches MuJoCo: finite vertices, indices in range, an extent
  // in [1 mm, 2 m], not flat. Errors name `where`.
  void validate(const std::string& where) const;
};

// A closed, outward-oriented surface (positive enclosed volume): only then is `convexity` defined.
bool is_closed(const labels::TriMesh& mesh);
// Fraction of chords between random surface points whose midpoint lies inside the solid: 1 for
// a convex object, lower the more its convex hull adds (a torus ~0.5). Deterministic. Needs a
// closed mesh (inside tests by ray parity).
double convexity(const labels::TriMesh& mesh, int chords = 2000);

// `Unstable`: MuJoCo had to reset a state that blew up, so the trial says nothing about the
// grasp; it counts as a trial that did not succeed (conservative) and is reported on its own.
enum class Outcome { Success, Collision, Missed, Slipped, Ejected, Unstable };
const char* outcome_name(Outcome o);
inline constexpr int kNumOutcomes = 6;

// One recorded moment of a trial (for the filmstrip): poses in the world frame (= O at t = 0).
struct TrialFrame {
  std::string phase;  // "start", "closed", "lifted", ...
  double time = 0;
  Eigen::Isometry3d T_world_grasp = Eigen::Isometry3d::Identity();  // the gripper frame G
  Eigen::Isometry3d T_world_obj = Eigen::Isometry3d::Identity();
  double opening = 0;  // m between the pads
};

struct TrialResult {
  Outcome outcome = Outcome::Collision;
  double time = 0;                 // s: when the outcome was decided (0 for a collision)
  double final_offset = 0;         // m: object displacement in G from the end of closing to the end
  double width = 0;                // m between the pads when the fingers stalled
  double penetration = 0;          // m: deepest initial interpenetration (0 if none)
  std::vector<TrialFrame> frames;  // only when recording
};

class Simulator {
 public:
  Simulator(const labels::Gripper& gripper, const SimObject& object, const SimOptions& options);
  ~Simulator();
  Simulator(const Simulator&) = delete;
  Simulator& operator=(const Simulator&) = delete;

  // One trial; `trial` indexes its random stream (Rng::of(options.seed, stream::kSimTrial,
  // trial)). Thread-safe (own MuJoCo data).
  TrialResult run(const Eigen::Isometry3d& T_obj_grasp, uint64_t trial = 0,
                  bool record = false) const;
  // Every grasp, trial i = grasp i, on `threads` threads (0 = the hardware's thread count);
  // `progress` (thread-safe) advances once per trial when given.
  std::vector<TrialResult> run_all(const std::vector<Eigen::Isometry3d>& T_obj_grasp,
                                   int threads = 0, Progress* progress = nullptr) const;

  const std::string& mjcf() const;  // the generated scene, for inspection
  double object_mass() const;       // kg, as MuJoCo computed it
  const SimOptions& options() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Checks that T is a rigid transform (orthonormal rotation with det +1 within 1e-6, finite);
// errors name `where`.
void check_rigid(const Eigen::Matrix4d& T, const std::string& where);

}  // namespace hgf::sim
