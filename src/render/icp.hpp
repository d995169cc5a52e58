// The paper's depth correction of the reconstructed hand (its "Deployment" section), in render/
// beside the cameras and depth images it reads, so that both deploy/ (infer) and eval/ (the
// estimated-wrist evaluation, docs/evaluation.md) run the same registration.
//
// Z-only ICP: WiLoR's monocular hand translation is biased mostly in depth, so the paper corrects
// it with an ICP restricted to one degree of freedom, a shift s along the ray d from the camera
// origin to the hand centre: T_cam_wrist ← Translate(s d) · T_cam_wrist. Here:
//   1. a robust start: s₀ = median(d·q) − median(d·m) over the observed points q and the model
//      points m (1-D alignment of the two depth distributions along the ray);
//   2. trimmed point-to-point ICP: nearest observed point (nanoflann k-d tree) for every shifted
//      model point, keep the `trim` fraction with the smallest residuals, and solve the 1-DoF
//      least squares in closed form, s = mean over inliers of d·(q_i − m_i) (point-to-plane:
//      s = Σ (n_i·d)(n_i·(q_i − m_i)) / Σ (n_i·d)² with the model normals n_i);
//      stop when |Δs| < tol;
//   3. a consensus check: where the object hides part of the hand, step 2 can settle
//      centimetres too near, pulled by object points in front of the hidden vertices (the paper
//      names ICP registration errors among its real-world failures). The shift near s₀ that the
//      most model points agree with (within a few mm of a depth point) is found on a grid; if
//      step 2's answer has under 80 % of its votes, step 2 runs again from it and its answer is
//      kept when it has more votes;
//   4. report shift, RMS residual, inliers, convergence and the consensus votes.
// It refuses (applied = false, with the reason) when fewer than `min_points` (at least one)
// observed or model points support it, or when the shift would exceed `max_shift`. Camera
// frame, metres.
#pragma once

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "render/camera.hpp"
#include "render/image_io.hpp"

namespace hgf::render {

// The observed depth points of one registration (camera frame, metres) with their k-d tree
// (nanoflann), built once: the Z-only ICP and both rigid registrations after it query the same
// points, so register_hand builds the tree once instead of once per stage. Read only after
// construction, so queries may run on several threads.
class DepthPoints {
 public:
  explicit DepthPoints(std::vector<Eigen::Vector3d> points);
  // Copies share the tree; declared so that a move copies too and never leaves an empty one.
  DepthPoints(const DepthPoints&) = default;
  DepthPoints& operator=(const DepthPoints&) = default;
  const std::vector<Eigen::Vector3d>& points() const;
  size_t size() const { return points().size(); }
  // The nearest point to x: its index into points() and its squared distance (m²). Not empty.
  uint32_t nearest(const Eigen::Vector3d& x, double& d2) const;

