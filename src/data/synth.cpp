#include "data/synth.hpp"

#include <ATen/ATen.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <numbers>
#include <sstream>
#include <thread>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/json_io.hpp"
#include "core/launch.hpp"
#include "core/parallel.hpp"
#include "core/progress.hpp"
#include "core/rng.hpp"
#include "data/rank_parts.hpp"
#include "data/shard.hpp"
#include "data/taxonomy.hpp"
#include "geometry/so3_eigen.hpp"
#include "hand/procedural.hpp"
#include "labels/raycast.hpp"
#include "render/scene_render.hpp"

namespace hgf::data {

using Eigen::Isometry3d;
using Eigen::Matrix3d;
using Eigen::Vector3d;
using labels::Primitive;
using render::Lighting;
using render::render_crop;
using render::SceneObject;

const std::vector<SynthClass>& synth_classes() {
  // The paper's per-type table (its Table 2), ids from data/taxonomy.hpp.
  static const std::vector<SynthClass> k = {
      {2, "handle"},  // Small Diameter
      {3, "bottle"},  // Medium Wrap
      {26, "ball"},   // Sphere 4-Finger
      {29, "stick"},  // Stick
      {22, "book"},   // Parallel Extension
      {16, "card"},   // Lateral
      {9, "dice"},    // Palmar Pinch
      {14, "marble"}  // Tripod
  };
  return k;
}

std::string SynthOptions::to_json() const {
  nlohmann::json j = {{"crop_size", crop_size},
                      {"crop_rescale", crop_rescale},
                      {"contact_threshold", contact_threshold},
                      {"penetration_tol", penetration_tol},
                      {"max_penetration", max_penetration},
                      {"match_radius", match_radius},
                      {"min_grasps", min_grasps},
                      {"max_grasps", max_grasps},
                      {"max_attempts", max_attempts},
                      {"instances_per_family", instances_per_family},
                      {"gripper", gripper.name},
                      {"gripper_max_opening", gripper.max_opening},
                      {"antipodal_points", antipodal.num_points},
                      {"antipodal_approaches", antipodal.approaches},
                      {"friction", antipodal.friction}};
  // Written only when set, so datasets made before these options keep matching their shards'
  // stored options (a resumed run keeps them); the manifest states the noise level either way.
  if (hand_noise.enabled()) j["hand_noise"] = hand_noise.to_json();
  if (drop_hand_collisions) {
    j["drop_hand_collisions"] = true;
    j["hand_collision_points"] = hand_collision_points;
  }
  return j.dump();
}

namespace {

constexpr int kFingers = 5;  // index, middle, ring, little, thumb
// MANO joint ids per finger (proximal -> distal) and first region (three per finger).
constexpr const auto& kJoints = kFingerJoints;  // data/hand_noise.hpp
constexpr const auto& kRegion0 = kFingerRegion0;

// How many hand vertices (wrist frame, [778, 3]) lie inside the open gripper at T_wrist_grasp.
int64_t hand_points_in_gripper(const labels::Gripper& g, const Eigen::Matrix4d& T_wrist_grasp,
                               double width, const Eigen::MatrixX3d& verts) {
  const Eigen::Matrix3d Rt = T_wrist_grasp.topLeftCorner<3, 3>().transpose();
  const Vector3d t = T_wrist_grasp.topRightCorner<3, 1>();
  std::vector<Vector3d> local;
  for (Eigen::Index i = 0; i < verts.rows(); ++i) {
    const Vector3d q = Rt * (verts.row(i).transpose() - t);
    if (q.norm() < 0.25) local.push_back(q);  // beyond every gripper box otherwise
  }
  return g.points_inside(width, local);
}

Vector3d unit(double x, double y, double z) {
  return Vector3d(x, y, z).normalized();
}

Matrix3d rot_between(const Vector3d& a, const Vector3d& b) {
  return Eigen::Quaterniond::FromTwoVectors(a, b).toRotationMatrix();
}

Vector3d slerp_dir(const Vector3d& a, const Vector3d& b, double s) {
  const double ang = std::acos(std::clamp(a.dot(b), -1.0, 1.0));
  if (ang < 1e-9) return a;
  return (std::sin((1 - s) * ang) * a + std::sin(s * ang) * b) / std::sin(ang);
}

Matrix3d random_rotation(Rng& rng) {
  Eigen::Quaterniond q(rng.normal(), rng.normal(), rng.normal(), rng.normal());
  q.normalize();
  return q.toRotationMatrix();
}

// Finger templates: flexion (MCP, PIP, DIP) for the four fingers, open and closed; the thumb by
// its CMC direction and MCP/IP flexion. A finger whose open and closed templates agree is fixed.
struct Template {
  std::array<std::array<double, 3>, 4> open{}, closed{};
  Vector3d thumb_open_dir, thumb_closed_dir;  // unit, wrist frame (from the CMC joint)
  std::array<double, 2> thumb_open_flex{}, thumb_closed_flex{};
  std::array<double, 4> abduction{};
};

// Geometry of the sample's hand at rest (zero pose), needed by the thumb parametrisation.
struct RestFrame {
  Vector3d cmc, thumb_dir, thumb_flex_axis;
};

std::array<double, 45> pose_at(const Template& t, const RestFrame& rf,
                               const std::array<double, kFingers>& s) {
  std::array<double, 45> p{};
  for (int f = 0; f < 4; ++f) {
    for (int k = 0; k < 3; ++k) {
      const auto j = static_cast<size_t>(kJoints[f][k] - 1);
      const auto fk = static_cast<size_t>(k), ff = static_cast<size_t>(f);
      p[3 * j + 2] = t.open[ff][fk] + s[ff] * (t.closed[ff][fk] - t.open[ff][fk]);
      if (k == 0) p[3 * j + 1] = t.abduction[ff];
    }
  }
  const double st = s[4];
  const Vector3d d = slerp_dir(t.thumb_open_dir, t.thumb_closed_dir, st);
  const Vector3d w = so3::log(rot_between(rf.thumb_dir, d));
  for (int c = 0; c < 3; ++c) p[3 * 12 + static_cast<size_t>(c)] = w(c);
  for (int k = 0; k < 2; ++k) {
    const double a = t.thumb_open_flex[static_cast<size_t>(k)] +
                     st * (t.thumb_closed_flex[static_cast<size_t>(k)] -
                           t.thumb_open_flex[static_cast<size_t>(k)]);
    for (int c = 0; c < 3; ++c)
      p[3 * static_cast<size_t>(13 + k) + static_cast<size_t>(c)] = a * rf.thumb_flex_axis(c);
  }
  return p;
}

struct InstanceGrasps {
  std::vector<labels::Grasp> grasps;  // object frame
  labels::AntipodalStats stats;
};

Eigen::Vector3d jitter_color(const Eigen::Vector3d& c, Rng& rng, double a) {
  Eigen::Vector3d o = c;
  for (int i = 0; i < 3; ++i) o(i) = std::clamp(o(i) + a * (2 * rng.uniform() - 1), 0.02, 0.98);
  return o;
}

}  // namespace

struct SynthWorld::Impl {
  SynthOptions opts;
  uint64_t seed = 0;
  hand::ProceduralHand hand;
  std::vector<int> regions;
  at::Tensor faces;
  std::vector<ObjectInstance> instances;
  std::vector<labels::TriMesh> meshes;  // per instance
  mutable std::mutex cache_mu;
  mutable std::map<int, std::shared_ptr<const InstanceGrasps>> cache;

  std::shared_ptr<const InstanceGrasps> grasps_of(int id) const {
    {
      std::lock_guard<std::mutex> lock(cache_mu);
      auto it = cache.find(id);
      if (it != cache.end()) return it->second;
    }
    // Computed outside the lock: deterministic, so a rare duplicate computation is harmless.
    auto g = std::make_shared<InstanceGrasps>();
    const labels::RayCaster caster(meshes[static_cast<size_t>(id)]);
    auto o = opts.antipodal;
    // Frozen with the catalogue's stream below: changing either changes every dataset.
    o.seed = Rng::mix(seed + static_cast<uint64_t>(id));
    auto res = labels::sample_antipodal(caster, opts.gripper, o);
    g->grasps = std::move(res.grasps);
    g->stats = res.stats;
    std::lock_guard<std::mutex> lock(cache_mu);
    return cache.emplace(id, std::move(g)).first->second;
  }

  void make_catalogue() {
    Rng rng(seed, 0xca7a1096ULL);  // frozen: see grasps_of
    const auto& classes = synth_classes();
    const int K = opts.instances_per_family;
    for (size_t fam = 0; fam < classes.size(); ++fam) {
      const std::string family = classes[fam].family;
      for (int k = 0; k < K; ++k) {
        ObjectInstance o;
        o.id = static_cast<int>(fam) * K + k;
        o.family = static_cast<int>(fam);
        o.split = k < K - 3 ? SplitTag::Train : (k == K - 3 ? SplitTag::Val : SplitTag::Test);
        auto U = [&](double a, double b) { return rng.uniform(a, b); };
        Vector3d a, b;
        if (family == "handle") {
          o.shape = {Primitive::Kind::Cylinder, {U(0.010, 0.016), U(0.11, 0.18), 0}};
          a = unit(0.45, 0.28, 0.12) * U(0.5, 0.9);
          b = a * 0.6;
          o.pattern = 1;
        } else if (family == "bottle") {
          o.shape = {Primitive::Kind::Cylinder, {U(0.022, 0.032), U(0.10, 0.20), 0}};
          a = Vector3d(U(0.1, 0.9), U(0.1, 0.9), U(0.1, 0.9));
          b = Vector3d(0.92, 0.92, 0.9);
          o.pattern = 3;
        } else if (family == "ball") {
          o.shape = {Primitive::Kind::Sphere, {U(0.022, 0.032), 0, 0}};
          a = Vector3d(U(0.7, 0.95), U(0.2, 0.6), U(0.05, 0.2));
          b = Vector3d(0.95, 0.95, 0.95);
          o.pattern = 2;
        } else if (family == "stick") {
          o.shape = {Primitive::Kind::Capsule, {U(0.006, 0.010), U(0.09, 0.14), 0}};
          a = Vector3d(U(0.75, 0.95), U(0.75, 0.95), U(0.5, 0.8));
          b = a;
          o.pattern = 0;
        } else if (family == "book") {
          o.shape = {Primitive::Kind::Box, {U(0.09, 0.14), U(0.015, 0.03), U(0.06, 0.09)}};
          a = Vector3d(U(0.1, 0.6), U(0.1, 0.6), U(0.3, 0.9));
          b = Vector3d(0.9, 0.88, 0.8);
          o.pattern = 1;
        } else if (family == "card") {
          o.shape = {Primitive::Kind::Box, {U(0.05, 0.085), U(0.03, 0.055), U(0.002, 0.005)}};
          a = Vector3d(U(0.1, 0.3), U(0.3, 0.6), U(0.7, 0.95));
          b = Vector3d(0.95, 0.95, 0.95);
          o.pattern = 2;
        } else if (family == "dice") {
          const double side = U(0.014, 0.026);
          o.shape = {Primitive::Kind::Box, {side, side, side}};
          a = Vector3d(0.95, 0.95, 0.95);
          b = Vector3d(U(0.6, 0.9), 0.05, 0.05);
          o.pattern = 2;
        } else {  // marble
          o.shape = {Primitive::Kind::Sphere, {U(0.010, 0.017), 0, 0}};
          a = Vector3d(U(0.0, 0.3), U(0.4, 0.9), U(0.3, 0.9));
          b = a;
          o.pattern = 0;
        }
        for (int c = 0; c < 3; ++c) {
          o.color_a[static_cast<size_t>(c)] = a(c);
          o.color_b[static_cast<size_t>(c)] = b(c);
        }
        o.pattern_scale = U(0.006, 0.015);
        instances.push_back(o);
        meshes.push_back(o.shape.mesh());
      }
    }
  }