 private:
  struct Impl;
  std::shared_ptr<const Impl> impl_;
};

struct ZIcpOptions {
  int max_iterations = 30;
  double trim = 0.7;       // fraction of correspondences kept (smallest residuals)
  double tol = 1e-5;       // m, convergence on |Δs|
  double max_shift = 0.5;  // m, larger corrections are refused
  int min_points = 30;     // observed and model points needed
  bool point_to_plane = false;
  // The consensus check (step 3): shifts within ±consensus_range (m) of s₀ on a consensus_step
  // grid, each voted on by up to consensus_points model points (a vote: a depth point within
  // consensus_distance). 0: off.
  double consensus_range = 0.1, consensus_step = 0.004, consensus_distance = 0.004;
  int consensus_points = 128;  // model points that vote (evenly spread)
};

struct ZIcpReport {
  bool applied = false;
  std::string reason;                        // why not applied (empty when applied)
  Eigen::Vector3d ray{0, 0, 1};              // unit direction the shift is along (camera frame)
  double shift = 0;                          // m along `ray` (positive: away from the camera)
  double residual_before = 0, residual = 0;  // RMS of the trimmed residuals (m), start / end
  int64_t observed = 0, model = 0, inliers = 0;
  int64_t consensus_votes = -1;      // voters within consensus_distance at the answer (-1: off)
  bool consensus_restarted = false;  // the least squares from s₀ failed the consensus check
  int iterations = 0;
  bool converged = false;
};

// observed: back-projected depth points of the hand (camera frame); model: the hand model's
// camera-facing vertices (camera frame) with their outward normals (empty unless
// point_to_plane); ray: from the camera origin to the hand centre (normalised inside).
// threads: the consensus search's shifts are voted on by up to this many threads (0: the
// hardware's); the answer is the same on any number.
ZIcpReport z_only_icp(const DepthPoints& observed, const std::vector<Eigen::Vector3d>& model,
                      const std::vector<Eigen::Vector3d>& model_normals, const Eigen::Vector3d& ray,
                      const ZIcpOptions& o = {}, int threads = 1);
ZIcpReport z_only_icp(const std::vector<Eigen::Vector3d>& observed,
                      const std::vector<Eigen::Vector3d>& model,
                      const std::vector<Eigen::Vector3d>& model_normals, const Eigen::Vector3d& ray,
                      const ZIcpOptions& o = {});

// Rigid refinement after the Z-only ICP (not in the paper, which corrects depth only): WiLoR's
// wrist *rotation* is also wrong by ~16° on average (docs/dataset.md), and a rotation about the
// wrist moves a grasp 10 cm away by ~3 cm, more than the ICP's depth correction leaves. The
// camera-facing hand vertices (already shifted by the Z-only ICP) are registered to the depth in
// all six degrees of freedom: nearest depth point per vertex (nanoflann), the best rigid motion
// of the weighted pairs in closed form (weighted Kabsch / Umeyama without scale: SVD of the
// weighted cross-covariance), composed, until it moves less than the tolerances. The weights are
// the solver's (RigidSolver). It is kept only when it makes more of the hand's vertices agree
// with the depth (votes, as the Z-only ICP's consensus check counts them: within
// consensus_distance of a depth point), and stays within max_rotation / max_translation (at the
// hand's centroid); otherwise refused with the reason and T the identity. Camera frame.
//
// Welsch (the default): weight exp(−d²/2ν²) per pair, d its distance — iteratively reweighted
// least squares of the Welsch (Leclerc) robust loss ν²(1 − exp(−d²/2ν²)), a smooth count of the
// vertices within ~ν of the depth, i.e. of the votes the result is judged by — annealed: one
// stage per width in welsch_widths, widest first (a wide kernel sees the whole hand and has a
// wide basin; the narrow ones stop the object's surface and the estimate's misplaced fingers
// pulling, as in Zhang, Yao & Deng, "Fast and Robust Iterative Closest Point", TPAMI 2021).
// Trimmed: weight 1 for the `trim` fraction of pairs with the smallest residuals, 0 for the
// rest (the first solver; with the restarts it leaves 53 of the 301 validation samples more than
// 8° off where Welsch leaves 35, and simulated RGB-D success@10 through the estimated wrist is
// 88.1 against 90.4 %: docs/evaluation.md, "The Welsch kernel").
enum class RigidSolver { Welsch, Trimmed };
const char* rigid_solver_name(RigidSolver s);  // "welsch" | "trimmed"
// "welsch" or "trimmed"; anything else an error naming `where` and the allowed values.
RigidSolver parse_rigid_solver(const std::string& name, const std::string& where);

struct RigidIcpOptions {
  RigidSolver solver = RigidSolver::Welsch;
  // Welsch: the kernel's widths ν (m), one stage each, and the iterations of each stage. The
  // schedule 20 mm → 1 mm, 15 iterations: chosen on the validation split's wrist error (median,
  // and samples more than 8° off) among schedules ending at 4, 3, 2 and 1 mm, starting at 10, 16,
  // 20 and 40 mm, with 10, 15 and 30 iterations; 30 iterations were better by 0.15° in the
  // median for a third more time, and not taken (docs/evaluation.md, "The Welsch kernel").
  std::vector<double> welsch_widths = {0.020, 0.010, 0.005, 0.003, 0.002, 0.001};
  int welsch_iterations = 15;
  // Trimmed: the iterations of its one stage and the fraction of correspondences kept. Both
  // solvers report the trimmed RMS residual.
  int max_iterations = 50;
  double trim = 0.7;                  // fraction of correspondences kept (smallest residuals)
  double tol_rotation = 1e-5;         // rad, convergence on the step's rotation
  double tol_translation = 1e-5;      // m, and on its translation
  double max_rotation = 0.7;          // rad (40°): larger corrections are refused
  double max_translation = 0.05;      // m, of the hand's centroid
  int min_points = 30;                // observed and model points needed
  double consensus_distance = 0.004;  // m: a vertex agrees with the depth within it
  // Restarts (rad, 0: none): also register from the turns of the model by ±restart_angle about
  // restart_axes axes through its centroid (six turns about the camera's by default), and keep
  // the run with the most votes within the limits (ICP stops in the nearest minimum). 25°: chosen
  // with the trimmed solver on the validation split over 0 and 15° by simulated RGB-D success@10
  // through the estimated wrist (84.0, 87.6, 88.1 %; docs/evaluation.md, "Restarts").
  double restart_angle = 25 * 3.14159265358979323846 / 180;
  // The restarts' axes (restart_axes(): 3 the camera's x, y, z; 7 also the four diagonals of the
  // cube; 13 also the six diagonals of its faces), each turned both ways: 6, 14 or 26 more runs.
  // 3: on validation 7 axes left 31 samples beyond 8° (3 axes: 35) and moved RGB-D success@10
  // by +0.15 ± 0.49 (90.4 → 90.6 %) for twice the registrations (docs/evaluation.md).
  int restart_axes = 3;
  // RigidVertices::HandThenPalm's second registration, of the palm from where the hand's left
  // it: the Welsch widths of its stages (m; the trimmed solver runs its one stage), from one
  // start. 5 → 1 mm: the hand's registration leaves the palm a few mm off, and a wider kernel
  // reaches the object's surface and the fingers again. Chosen on the validation split's wrist
  // error, by its tail (samples beyond 8° and 15°), among 20, 10, 5 and 3 → 1 mm and 5 → 0.5 mm
  // (10 → 1 mm has the lower median, 1.03 against 1.10°; docs/evaluation.md, "The palm after
  // the hand").
  std::vector<double> palm_widths = {0.005, 0.003, 0.002, 0.001};
  // The registrations from the starts (the given pose and the restarts) run on this many
  // threads (0: the machine's hardware threads; never more than the starts). The answer does
  // not depend on it: every run is kept and the best chosen in the starts' order. infer and
  // eval pass the process's thread count (HGF_THREADS or the hardware's), serve each worker's
  // --threads.
  int threads = 0;
};

// The unit axes the restarts turn about, in the order of RigidIcpReport::start (start 2k + 1 is
// +restart_angle about axis k, 2k + 2 its −); n is 3, 7 or 13 (else an error).
std::vector<Eigen::Vector3d> restart_axes(int n);

struct RigidIcpReport {
  bool applied = false;
  std::string reason;                               // why not applied (empty when applied)
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();  // x ↦ T x: model (camera) → registered
  // Of the motion found, also when it was refused (T is then the identity): its rotation
  // angle (rad) and how far it moves the model's centroid (m).
  double rotation = 0, translation = 0;
  double residual_before = 0, residual = 0;  // RMS of the trimmed residuals (m)
  int64_t votes_before = 0, votes = 0;       // model points within consensus_distance
  int iterations = 0;                        // Kabsch steps taken, over every stage
  bool converged = false;                    // the last stage ended below the tolerances
  int64_t model = 0;                         // model points registered
  bool subset = false;                       // they were `use`'s subset (else every model point)
  int start = 0;  // the run kept: 0 from the given pose, 2k+1 / 2k+2 the turns ± about axis k
  RigidSolver solver = RigidSolver::Welsch;  // the options' solver
};

// Which camera-facing vertices the rigid refinement registers (`icp_rigid_vertices` in infer,
// serve, eval and eval-wrist): every one (Hand); the palm's (Palm, hand::palm_vertices; every
// one when fewer than min_points of the palm face the camera); or every one and then the palm's
// from where that left them (HandThenPalm, the default; no palm stage when fewer than
// min_points of the palm face the camera). The whole hand has the wide basin (its
// fingers and its outline pin the rotation down), the palm the precise answer (it moves rigidly
// with the wrist, where the estimate's fingers are wrong by their own joint errors): on the
// validation split the median wrist rotation after the registration is 2.0° with the hand,
// 0.8° with the palm alone but with 33 samples beyond 6° (the hand: 53, hand-then-palm: 19),
// and hand-then-palm leaves 13 beyond 8° where the hand leaves 35 (docs/evaluation.md, "The
// palm after the hand").
enum class RigidVertices { Hand, Palm, HandThenPalm };
const char* rigid_vertices_name(RigidVertices v);  // "hand" | "palm" | "hand-then-palm"
// "hand", "palm" or "hand-then-palm"; anything else an error naming `where` and the allowed
// values.
RigidVertices parse_rigid_vertices(const std::string& name, const std::string& where);

// `use` (optional, one flag per model point): register only the flagged points when at least
// min_points of them are given, else all of them (RigidIcpReport::subset says which). Callers
// flag the palm (hand::palm_vertices): it moves rigidly with the wrist, where the estimate's
// finger joints are wrong by their own errors.
RigidIcpReport rigid_icp(const DepthPoints& observed, const std::vector<Eigen::Vector3d>& model,
                         const RigidIcpOptions& o = {}, const std::vector<bool>* use = nullptr);
RigidIcpReport rigid_icp(const std::vector<Eigen::Vector3d>& observed,
                         const std::vector<Eigen::Vector3d>& model, const RigidIcpOptions& o = {},
                         const std::vector<bool>* use = nullptr);

// The whole registration of a hand to depth, as infer and the estimated-wrist evaluation run
// it: the camera-facing vertices of V (camera frame, faces F) against the `observed` depth
// points, the Z-only ICP along the ray to V's centroid, then, when `rigid` is given and the
// Z-only ICP was applied, the rigid refinement of the shifted vertices as `vertices` says
// (`palm`: one flag per row of V, hand::palm_vertices; needed unless vertices is Hand):
//   Hand: every camera-facing vertex (rigid_icp without `use`);
//   Palm: the flagged ones (rigid_icp's `use`);
//   HandThenPalm: every one, then the flagged ones moved by that result, once more with
//     rigid_icp's `use`, from one start with the kernel widths rigid->palm_widths (the trimmed
//     solver: its one stage) — `palm`; it runs, and is judged by the palm's votes, also where
//     the hand's was refused; refused when fewer than min_points of the palm's vertices face
//     the camera. The limits (max_rotation, max_translation) bound each registration, not
//     their product.
// The Z-only ICP's consensus search runs on rigid->threads (the caller's share, as the
// restarts), on one thread without `rigid`.
// T maps V's camera frame to where the depth puts it: T = palm.T · rigid.T · Translate(s d)
// (each the identity where refused or not run).
struct HandRegistration {
  ZIcpReport icp;
  RigidIcpReport rigid;
  bool rigid_ran = false;  // the refinement was asked for and the Z-only ICP applied
  RigidIcpReport palm;     // HandThenPalm's second registration
  bool palm_ran = false;   // it was asked for (HandThenPalm) and rigid_ran (applied or refused)
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
};
HandRegistration register_hand(const Eigen::MatrixX3d& V, const Eigen::MatrixX3i& F,
                               const std::vector<Eigen::Vector3d>& observed, const ZIcpOptions& icp,
                               const RigidIcpOptions* rigid = nullptr,
                               RigidVertices vertices = RigidVertices::Hand,
                               const std::vector<bool>* palm = nullptr);

// Vertices whose outward normal faces the camera at the origin (n · v < 0), with the normals:
// the part of the hand a depth camera can see (self-occlusion ignored). V [N, 3] camera frame,
// F [M, 3] counter-clockwise faces.
// `indices` (optional): each point's row of V.
void camera_facing(const Eigen::MatrixX3d& V, const Eigen::MatrixX3i& F,
                   std::vector<Eigen::Vector3d>& points, std::vector<Eigen::Vector3d>& normals,
                   std::vector<Eigen::Index>* indices = nullptr);

// Depth pixels inside the box (x0, y0, x1, y1 in pixels of `depth`), back-projected (camera
// frame), keeping those within `window` metres of `ref_depth` along the optical axis (drops
// background and far clutter): the points the ICP registers the hand to. Every `stride`-th
// pixel along each axis.
std::vector<Eigen::Vector3d> observed_points(const DepthImage& depth, const Intrinsics& K,
                                             const std::array<double, 4>& box, double ref_depth,
                                             double window, int stride = 1);

}  // namespace hgf::render