  // Template and object placement for class `c`; returns the template and T_wrist_obj, and the
  // direction the object is pushed along (wrist frame) to clear the open hand.
  void place(int c, const ObjectInstance& inst, const RestFrame& rf, Rng& rng, Template& t,
             Isometry3d& T, Vector3d& push) const {
    auto N = [&](double s) { return s * rng.normal(); };
    auto U = [&](double a, double b) { return rng.uniform(a, b); };
    const std::array<double, 3> ext{-0.1, 0.05, 0.05}, fist{1.6, 1.9, 1.3}, tuck{1.2, 1.4, 0.9};
    for (auto& a : t.abduction) a = N(0.06);
    for (auto& o : t.open) o = ext;
    for (auto& o : t.closed) o = fist;
    t.thumb_open_dir = rf.thumb_dir;
    t.thumb_open_flex = {0.0, 0.0};
    T.setIdentity();
    push = Vector3d::UnitY();
    const Vector3d& d = inst.shape.dims;
    const std::string family = synth_classes()[static_cast<size_t>(c)].family;
    auto thumb_to = [&](const Vector3d& target, double mcp, double ip) {
      t.thumb_closed_dir = (target - rf.cmc).normalized();
      t.thumb_closed_flex = {mcp, ip};
    };
    if (family == "handle" || family == "bottle" || family == "ball") {
      const double r = d.x();
      const bool ball = family == "ball";
      T.linear() = ball ? random_rotation(rng)
                        : Matrix3d(Eigen::AngleAxisd(U(-0.3, 0.3), Vector3d::UnitY()) *
                                   Eigen::AngleAxisd(U(-0.15, 0.15), Vector3d::UnitX()));
      T.translation() =
          Vector3d(ball ? U(0.078, 0.09) : U(0.065, 0.085), 0.015 + r, U(-0.01, 0.01));
      const double over = family == "handle" ? 0.05 : 0.08;
      thumb_to(Vector3d(0.09, over + N(0.01), -0.02 + N(0.01)), 0.5 + N(0.1), 0.6 + N(0.1));
    } else if (family == "stick") {
      T.linear() = Matrix3d(Eigen::AngleAxisd(U(-0.3, 0.3), Vector3d::UnitY()));
      T.translation() = Vector3d(U(0.115, 0.13), 0.009 + d.x(), U(-0.01, 0.01));
      for (auto& o : t.closed) o = {0.9, 1.9, 1.3};
      thumb_to(Vector3d(0.12, 0.02, 0.045), 0.2 + N(0.05), 0.2 + N(0.05));
    } else if (family == "book") {
      T.linear() = Matrix3d(Eigen::AngleAxisd(U(-0.2, 0.2), Vector3d::UnitY()));
      T.translation() = Vector3d(0.1 + 0.5 * d.x(), 0.009 + 0.5 * d.y(), U(-0.005, 0.015));
      for (auto& o : t.open) o = {-0.35, 0.0, 0.0};
      for (auto& o : t.closed) o = {0.6, 0.15, 0.1};
      t.thumb_open_dir = unit(0.3, 1.0, 0.5);
      thumb_to(Vector3d(0.14, 0.0, 0.025), 0.2, 0.2);
      push = Vector3d::UnitX();
    } else if (family == "card") {
      // Held against the radial side of the curled index by the thumb pad.
      t.open[0] = t.closed[0] = {0.9 + N(0.05), 1.2 + N(0.05), 0.5};
      for (int f = 1; f < 4; ++f)
        t.open[static_cast<size_t>(f)] = t.closed[static_cast<size_t>(f)] = {1.5, 1.8, 1.2};
      T.linear() = Matrix3d(Eigen::AngleAxisd(U(-0.3, 0.3), Vector3d::UnitZ()));
      const Vector3d anchor(0.117, 0.048, 0.043);
      T.translation() = anchor + Vector3d(0.3 * d.x(), 0.3 * d.y(), 0.5 * d.z() + 0.001);
      t.thumb_open_dir = unit(0.5, 0.3, 1.0);
      thumb_to(anchor - Vector3d(0, 0, 0.02), 0.3, 0.3);
      push = Vector3d::UnitZ();
    } else {  // dice (palmar pinch) or marble (tripod): between thumb, index (and middle) pads
      const bool tripod = family == "marble";
      for (int f = 0; f < 4; ++f) {
        const bool active = f == 0 || (tripod && f == 1);
        t.open[static_cast<size_t>(f)] = active ? std::array<double, 3>{0.2, 0.2, 0.1} : tuck;
        t.closed[static_cast<size_t>(f)] =
            active ? std::array<double, 3>{1.1 + N(0.05), 1.2, 0.7} : tuck;
      }
      T.linear() = random_rotation(rng);
      const double r = inst.shape.bounding_radius();
      const Vector3d anchor(0.125 + N(0.004), 0.06 + 0.5 * r + N(0.004), tripod ? 0.02 : 0.03);
      T.translation() = anchor;
      thumb_to(anchor + Vector3d(0.0, 0.01, -0.03), 0.3, 0.3);
    }
    for (auto& o : t.closed)
      for (auto& v : o) v += N(0.06);
  }

  // One attempt's hand: the template, rest geometry and shape that pose_at needs.
  struct PosedHand {
    Template t;
    RestFrame rf;
    at::Tensor shape;  // [1, 10] double
  };
  // Vertices [B, 778, 3] (wrist frame, double) for B per-finger closing fractions.
  at::Tensor vertices(const PosedHand& h, const std::vector<std::array<double, kFingers>>& s) const;
  // Geometry of the hand of shape `shape` at rest (zero pose), for the thumb parametrisation.
  RestFrame rest_frame(const at::Tensor& shape) const;
  // Step 2: moves the object along `push` (wrist frame) until the open hand no longer
  // penetrates it (bisection on the shift). False when 0.2 m does not clear it.
  bool clear_open_hand(const PosedHand& h, const Primitive& prim, const Vector3d& push,
                       Isometry3d& T_wrist_obj) const;
  // Step 3: closes every finger until it touches: pass 1 on a uniform grid, pass 2 inside the
  // interval where each finger first penetrated. Returns the closing fraction per finger.
  std::array<double, kFingers> close_fingers(const PosedHand& h, const Primitive& prim,
                                             const Isometry3d& T_obj_wrist) const;
  // Step 4: the posed vertices `v` ([778, 3] double, wrist frame) into s.hand_vertices,
  // s.contact and s.penetration, `verts` and `in_contact`. False when the grasp is not
  // plausible (too few contacts, one region, too deep).
  bool record_contacts(const double* v, const Primitive& prim, const Isometry3d& T_obj_wrist,
                       Sample& s, Eigen::MatrixX3d& verts, std::vector<bool>& in_contact) const;
  // Step 5: the instance's antipodal grasps kept by region-conditioned contact matching, a
  // random subset of at most max_grasps into s. False when fewer than min_grasps survive.
  bool select_labels(const ObjectInstance& inst, const Isometry3d& T_wrist_obj,
                     const Eigen::MatrixX3d& verts, const std::vector<bool>& in_contact, Rng& rng,
                     Sample& s) const;
  struct View {
    render::Intrinsics cam;
    Isometry3d T_cam_wrist;
    render::CropBox crop;
  };
  // Step 6: camera intrinsics, a random wrist pose in view, the WiLoR-style crop, and the
  // estimated hand (its own noise stream) into s.
  View place_camera(int64_t index, const Eigen::MatrixX3d& verts, Rng& rng, Sample& s) const;
  // Step 7: renders the crop (and the full frame when `frame`) under random light and skin.
  void render_sample(const ObjectInstance& inst, const Isometry3d& T_wrist_obj,
                     const Eigen::MatrixX3d& verts, const View& view, Rng& rng, Sample& s,
                     FullFrame* frame) const;

  // Step 1 (object instance, hand shape, template and placement) and the attempts loop.
  Sample generate(int64_t index, FullFrame* frame) const;
};

SynthWorld::SynthWorld(SynthOptions opts, uint64_t seed) : impl_(std::make_unique<Impl>()) {
  auto& m = *impl_;
  check(opts.crop_size >= 16 && opts.crop_size <= 1024, "synth", "crop_size must be in 16..1024");
  check(opts.instances_per_family >= 4, "synth", "instances_per_family must be at least 4");
  check(opts.min_grasps >= 1 && opts.max_grasps >= opts.min_grasps, "synth",
        "need 1 <= min_grasps <= max_grasps");
  check(opts.hand_collision_points >= 0, "synth",
        "hand_collision_points must be at least 0, got " +
            std::to_string(opts.hand_collision_points));
  opts.gripper.validate("synth gripper");
  m.opts = std::move(opts);
  m.seed = seed;
  const auto r = m.hand.data().regions.to(at::kInt).contiguous();
  m.regions.assign(r.data_ptr<int>(), r.data_ptr<int>() + r.numel());
  m.faces = m.hand.data().faces.contiguous();
  m.make_catalogue();
}
SynthWorld::~SynthWorld() = default;
const std::vector<ObjectInstance>& SynthWorld::instances() const {
  return impl_->instances;
}
const SynthOptions& SynthWorld::options() const {
  return impl_->opts;
}
Sample SynthWorld::generate(int64_t index, FullFrame* frame) const {
  return impl_->generate(index, frame);
}

std::vector<int64_t> SynthWorld::hand_points_in_grippers(const Sample& s) const {
  Eigen::MatrixX3d V(static_cast<Eigen::Index>(s.hand_vertices.size() / 3), 3);
  for (Eigen::Index v = 0; v < V.rows(); ++v)
    for (int a = 0; a < 3; ++a) V(v, a) = s.hand_vertices[static_cast<size_t>(v * 3 + a)];
  std::vector<int64_t> n;
  for (int64_t g = 0; g < s.num_grasps(); ++g)
    n.push_back(hand_points_in_gripper(impl_->opts.gripper, s.T_wrist_grasp[static_cast<size_t>(g)],
                                       s.grasp_width[static_cast<size_t>(g)], V));
  return n;
}

int64_t SynthWorld::hand_collisions(const Sample& s) const {
  int64_t n = 0;
  for (int64_t k : hand_points_in_grippers(s)) n += impl_->opts.collides_with_hand(k);
  return n;
}

std::vector<SynthWorld::EstimateError> SynthWorld::estimate_errors(
    const std::vector<Sample>& samples) const {
  std::vector<EstimateError> out(samples.size());
  if (samples.empty()) return out;
  const auto B = static_cast<int64_t>(samples.size());
  const auto f64 = at::TensorOptions().dtype(at::kDouble);
  std::vector<double> pt, st, pe, se;
  for (const auto& s : samples) {
    pt.insert(pt.end(), s.hand_pose.begin(), s.hand_pose.end());
    st.insert(st.end(), s.hand_shape.begin(), s.hand_shape.end());
    pe.insert(pe.end(), s.estimate.hand_pose.begin(), s.estimate.hand_pose.end());
    se.insert(se.end(), s.estimate.hand_shape.begin(), s.estimate.hand_shape.end());
  }
  auto run = [&](std::vector<double>& p, std::vector<double>& b) {
    return impl_->hand.forward({at::from_blob(p.data(), {B, 45}, f64).clone(),
                                at::from_blob(b.data(), {B, 10}, f64).clone(),
                                {},
                                {}});
  };
  const auto T = run(pt, st), E = run(pe, se);
  auto rows = [](const at::Tensor& x) {  // [n, 3] double -> Eigen
    const auto c = x.contiguous();
    const double* d = c.data_ptr<double>();
    Eigen::MatrixX3d m(c.size(0), 3);
    for (int64_t i = 0; i < c.size(0); ++i)
      for (int a = 0; a < 3; ++a) m(i, a) = d[3 * i + a];
    return m;
  };
  for (int64_t i = 0; i < B; ++i) {
    const auto& s = samples[static_cast<size_t>(i)];
    auto& e = out[static_cast<size_t>(i)];
    e.pa_mpjpe = procrustes_error(rows(T.keypoints[i]), rows(E.keypoints[i]));
    e.pa_mpvpe = procrustes_error(rows(T.vertices[i]), rows(E.vertices[i]));
    e.rotation = so3::angle(s.T_cam_wrist.topLeftCorner<3, 3>().transpose() *
                            s.estimate.T_cam_wrist.topLeftCorner<3, 3>());
    e.translation =
        (s.T_cam_wrist.topRightCorner<3, 1>() - s.estimate.T_cam_wrist.topRightCorner<3, 1>())
            .norm();
  }
  return out;
}

at::Tensor SynthWorld::Impl::vertices(const PosedHand& h,
                                      const std::vector<std::array<double, kFingers>>& s) const {
  std::vector<double> poses;
  for (const auto& si : s) {
    const auto p = pose_at(h.t, h.rf, si);
    poses.insert(poses.end(), p.begin(), p.end());
  }
  const auto B = static_cast<int64_t>(s.size());
  const auto pose =
      at::from_blob(poses.data(), {B, 45}, at::TensorOptions().dtype(at::kDouble)).clone();
  return hand.forward({pose, h.shape.expand({B, 10}), {}, {}}).vertices.contiguous();
}

RestFrame SynthWorld::Impl::rest_frame(const at::Tensor& shape) const {
  const auto out =
      hand.forward({at::zeros({1, 45}, at::TensorOptions().dtype(at::kDouble)), shape, {}, {}});
  const auto J = out.joints[0].contiguous();
  auto jp = [&](int j) {
    return Vector3d(J[j][0].item<double>(), J[j][1].item<double>(), J[j][2].item<double>());
  };
  RestFrame rf;
  rf.cmc = jp(13);
  rf.thumb_dir = (jp(14) - rf.cmc).normalized();
  rf.thumb_flex_axis = rf.thumb_dir.cross(Vector3d::UnitY()).normalized();
  return rf;
}

bool SynthWorld::Impl::clear_open_hand(const PosedHand& h, const Primitive& prim,
                                       const Vector3d& push, Isometry3d& T_wrist_obj) const {
  const auto V0 = vertices(h, {std::array<double, kFingers>{}});
  const double* v0 = V0.data_ptr<double>();
  auto max_pen = [&](double shift) {
    const Isometry3d T = (Eigen::Translation3d(shift * push) * T_wrist_obj).inverse();
    double pen = 0;
    for (int64_t i = 0; i < hand::kNumVerts; ++i) {
      const double* v = v0 + 3 * i;
      pen = std::max(pen, -prim.sdf(T * Vector3d(v[0], v[1], v[2])));
    }
    return pen;
  };
  if (max_pen(0) <= 0) return true;
  double lo = 0, hi = 0.02;
  while (max_pen(hi) > 0 && hi < 0.2) hi *= 2;
  if (max_pen(hi) > 0) return false;
  for (int it = 0; it < 24; ++it) (max_pen(0.5 * (lo + hi)) > 0 ? lo : hi) = 0.5 * (lo + hi);
  T_wrist_obj = Eigen::Translation3d(hi * push) * T_wrist_obj;
  return true;
}

std::array<double, kFingers> SynthWorld::Impl::close_fingers(const PosedHand& h,
                                                             const Primitive& prim,
                                                             const Isometry3d& T_obj_wrist) const {
  constexpr int kS = 16;  // closing grid per pass
  auto finger_pen = [&](const at::Tensor& V, int64_t b, int f) {
    const double* base = V.data_ptr<double>() + b * hand::kNumVerts * 3;
    double pen = 0;
    for (int64_t i = 0; i < hand::kNumVerts; ++i) {
      const int r = regions[static_cast<size_t>(i)];
      if (r < kRegion0[static_cast<size_t>(f)] || r >= kRegion0[static_cast<size_t>(f)] + 3)
        continue;
      const double* v = base + 3 * i;
      pen = std::max(pen, -prim.sdf(T_obj_wrist * Vector3d(v[0], v[1], v[2])));
    }
    return pen;
  };
  std::vector<std::array<double, kFingers>> grid(kS);
  for (int i = 0; i < kS; ++i) grid[static_cast<size_t>(i)].fill(static_cast<double>(i) / (kS - 1));
  const auto V1 = vertices(h, grid);
  std::array<double, kFingers> lo{}, hi{}, final_s{};
  std::array<bool, kFingers> refine{};
  for (int f = 0; f < kFingers; ++f) {
    int bad = -1;
    for (int i = 0; i < kS && bad < 0; ++i)
      if (finger_pen(V1, i, f) > opts.penetration_tol) bad = i;
    const auto ff = static_cast<size_t>(f);
    if (bad < 0) {
      final_s[ff] = 1.0;
    } else if (bad == 0) {
      final_s[ff] = 0.0;
    } else {
      lo[ff] = grid[static_cast<size_t>(bad - 1)][0];
      hi[ff] = grid[static_cast<size_t>(bad)][0];
      refine[ff] = true;
      final_s[ff] = lo[ff];
    }
  }
  std::vector<std::array<double, kFingers>> grid2(kS);
  for (int i = 0; i < kS; ++i)
    for (size_t f = 0; f < kFingers; ++f)
      grid2[static_cast<size_t>(i)][f] =
          refine[f] ? lo[f] + (hi[f] - lo[f]) * (i + 1) / kS : final_s[f];
  const auto V2 = vertices(h, grid2);
  for (int f = 0; f < kFingers; ++f) {
    const auto ff = static_cast<size_t>(f);
    if (!refine[ff]) continue;
    for (int i = 0; i < kS; ++i) {
      if (finger_pen(V2, i, f) > opts.penetration_tol) break;
      final_s[ff] = grid2[static_cast<size_t>(i)][ff];
    }
  }
  return final_s;
}

bool SynthWorld::Impl::record_contacts(const double* v, const Primitive& prim,
                                       const Isometry3d& T_obj_wrist, Sample& s,
                                       Eigen::MatrixX3d& verts,
                                       std::vector<bool>& in_contact) const {
  s.hand_vertices.resize(hand::kNumVerts * 3);
  s.contact.resize(hand::kNumVerts);
  verts.resize(hand::kNumVerts, 3);
  in_contact.assign(hand::kNumVerts, false);
  std::vector<int> contact_regions;
  double pen_max = 0;
  int inside = 0, ncontact = 0;
  for (int64_t i = 0; i < hand::kNumVerts; ++i) {
    const auto ii = static_cast<size_t>(i);
    for (int k = 0; k < 3; ++k) {
      verts(i, k) = v[3 * i + k];
      s.hand_vertices[3 * ii + static_cast<size_t>(k)] = static_cast<float>(v[3 * i + k]);
    }
    const double d = prim.sdf(T_obj_wrist * Vector3d(v[3 * i], v[3 * i + 1], v[3 * i + 2]));
    pen_max = std::max(pen_max, -d);
    inside += d < 0;
    in_contact[ii] = d < opts.contact_threshold;
    s.contact[ii] = in_contact[ii] ? 1.f : 0.f;
    if (in_contact[ii]) {
      ++ncontact;
      contact_regions.push_back(regions[ii]);
    }
  }
  std::sort(contact_regions.begin(), contact_regions.end());
  contact_regions.erase(std::unique(contact_regions.begin(), contact_regions.end()),
                        contact_regions.end());
  if (ncontact < 10 || contact_regions.size() < 2 || pen_max > opts.max_penetration) return false;
  s.penetration = {static_cast<float>(pen_max), static_cast<float>(inside) / hand::kNumVerts};
  return true;
}

bool SynthWorld::Impl::select_labels(const ObjectInstance& inst, const Isometry3d& T_wrist_obj,
                                     const Eigen::MatrixX3d& verts,
                                     const std::vector<bool>& in_contact, Rng& rng,
                                     Sample& s) const {
  const auto ig = grasps_of(inst.id);
  const Eigen::MatrixX3d stored_verts = opts.drop_hand_collisions
                                            ? Eigen::MatrixX3d(verts.cast<float>().cast<double>())
                                            : Eigen::MatrixX3d();
  std::vector<size_t> kept;
  std::vector<std::array<int32_t, 2>> kept_regions;
  for (size_t g = 0; g < ig->grasps.size(); ++g) {
    const auto& gr = ig->grasps[g];
    const std::array<Vector3d, 2> jaws = {T_wrist_obj * gr.contacts[0],
                                          T_wrist_obj * gr.contacts[1]};
    const auto m = labels::match_contacts(jaws, verts, in_contact, regions, opts.match_radius);
    if (!m.accepted) continue;
    // On the vertices as stored (float), so the summary's count of the stored labels
    // (hand_collisions, which reads those) is 0 exactly when this rule is on.
    if (opts.drop_hand_collisions &&
        opts.collides_with_hand(hand_points_in_gripper(
            opts.gripper, (T_wrist_obj * gr.T_obj_grasp).matrix(), gr.width, stored_verts)))
      continue;
    kept.push_back(g);
    kept_regions.push_back({m.jaws[0].region, m.jaws[1].region});
  }
  if (static_cast<int>(kept.size()) < opts.min_grasps) return false;
  std::vector<size_t> order(kept.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  for (size_t i = order.size(); i > 1; --i)
    std::swap(order[i - 1], order[static_cast<size_t>(rng.integer(static_cast<int64_t>(i)))]);
  order.resize(std::min(order.size(), static_cast<size_t>(opts.max_grasps)));
  std::sort(order.begin(), order.end());
  for (size_t i : order) {
    const auto& gr = ig->grasps[kept[i]];
    s.T_wrist_grasp.push_back((T_wrist_obj * gr.T_obj_grasp).matrix());
    s.grasp_width.push_back(gr.width);
    s.grasp_regions.push_back(kept_regions[i]);
  }
  return true;
}

SynthWorld::Impl::View SynthWorld::Impl::place_camera(int64_t index, const Eigen::MatrixX3d& verts,
                                                      Rng& rng, Sample& s) const {
  View view;
  auto& cam = view.cam;
  cam.fx = cam.fy = rng.uniform(520, 680);
  cam.cx = 320 + rng.uniform(-4, 4);
  cam.cy = 240 + rng.uniform(-4, 4);
  const Vector3d centre_w = verts.colwise().mean().transpose();
  Isometry3d& T_cam_wrist = view.T_cam_wrist;
  T_cam_wrist = Isometry3d::Identity();
  T_cam_wrist.linear() = random_rotation(rng);
  const double depth = rng.uniform(0.35, 0.6);
  const Vector3d centre_c = depth * cam.ray(rng.uniform(200, 440), rng.uniform(150, 330));
  T_cam_wrist.translation() = centre_c - T_cam_wrist.linear() * centre_w;
  std::vector<Vector3d> vc(hand::kNumVerts);
  for (int64_t i = 0; i < hand::kNumVerts; ++i)
    vc[static_cast<size_t>(i)] = T_cam_wrist * Vector3d(verts.row(i).transpose());
  view.crop = render::wilor_crop(render::bounding_box(cam, vc), opts.crop_rescale);
  s.T_cam_wrist = T_cam_wrist.matrix();
  {
    // Its own stream: the true sample does not depend on the noise level.
    Rng noise_rng = Rng::of(seed, stream::kHandNoise, static_cast<uint64_t>(index) + 1);
    s.estimate = perturb_hand(opts.hand_noise, s.hand_pose, s.hand_shape, s.T_cam_wrist,
                              fingers_in_contact(s.contact, regions), centre_c, noise_rng);
  }
  s.K = cam.K();
  s.image_size = {cam.width, cam.height};
  s.crop_box = {view.crop.x0, view.crop.y0, view.crop.side};
  return view;
}

void SynthWorld::Impl::render_sample(const ObjectInstance& inst, const Isometry3d& T_wrist_obj,
                                     const Eigen::MatrixX3d& verts, const View& view, Rng& rng,
                                     Sample& s, FullFrame* frame) const {
  const auto& cam = view.cam;
  labels::TriMesh hand_mesh;
  hand_mesh.vertices = verts;
  hand_mesh.faces.resize(faces.size(0), 3);
  for (int64_t i = 0; i < faces.size(0); ++i)
    for (int k = 0; k < 3; ++k)
      hand_mesh.faces(i, k) = static_cast<int>(faces[i][k].item<int64_t>());
  labels::compute_vertex_normals(hand_mesh);
  static const std::array<Vector3d, 5> skins = {
      Vector3d(0.87, 0.68, 0.55), Vector3d(0.76, 0.55, 0.42), Vector3d(0.55, 0.38, 0.28),
      Vector3d(0.95, 0.80, 0.70), Vector3d(0.40, 0.27, 0.20)};
  const Vector3d skin = jitter_color(skins[static_cast<size_t>(rng.integer(5))], rng, 0.05);
  const Vector3d ca = jitter_color(Vector3d(inst.color_a.data()), rng, 0.04);
  const Vector3d cb = jitter_color(Vector3d(inst.color_b.data()), rng, 0.04);
  const double ps = inst.pattern_scale;
  const int pattern = inst.pattern;
  std::vector<SceneObject> scene(2);
  scene[0] = {hand_mesh, view.T_cam_wrist, 1, [skin](const Vector3d&) { return skin; }};
  scene[1] = {meshes[static_cast<size_t>(inst.id)], view.T_cam_wrist * T_wrist_obj, 2,
              [=](const Vector3d& p) -> Vector3d {
                auto cell = [&](double x) { return static_cast<int64_t>(std::floor(x / ps)); };
                switch (pattern) {
                  case 1:
                    return (cell(p.z()) & 1) ? cb : ca;
                  case 2:
                    return ((cell(p.x()) + cell(p.y()) + cell(p.z())) & 1) ? cb : ca;
                  case 3:
                    return std::abs(p.z()) < ps ? cb : ca;
                  default:
                    return ca;
                }
              }};
  Lighting light;
  light.direction = Vector3d(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(0.3, 1.0));
  light.ambient = rng.uniform(0.25, 0.45);
  light.diffuse = rng.uniform(0.5, 0.8);
  light.specular = rng.uniform(0.0, 0.25);
  light.background = {Vector3d(rng.uniform(), rng.uniform(), rng.uniform()),
                      Vector3d(rng.uniform(), rng.uniform(), rng.uniform())};
  light.background_noise = rng.uniform(0.0, 0.06);
  light.noise_seed = rng.next();
  auto img = render_crop(scene, cam, view.crop, opts.crop_size, light);
  s.rgb = std::move(img.rgb);
  s.depth = std::move(img.depth);
  s.mask = std::move(img.mask);
  if (!frame) return;
  // A square render covering the frame's width, cut to its rows (same rays, same light).
  const int W = cam.width, H = cam.height, top = (W - H) / 2;
  check(W >= H, "synth", "full frames need width >= height");
  const auto full =
      render_crop(scene, cam, {0, static_cast<double>(-top), static_cast<double>(W)}, W, light);
  frame->cam = cam;
  const auto rows = [&](const auto& img_rows, size_t ch) {
    using T = typename std::decay_t<decltype(img_rows)>::value_type;
    return std::vector<T>(
        img_rows.begin() + static_cast<long>(static_cast<size_t>(top) * W * ch),
        img_rows.begin() + static_cast<long>(static_cast<size_t>(top + H) * W * ch));
  };
  frame->rgb = rows(full.rgb, 3);
  frame->depth = rows(full.depth, 1);
  frame->mask = rows(full.mask, 1);
}

Sample SynthWorld::Impl::generate(int64_t index, FullFrame* frame) const {
  check(index >= 0, "synth", "sample index must be non-negative");
  const auto& classes = synth_classes();
  const int c = static_cast<int>(index % static_cast<int64_t>(classes.size()));
  Rng rng = Rng::of(seed, stream::kSynthSample, static_cast<uint64_t>(index) + 1);
  for (int attempt = 0; attempt < opts.max_attempts; ++attempt) {
    // 1. Object instance, hand shape, finger template and object placement.
    const int k = static_cast<int>(rng.integer(opts.instances_per_family));
    const ObjectInstance& inst = instances[static_cast<size_t>(c * opts.instances_per_family + k)];
    std::array<double, 10> beta{};
    for (auto& b : beta) b = std::clamp(0.6 * rng.normal(), -1.8, 1.8);
    PosedHand h;
    h.shape = at::from_blob(beta.data(), {1, 10}, at::TensorOptions().dtype(at::kDouble)).clone();
    h.rf = rest_frame(h.shape);
    Isometry3d T_wrist_obj;
    Vector3d push;
    place(c, inst, h.rf, rng, h.t, T_wrist_obj, push);
    const Primitive& prim = inst.shape;
    // 2-3. Clear the open hand, then close the fingers onto the object.
    if (!clear_open_hand(h, prim, push, T_wrist_obj)) continue;
    const Isometry3d T_obj_wrist = T_wrist_obj.inverse();
    const auto closing = close_fingers(h, prim, T_obj_wrist);
    // 4. Contacts and interpenetration.
    Sample s;
    s.index = index;
    s.class_id = classes[static_cast<size_t>(c)].grasp_id;
    s.object_family = c;
    s.object_instance = inst.id;
    s.object_shape = {static_cast<double>(inst.shape.kind), inst.shape.dims.x(),
                      inst.shape.dims.y(), inst.shape.dims.z()};
    s.split = inst.split;
    s.hand_pose = pose_at(h.t, h.rf, closing);
    s.hand_shape = beta;
    s.T_wrist_obj = T_wrist_obj.matrix();
    const auto V = vertices(h, {closing});
    Eigen::MatrixX3d verts;
    std::vector<bool> in_contact;
    if (!record_contacts(V.data_ptr<double>(), prim, T_obj_wrist, s, verts, in_contact)) continue;
    // 5. Grasp labels; 6. camera, crop and estimated hand; 7. rendering.
    if (!select_labels(inst, T_wrist_obj, verts, in_contact, rng, s)) continue;
    const View view = place_camera(index, verts, rng, s);
    render_sample(inst, T_wrist_obj, verts, view, rng, s, frame);
    return s;
  }
  throw Error("synth: sample " + std::to_string(index) + " (" +
              grasp_type_name(classes[static_cast<size_t>(c)].grasp_id) +
              "): no valid hand-object configuration in " + std::to_string(opts.max_attempts) +
              " attempts");
}

// ------------------------------------------------------------------------------------------
namespace {

// What summary.md and the final log line report, accumulated shard by shard.
struct SynthStats {
  std::map<int, std::array<int64_t, 3>> per_class;  // class -> per split counts
  int64_t total_grasps = 0, min_grasps = INT64_MAX, max_grasps = 0;
  double pen_sum = 0, pen_max = 0, contact_sum = 0;
  std::array<std::vector<double>, 4> est_err;  // PA-MPJPE, PA-MPVPE, rotation, translation
  int64_t hand_colliding = 0;                  // stored grasps colliding with the hand
  // Stored grasps by their count of hand vertices inside the open gripper (bounded: at most
  // 778 per box), so summary.md can say which tolerance would keep how many labels.
  std::map<int64_t, int64_t> hand_points;

  void add(const SynthWorld& world, const SynthOptions& opts, const std::vector<Sample>& samples) {
    for (const auto& s : samples) {
      per_class[s.class_id][static_cast<size_t>(s.split)]++;
      total_grasps += s.num_grasps();
      min_grasps = std::min(min_grasps, s.num_grasps());
      max_grasps = std::max(max_grasps, s.num_grasps());
      pen_sum += s.penetration[0];
      pen_max = std::max(pen_max, static_cast<double>(s.penetration[0]));
      for (float c : s.contact) contact_sum += c;
      for (int64_t k : world.hand_points_in_grippers(s)) {
        hand_colliding += opts.collides_with_hand(k);
        ++hand_points[k];
      }
    }
    if (opts.hand_noise.enabled())
      for (const auto& e : world.estimate_errors(samples)) {
        est_err[0].push_back(e.pa_mpjpe);
        est_err[1].push_back(e.pa_mpvpe);
        est_err[2].push_back(e.rotation);
        est_err[3].push_back(e.translation);
      }
  }
};

// summary.md and the log's "done" line. `made_by`: how the samples were generated, e.g. "4
// threads" or "2 ranks".
void write_synth_summary(const std::string& dir, const SynthOptions& opts,
                         const SynthRunOptions& run, const SynthStats& st, int64_t generated,
                         double el, const std::string& made_by, JsonlLog& log) {
  namespace sfs = std::filesystem;
  const auto& [per_class, total_grasps, min_grasps, max_grasps, pen_sum, pen_max, contact_sum,
               est_err, hand_colliding, hand_points] = st;
  std::ostringstream md;
  md.precision(3);
  md << "# Synthetic benchmark: " << run.samples << " samples, seed " << run.seed << "\n\n"
     << "| GRASP id | type | object family | train | val | test |\n|---|---|---|---|---|---|\n";
  for (const auto& sc : synth_classes()) {
    const auto it = per_class.find(sc.grasp_id);
    const auto cnt = it == per_class.end() ? std::array<int64_t, 3>{0, 0, 0} : it->second;
    md << "| " << sc.grasp_id << " | " << grasp_type_name(sc.grasp_id) << " | " << sc.family
       << " | " << cnt[0] << " | " << cnt[1] << " | " << cnt[2] << " |\n";
  }
  const double N = static_cast<double>(run.samples);
  md << "\n- grasps per sample: mean " << total_grasps / N << ", min " << min_grasps << ", max "
     << max_grasps << "\n- contact vertices per sample: mean " << contact_sum / N
     << "\n- hand-object interpenetration: mean of the deepest vertex " << 1000 * pen_sum / N
     << " mm, worst " << 1000 * pen_max << " mm"
     << "\n- generated " << generated << " samples in " << el << " s ("
     << (el > 0 ? static_cast<double>(generated) / el : 0.0) << " samples/s, " << made_by << ")\n";
  // The estimated hands against the true ones, in the metrics the reconstruction papers publish
  // (docs/dataset.md, "Estimated hands", gives WiLoR's figures next to these).
  auto mean = [](const std::vector<double>& v) {
    double t = 0;
    for (double x : v) t += x;
    return v.empty() ? 0.0 : t / static_cast<double>(v.size());
  };
  auto median = [](std::vector<double> v) {
    if (v.empty()) return 0.0;
    std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
    return v[v.size() / 2];
  };
  md << "- stored grasps whose open gripper collides with the demonstrating hand (> "
     << opts.hand_collision_points
     << " hand vertices inside the finger or palm boxes): " << hand_colliding << " of "
     << total_grasps << " ("
     << (total_grasps ? 100.0 * static_cast<double>(hand_colliding) / total_grasps : 0.0) << " %); "
     << (opts.drop_hand_collisions ? "such labels were dropped" : "kept (not dropped)") << "\n";
  if (total_grasps > 0) {
    // The distribution behind that count: what a tolerance (--hand-collision-points) keeps.
    auto quantile = [&](double q) {
      int64_t seen = 0;
      for (const auto& [k, c] : hand_points)
        if ((seen += c) >= q * static_cast<double>(total_grasps)) return k;
      return hand_points.rbegin()->first;
    };
    auto kept = [&](int64_t tol) {
      int64_t c = 0;
      for (const auto& [k, n] : hand_points) c += k <= tol ? n : 0;
      return 100.0 * static_cast<double>(c) / static_cast<double>(total_grasps);
    };
    md << "- hand vertices inside a stored grasp's open gripper: median " << quantile(0.5)
       << ", 75 % " << quantile(0.75) << ", 90 % " << quantile(0.9) << ", max "
       << hand_points.rbegin()->first << "; of the stored labels, a tolerance of 10 / 25 / 50 / "
       << "100 vertices would keep: " << kept(10) << " / " << kept(25) << " / " << kept(50) << " / "
       << kept(100) << " %\n";
  }
  const auto& hn = opts.hand_noise;
  md << "- estimated hands (what the networks read): noise `" << hn.level << "`";
  if (hn.enabled())
    md << " (σ joints " << hn.joint_sigma * 180 / std::numbers::pi << "°, ×" << hn.contact_factor
       << " on fingers touching the object; σ orientation "
       << hn.orient_sigma * 180 / std::numbers::pi << "°; σ β " << hn.shape_sigma << "; σ depth "
       << 100 * hn.depth_sigma << " % of the hand's distance); measured over the "
       << est_err[0].size() << " samples: PA-MPJPE " << 1000 * mean(est_err[0]) << " mm, PA-MPVPE "
       << 1000 * mean(est_err[1]) << " mm, wrist rotation error mean "
       << mean(est_err[2]) * 180 / std::numbers::pi << "° (median "
       << median(est_err[2]) * 180 / std::numbers::pi << "°), wrist translation error mean "
       << 1000 * mean(est_err[3]) << " mm (median " << 1000 * median(est_err[3]) << " mm)";
  else
    md << " (the true hand)";
  md << "\n";
  fs::write_file_atomic((sfs::path(dir) / "summary.md").string(), md.str());
  log.write(nlohmann::json({{"event", "done"},
                            {"samples", run.samples},
                            {"generated", generated},
                            {"elapsed_s", el},
                            {"grasps_mean", total_grasps / N},
                            {"penetration_mean_m", pen_sum / N},
                            {"penetration_max_m", pen_max},
                            {"hand_noise", opts.hand_noise.to_json()},
                            {"grasps_colliding_with_hand", hand_colliding},
                            {"estimate_pa_mpjpe_m", mean(est_err[0])},
                            {"estimate_pa_mpvpe_m", mean(est_err[1])},
                            {"estimate_rotation_rad", mean(est_err[2])},
                            {"estimate_translation_m", mean(est_err[3])}})
                .dump());
}

}  // namespace

void run_synth(const std::string& dir, const SynthOptions& opts, const SynthRunOptions& run) {
  namespace sfs = std::filesystem;
  check(run.samples > 0, "synth", "--samples must be positive");
  check(run.shard_size > 0, "synth", "--shard-size must be positive");
  const bool parallel = run.world > 1;
  check(run.world >= 1 && run.rank >= 0 && run.rank < run.world, "synth",
        "--rank must be in [0, --world), got rank " + std::to_string(run.rank) + " of " +
            std::to_string(run.world));
  std::error_code ec;
  sfs::create_directories(dir, ec);
  check(!ec && sfs::is_directory(dir), dir, "cannot create the output folder: " + ec.message());
  const SynthWorld world(opts, run.seed);
  // The provenance leaves out rank and world: the shards of a parallel run are those of a
  // single process, and either can resume the other's.
  nlohmann::json provenance = nlohmann::json::parse(opts.to_json());
  provenance["seed"] = run.seed;
  provenance["samples"] = run.samples;
  provenance["shard_size"] = run.shard_size;
  const std::string prov = provenance.dump();
  ShardInfo info{"synth", opts.crop_size, prov, /*resume=*/""};
  const int threads =
      run.threads > 0 ? run.threads : std::max(1u, std::thread::hardware_concurrency());
  const int64_t nshards = (run.samples + run.shard_size - 1) / run.shard_size;
  // Rank r of W writes shards k ≡ r (mod W), its own log, and at the end its part file; the
  // last rank to finish sees every part and writes manifest.json and summary.md. Its own part
  // and a stale manifest are removed first, so the manifest never describes a half-redone set.
  const std::string rank_tag =
      parallel ? ".rank-" + std::to_string(run.rank) + "-of-" + std::to_string(run.world) : "";
  begin_rank(dir, "synth", run.rank, run.world, "synth", prov);
  JsonlLog log((sfs::path(dir) / ("synth_log" + rank_tag + ".jsonl")).string());
  int64_t mine = 0;
  for (int64_t k = run.rank; k < nshards; k += run.world)
    mine += std::min<int64_t>(run.shard_size, run.samples - k * run.shard_size);
  Progress bar(parallel
                   ? "synth[" + std::to_string(run.rank) + "/" + std::to_string(run.world) + "]"
                   : std::string("synth"),
               mine, "samples");
  // The manifest always states the hand the networks read (the shards' stored options name it
  // only when noise is on, so older datasets keep matching).
  nlohmann::json manifest_options = provenance;
  manifest_options["hand_noise"] = opts.hand_noise.to_json();
  manifest_options["drop_hand_collisions"] = opts.drop_hand_collisions;
  ShardSetWriter set(dir, "synth", manifest_options);
  nlohmann::json my_shards = nlohmann::json::array();  // parallel: this rank's manifest entries
  SynthStats stats;
  int64_t generated = 0;
  const auto t0 = std::chrono::steady_clock::now();
  for (int64_t k = run.rank; k < nshards; k += run.world) {
    const int64_t first = k * run.shard_size,
                  n = std::min<int64_t>(run.shard_size, run.samples - first);
    const std::string name = ShardSetWriter::shard_name(k), path = (sfs::path(dir) / name).string();
    std::vector<Sample> samples;
    bool reused = false;
    if (sfs::exists(path)) {
      try {
        ShardReader r(path);
        if (r.size() == n && r.info().options_json == prov) {
          for (int64_t i = 0; i < n; ++i) samples.push_back(r.read(i));
          reused = true;
        }
      } catch (const Error&) {
        // An unreadable leftover is regenerated below.
      }
    }
    const nlohmann::json entry = {{"first_index", first}};
    if (!reused) {
      samples.assign(static_cast<size_t>(n), Sample{});
      parallel_for_each(static_cast<size_t>(n), threads, [&](size_t i) {
        samples[i] = world.generate(first + static_cast<int64_t>(i));
        bar.advance(1);
      });
      if (parallel)
        write_shard(path, samples, info);
      else
        set.write(samples, info, entry);
      generated += n;
    } else {
      if (!parallel) set.keep(n, entry);
      bar.advance(n, "kept " + name);
    }
    if (parallel) my_shards.push_back({{"file", name}, {"samples", n}, {"first_index", first}});
    if (!parallel) stats.add(world, opts, samples);
    const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    log.write(
        nlohmann::json({{"event", "shard"},
                        {"file", name},
                        {"samples", n},
                        {"reused", reused},
                        {"done", first + n},
                        {"total", run.samples},
                        {"elapsed_s", el},
                        {"samples_per_s", el > 0 ? static_cast<double>(generated) / el : 0.0}})
            .dump());
  }
  bar.finish();
  const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!parallel) {
    set.finish();
    write_synth_summary(dir, opts, run, stats, generated, el, std::to_string(threads) + " threads",
                        log);
    return;
  }
  // This rank's part, then the merge if every rank's part is there.
  write_rank_part(dir, "synth", run.rank, run.world, prov,
                  {{"shards", my_shards}, {"generated", generated}, {"elapsed_s", el}});
  std::string waiting;
  const auto parts = read_rank_parts(dir, "synth", run.world, prov, waiting);
  if (!parts) {  // the last rank to finish merges
    log.write(nlohmann::json({{"event", "waiting"}, {"reason", waiting}}).dump());
    return;
  }
  int64_t generated_all = 0;
  double el_max = 0;
  std::map<int64_t, nlohmann::json> entries;  // shard index -> manifest entry
  for (int r = 0; r < run.world; ++r) {
    const auto& j = (*parts)[static_cast<size_t>(r)];
    const auto p = rank_part_path(dir, "synth", r, run.world);
    check(j.contains("shards") && j["shards"].is_array(), p, "field 'shards' must be an array");
    for (const auto& e : j["shards"]) {
      check(e.is_object() && e.contains("first_index") && e["first_index"].is_number_integer(), p,
            "every shard entry needs an integer 'first_index'");
      entries[e["first_index"].get<int64_t>() / run.shard_size] = e;
    }
    generated_all += j.value("generated", int64_t{0});
    el_max = std::max(el_max, j.value("elapsed_s", 0.0));
  }
  check(static_cast<int64_t>(entries.size()) == nshards, dir,
        "the ranks' parts list " + std::to_string(entries.size()) + " shards, expected " +
            std::to_string(nshards));
  // The summary over all shards, read back (each rank only saw its own).
  for (const auto& [k, e] : entries) {
    const auto name = e.at("file").get<std::string>();
    check(name == ShardSetWriter::shard_name(k), dir,
          "a rank's part names shard " + name + " for shard " + std::to_string(k));
    ShardReader r((sfs::path(dir) / name).string());
    check(r.size() == e.at("samples").get<int64_t>() && r.info().options_json == prov, name,
          "does not match its rank's part (re-run that rank)");
    std::vector<Sample> samples;
    for (int64_t i = 0; i < r.size(); ++i) samples.push_back(r.read(i));
    stats.add(world, opts, samples);
    set.keep(r.size(), {{"first_index", e.at("first_index")}});
  }
  set.finish();
  write_synth_summary(dir, opts, run, stats, generated_all, el_max,
                      std::to_string(run.world) + " ranks x " + std::to_string(threads) +
                          " threads; time of the slowest rank",
                      log);
}

}  // namespace hgf::data
