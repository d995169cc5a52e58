#include "sim/simulator.hpp"

#include <mujoco/mujoco.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstring>
#include <map>
#include <numbers>
#include <sstream>
#include <thread>

#include "core/error.hpp"
#include "core/names.hpp"
#include "core/parallel.hpp"
#include "core/progress.hpp"
#include "core/rng.hpp"
#include "labels/raycast.hpp"

namespace hgf::sim {

namespace {

constexpr double kPi = std::numbers::pi;

std::string num(double v) {
  std::ostringstream s;
  s.precision(17);
  s << v;
  return s.str();
}

std::string vec(std::initializer_list<double> v) {
  std::string out;
  for (double x : v) out += (out.empty() ? "" : " ") + num(x);
  return out;
}

// Minimum-jerk profile s(0) = 0, s(1) = 1 with zero velocity and acceleration at both ends.
double min_jerk(double u) {
  u = std::clamp(u, 0.0, 1.0);
  return u * u * u * (10 - 15 * u + 6 * u * u);
}

}  // namespace

namespace {
constexpr NameTable<Outcome, kNumOutcomes> kOutcomes = {{{"success", Outcome::Success},
                                                         {"collision", Outcome::Collision},
                                                         {"missed", Outcome::Missed},
                                                         {"slipped", Outcome::Slipped},
                                                         {"ejected", Outcome::Ejected},
                                                         {"unstable", Outcome::Unstable}}};
}  // namespace

const char* outcome_name(Outcome o) {
  return name_of(o, kOutcomes);
}

void check_rigid(const Eigen::Matrix4d& T, const std::string& where) {
  check(T.allFinite(), where, "pose has non-finite entries");
  const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
  const double orth = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  check(orth < 1e-4 && R.determinant() > 0, where,
        "not a rigid transform (rotation block not orthonormal with det +1; max |RᵀR − I| = " +
            num(orth) + ")");
  check((T.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() < 1e-9, where,
        "last row of the pose must be (0, 0, 0, 1)");
}

// --- objects ------------------------------------------------------------------------------

SimObject SimObject::from_primitive(const labels::Primitive& p) {
  SimObject o;
  o.name = p.describe();
  o.primitive = p;
  for (int k = 0; k < 3; ++k)
    check(std::isfinite(p.dims[k]), "primitive " + o.name, "dimensions must be finite");
  const bool sphere = p.kind == labels::Primitive::Kind::Sphere;
  const bool two = p.kind != labels::Primitive::Kind::Box && !sphere;
  for (int k = 0; k < (sphere ? 1 : two ? 2 : 3); ++k)
    check(p.dims[k] >= 5e-4 && p.dims[k] <= 2.0, "primitive " + o.name,
          "dimension " + std::to_string(k) + " must be in [0.5 mm, 2 m], got " + num(p.dims[k]));
  o.mesh = p.mesh();
  return o;
}

SimObject SimObject::from_mesh(labels::TriMesh mesh, const std::string& name) {
  SimObject o;
  o.name = name;
  o.mesh = std::move(mesh);
  return o;
}

bool SimObject::uses_convex_hull() const {
  return !primitive || primitive->kind == labels::Primitive::Kind::Torus;
}

void SimObject::validate(const std::string& where) const {
  check(mesh.vertices.rows() >= 4 && mesh.faces.rows() >= 4, where,
        "the object mesh needs at least 4 vertices and 4 triangles");
  check(mesh.vertices.allFinite(), where, "the object mesh has non-finite vertices");
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f)
    for (int k = 0; k < 3; ++k)
      check(mesh.faces(f, k) >= 0 && mesh.faces(f, k) < mesh.vertices.rows(), where,
            "triangle " + std::to_string(f) + " indexes a vertex out of range");
  const Eigen::Vector3d ext =
      mesh.vertices.colwise().maxCoeff() - mesh.vertices.colwise().minCoeff();
  check(ext.maxCoeff() >= 1e-3 && ext.maxCoeff() <= 2.0, where,
        "object extent " + num(ext.maxCoeff()) + " m is outside [1 mm, 2 m] (check --scale)");
  check(ext.minCoeff() >= 1e-5, where, "the object is flat (extent below 0.01 mm along an axis)");
  // An open or inconsistently oriented scan is fine for MuJoCo, which collides (and weighs) the
  // convex hull of the vertices; `is_closed` tells callers whether `convexity` means anything.
}

bool is_closed(const labels::TriMesh& mesh) {
  if (mesh.vertices.rows() < 4 || mesh.faces.rows() < 4) return false;
  // Vertices welded by position (meshes with per-face normals repeat them), then every directed
  // edge exactly once and its reverse exactly once: no holes, consistent winding.
  std::map<std::array<int64_t, 3>, int> weld;
  std::vector<int> id(static_cast<size_t>(mesh.vertices.rows()));
  for (Eigen::Index v = 0; v < mesh.vertices.rows(); ++v) {
    std::array<int64_t, 3> key{};
    for (int a = 0; a < 3; ++a)
      key[static_cast<size_t>(a)] = std::llround(mesh.vertices(v, a) * 1e7);
    id[static_cast<size_t>(v)] = weld.emplace(key, static_cast<int>(weld.size())).first->second;
  }
  std::map<std::pair<int, int>, int> edges;
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f)
    for (int k = 0; k < 3; ++k)
      ++edges[{id[static_cast<size_t>(mesh.faces(f, k))],
               id[static_cast<size_t>(mesh.faces(f, (k + 1) % 3))]}];
  for (const auto& [e, n] : edges) {
    const auto rev = edges.find({e.second, e.first});
    if (n != 1 || rev == edges.end() || rev->second != 1) return false;
  }
  const Eigen::Vector3d ext =
      mesh.vertices.colwise().maxCoeff() - mesh.vertices.colwise().minCoeff();
  const double vol = mesh.volume();
  return std::isfinite(vol) && vol > 1e-3 * ext.prod();
}

double convexity(const labels::TriMesh& mesh, int chords) {
  // Area-weighted surface samples, skipping degenerate triangles.
  std::vector<double> cdf;
  std::vector<Eigen::Index> tri;
  std::vector<Eigen::Vector3d> normal;
  double total = 0;
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f) {
    const Eigen::Vector3d a = mesh.vertices.row(mesh.faces(f, 0)),
                          b = mesh.vertices.row(mesh.faces(f, 1)),
                          c = mesh.vertices.row(mesh.faces(f, 2));
    const Eigen::Vector3d cr = (b - a).cross(c - a);
    const double area = 0.5 * cr.norm();
    if (!(area > 0)) continue;
    total += area;
    cdf.push_back(total);
    tri.push_back(f);
    normal.push_back(cr.normalized());
  }
  if (tri.empty()) return 0;
  const labels::RayCaster caster(mesh);
  Rng rng = Rng::of(0, stream::kSimSurface, 0);  // the same points for a mesh every time
  size_t last = 0;                               // the triangle of the latest sample
  auto sample = [&] {
    const double u = rng.uniform() * total;
    const size_t i = static_cast<size_t>(std::lower_bound(cdf.begin(), cdf.end(), u) - cdf.begin());
    last = std::min(i, tri.size() - 1);
    const Eigen::Index f = tri[last];
    double r1 = rng.uniform(), r2 = rng.uniform();
    if (r1 + r2 > 1) r1 = 1 - r1, r2 = 1 - r2;
    const Eigen::Vector3d a = mesh.vertices.row(mesh.faces(f, 0)),
                          b = mesh.vertices.row(mesh.faces(f, 1)),
                          c = mesh.vertices.row(mesh.faces(f, 2));
    return Eigen::Vector3d(a + r1 * (b - a) + r2 * (c - a));
  };
  int inside = 0;
  for (int k = 0; k < chords; ++k) {
    const Eigen::Vector3d a = sample();
    const Eigen::Vector3d na = normal[last];
    const Eigen::Vector3d b = sample();
    // A chord within the plane of its first point's face lies on the surface of a convex solid
    // (a ray-parity test is ambiguous there): it counts as inside.
    const bool on_face = std::abs(na.dot(b - a)) <= 1e-9 * std::max(1.0, (b - a).norm()) &&
                         na.dot(normal[last]) > 1 - 1e-9;
    inside += on_face || caster.inside(0.5 * (a + b));
  }
  return static_cast<double>(inside) / chords;
}

// --- the scene ----------------------------------------------------------------------------

struct Simulator::Impl {
  labels::Gripper gripper;
  SimOptions opt;
  std::string xml;
  mjModel* model = nullptr;
  int obj_body = -1, palm_body = -1, obj_geom = -1, palm_geom = -1, pad_l = -1, pad_r = -1;
  int obj_qadr = -1, palm_qadr = -1, palm_dadr = -1, fl_qadr = -1, fl_dadr = -1, mocap = -1;
  double stroke = 0;  // per finger, m

  ~Impl() {
    if (model) mj_deleteModel(model);
  }

  std::string build_xml(const SimObject& obj) const {
    const auto& g = gripper;
    const double mu = opt.friction;
    const std::string fr = vec({mu, opt.torsional_friction, 1e-4});
    std::ostringstream x;
    x << "<mujoco model=\"hgf_grasp_trial\">\n"
      << "  <compiler autolimits=\"true\" angle=\"radian\"/>\n"
      // Gravity acts on the object only, as an applied force, so one model serves every trial
      // and thread; the gripper follows a kinematic target through a weld.
      << "  <option timestep=\"" << num(opt.timestep)
      << "\" gravity=\"0 0 0\" cone=\"elliptic\" impratio=\"" << num(opt.impratio)
      << "\"/>\n"
      // MuJoCo's soft contacts are mass-normalised: a grip force on a light object (a 4 g card,
      // a 2 g marble) sinks the pads in by (1 − d)/d · F/(m k), centimetres at the default
      // impedance d = 0.9–0.95. d from 0.99 to 0.9999 within 1 mm keeps that below a millimetre.
      << "  <default><geom condim=\"4\" friction=\"" << fr
      << "\" solimp=\"0.99 0.9999 0.001\" solref=\"" << num(std::max(0.004, 2 * opt.timestep))
      << " 1\"/></default>\n";
    if (obj.uses_convex_hull()) {
      x << "  <asset><mesh name=\"object\" vertex=\"";
      for (Eigen::Index i = 0; i < obj.mesh.vertices.rows(); ++i)
        x << (i ? " " : "") << num(obj.mesh.vertices(i, 0)) << " " << num(obj.mesh.vertices(i, 1))
          << " " << num(obj.mesh.vertices(i, 2));
      x << "\"/></asset>\n";
    }
    const std::string mass =
        opt.mass > 0 ? "mass=\"" + num(opt.mass) + "\"" : "density=\"" + num(opt.density) + "\"";
    x << "  <worldbody>\n    <body name=\"object\">\n      <freejoint name=\"object\"/>\n"
      << "      <geom name=\"object\" " << mass << " ";
    using K = labels::Primitive::Kind;
    if (obj.uses_convex_hull()) {
      x << "type=\"mesh\" mesh=\"object\"";
    } else {
      const auto& d = obj.primitive->dims;
      switch (obj.primitive->kind) {
        case K::Box:
          x << "type=\"box\" size=\"" << vec({d.x() / 2, d.y() / 2, d.z() / 2}) << "\"";
          break;
        case K::Cylinder:
          x << "type=\"cylinder\" size=\"" << vec({d.x(), d.y() / 2}) << "\"";
          break;
        case K::Sphere:
          x << "type=\"sphere\" size=\"" << num(d.x()) << "\"";
          break;
        default:
          x << "type=\"capsule\" size=\"" << vec({d.x(), d.y() / 2}) << "\"";
      }
    }
    // The gripper in its frame G (labels/gripper.hpp): pads' inner faces at x = ±opening/2.
    const double zc = g.finger_tip_depth - g.finger_length / 2;
    const double zp = g.finger_tip_depth - g.finger_length - g.palm_size.z() / 2;
    const double damping = opt.grip_force / opt.closing_speed;
    x << "/>\n    </body>\n    <body name=\"target\" mocap=\"true\"/>\n"
      << "    <body name=\"palm\">\n      <freejoint name=\"palm\"/>\n"
      << "      <geom name=\"palm\" type=\"box\" pos=\"0 0 " << num(zp) << "\" size=\""
      << vec({g.palm_size.x() / 2, g.palm_size.y() / 2, g.palm_size.z() / 2}) << "\" mass=\""
      << num(opt.palm_mass) << "\"/>\n";
    for (int s : {-1, 1}) {
      const std::string side = s < 0 ? "l" : "r";
      x << "      <body name=\"finger_" << side << "\" pos=\""
        << vec({s * (g.max_opening / 2 + g.finger_thickness / 2), 0, zc}) << "\">\n"
        << "        <joint name=\"finger_" << side << "\" type=\"slide\" axis=\"" << -s
        << " 0 0\" range=\"0 " << num(g.max_opening / 2) << "\" damping=\"" << num(damping)
        << "\"/>\n"
        << "        <geom name=\"pad_" << side << "\" type=\"box\" size=\""
        << vec({g.finger_thickness / 2, g.finger_width / 2, g.finger_length / 2}) << "\" mass=\""
        << num(opt.finger_mass) << "\"/>\n      </body>\n";
    }
    x << "    </body>\n  </worldbody>\n"
      << "  <contact><exclude body1=\"finger_l\" body2=\"finger_r\"/></contact>\n"
      << "  <equality>\n    <weld body1=\"target\" body2=\"palm\" solref=\""
      << num(std::max(0.004, 2 * opt.timestep)) << " 1\"/>\n"
      << "    <joint joint1=\"finger_l\" joint2=\"finger_r\" solref=\""
      << num(std::max(0.004, 2 * opt.timestep)) << " 1\"/>\n  </equality>\n"
      << "  <actuator>\n    <motor name=\"finger_l\" joint=\"finger_l\" ctrlrange=\"0 235\"/>\n"
      << "    <motor name=\"finger_r\" joint=\"finger_r\" ctrlrange=\"0 235\"/>\n  </actuator>\n"
      << "</mujoco>\n";
    return x.str();
  }

  void load() {
    mjVFS* vfs = new mjVFS;
    mj_defaultVFS(vfs);
    const char* file = "hgf_grasp_trial.xml";
    check(mj_makeEmptyFileVFS(vfs, file, static_cast<int>(xml.size())) == 0, "simulator",
          "cannot create the in-memory scene file");
    const int i = mj_findFileVFS(vfs, file);
    std::memcpy(vfs->filedata[i], xml.data(), xml.size());
    char err[1024] = "";
    model = mj_loadXML(file, vfs, err, sizeof err);
    mj_deleteVFS(vfs);
    delete vfs;
    check(model != nullptr, "simulator", std::string("MuJoCo rejected the scene: ") + err);
    auto id = [&](int type, const char* name) {
      const int k = mj_name2id(model, type, name);
      check(k >= 0, "simulator", std::string("scene lacks ") + name);
      return k;
    };
    obj_body = id(mjOBJ_BODY, "object");
    palm_body = id(mjOBJ_BODY, "palm");
    obj_geom = id(mjOBJ_GEOM, "object");
    palm_geom = id(mjOBJ_GEOM, "palm");
    pad_l = id(mjOBJ_GEOM, "pad_l");
    pad_r = id(mjOBJ_GEOM, "pad_r");
    obj_qadr = model->jnt_qposadr[id(mjOBJ_JOINT, "object")];
    palm_qadr = model->jnt_qposadr[id(mjOBJ_JOINT, "palm")];
    palm_dadr = model->jnt_dofadr[id(mjOBJ_JOINT, "palm")];
    fl_qadr = model->jnt_qposadr[id(mjOBJ_JOINT, "finger_l")];
    fl_dadr = model->jnt_dofadr[id(mjOBJ_JOINT, "finger_l")];
    mocap = model->body_mocapid[id(mjOBJ_BODY, "target")];
    stroke = gripper.max_opening / 2;
  }
};

namespace {

Eigen::Isometry3d body_pose(const mjData* d, int body) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  const mjtNum* q = d->xquat + 4 * body;
  T.linear() = Eigen::Quaterniond(q[0], q[1], q[2], q[3]).normalized().toRotationMatrix();
  T.translation() =
      Eigen::Vector3d(d->xpos[3 * body], d->xpos[3 * body + 1], d->xpos[3 * body + 2]);
  return T;
}

void set_pose(mjtNum* pos, mjtNum* quat, const Eigen::Isometry3d& T) {
  const Eigen::Quaterniond q(T.linear());
  for (int k = 0; k < 3; ++k) pos[k] = T.translation()[k];
  quat[0] = q.w(), quat[1] = q.x(), quat[2] = q.y(), quat[3] = q.z();
}

struct DataGuard {
  mjData* d;
  ~DataGuard() { mj_deleteData(d); }
};

}  // namespace

Simulator::Simulator(const labels::Gripper& gripper, const SimObject& object,
                     const SimOptions& options)
    : impl_(std::make_unique<Impl>()) {
  gripper.validate("gripper");
  validate(options, "simulation options");
  object.validate("object " + object.name);
  impl_->gripper = gripper;
  impl_->opt = options;
  impl_->xml = impl_->build_xml(object);
  impl_->load();
}

Simulator::~Simulator() = default;

const std::string& Simulator::mjcf() const {
  return impl_->xml;
}
double Simulator::object_mass() const {
  return impl_->model->body_mass[impl_->obj_body];
}
const SimOptions& Simulator::options() const {
  return impl_->opt;
}

TrialResult Simulator::run(const Eigen::Isometry3d& T_obj_grasp, uint64_t trial,
                           bool record) const {
  const Impl& s = *impl_;
  const SimOptions& o = s.opt;
  const mjModel* m = s.model;
  check_rigid(T_obj_grasp.matrix(), "grasp " + std::to_string(trial));
  // Within the tolerance of the grasp files (1e-4), projected onto SO(3).
  Eigen::Isometry3d T_start = T_obj_grasp;
  T_start.linear() = Eigen::Quaterniond(T_obj_grasp.linear()).normalized().toRotationMatrix();
  DataGuard guard{mj_makeData(m)};
  mjData* d = guard.d;
  check(d != nullptr, "simulator", "MuJoCo could not allocate its data");
  TrialResult r;

  // Start: object at the origin of O, gripper fully open at the grasp, at rest.
  d->qpos[s.obj_qadr + 3] = 1;
  set_pose(d->qpos + s.palm_qadr, d->qpos + s.palm_qadr + 3, T_start);
  set_pose(d->mocap_pos + 3 * s.mocap, d->mocap_quat + 4 * s.mocap, T_start);
  mj_forward(m, d);

  // MuJoCo resets the data by itself when the state blows up (NaN or huge accelerations, e.g.
  // a thin shell squeezed between stiff pads); a trial must not go on from the reset state. It
  // is the trial's outcome, not an error: one pathological contact must not abort a batch.
  auto step = [&] {
    mj_step(m, d);
    return d->warning[mjWARN_BADQACC].number == 0 && d->warning[mjWARN_BADQPOS].number == 0 &&
           d->warning[mjWARN_BADQVEL].number == 0;
  };
  auto unstable = [&] {
    r.outcome = Outcome::Unstable;
    r.time = d->time;
    return r;
  };
  auto opening = [&] { return s.gripper.max_opening - 2 * d->qpos[s.fl_qadr]; };
  auto snap = [&](const char* phase) {
    if (!record) return;
    r.frames.push_back(
        {phase, d->time, body_pose(d, s.palm_body), body_pose(d, s.obj_body), opening()});
  };
  // Pads touching the object (a contact within MuJoCo's margin, i.e. dist <= 0).
  auto touching = [&](bool& left, bool& right) {
    left = right = false;
    for (int c = 0; c < d->ncon; ++c) {
      const auto& k = d->contact[c];
      const int other = k.geom1 == s.obj_geom ? k.geom2 : k.geom2 == s.obj_geom ? k.geom1 : -1;
      if (other == s.pad_l) left = true;
      if (other == s.pad_r) right = true;
    }
  };
  snap("start");

  // 1. The open gripper must not intersect the object: no physics may hide a collision.
  for (int c = 0; c < d->ncon; ++c) {
    const auto& k = d->contact[c];
    const bool obj = k.geom1 == s.obj_geom || k.geom2 == s.obj_geom;
    if (obj) r.penetration = std::max(r.penetration, -k.dist);
  }
  if (r.penetration > o.collision_tolerance) {
    r.outcome = Outcome::Collision;
    return r;
  }

  // Object velocity relative to the palm (at the object's origin), world frame.
  auto relative_velocity = [&] {
    mjtNum vo[6], vp[6];
    mj_objectVelocity(m, d, mjOBJ_XBODY, s.obj_body, vo, 0);  // at the frame origins
    mj_objectVelocity(m, d, mjOBJ_XBODY, s.palm_body, vp, 0);
    const Eigen::Vector3d w(vp[0], vp[1], vp[2]), v(vp[3], vp[4], vp[5]);
    const Eigen::Vector3d po(d->xpos + 3 * s.obj_body), pp(d->xpos + 3 * s.palm_body);
    return Eigen::Vector3d(Eigen::Vector3d(vo[3], vo[4], vo[5]) - (v + w.cross(po - pp)));
  };
  // Leaving the grip fast and not along gravity: flung or squeezed out (`ejected`); slowly, or
  // falling out along gravity, is `slipped`.
  auto flung = [&](const Eigen::Vector3d& v) {
    const double speed = v.norm();
    return speed > o.eject_speed && -v.z() < 0.7 * speed;
  };

  // Gripped: both pads touched the object within the last loss_time (contacts chatter: a pad
  // pressed on a surface can report no contact for a step or two).
  double last_l = -1e9, last_r = -1e9;
  auto gripped = [&] {
    bool left = false, right = false;
    touching(left, right);
    if (left) last_l = d->time;
    if (right) last_r = d->time;
    return d->time - last_l <= o.loss_time && d->time - last_r <= o.loss_time;
  };

  // 2. Close under force control until the fingers stall (or meet).
  d->ctrl[0] = d->ctrl[1] = o.grip_force;
  double stall_since = 0, window_q = 0, touched_both_at = -1, lost_at = -1;  // s, m
  Eigen::Vector3d lost_velocity = Eigen::Vector3d::Zero();
  bool held_now = false;
  while (d->time < o.close_time) {
    if (!step()) return unstable();
    held_now = gripped();
    if (held_now) {
      touched_both_at = d->time;
      lost_at = -1;
    } else if (touched_both_at >= 0 && lost_at < 0) {
      lost_at = d->time;
      lost_velocity = relative_velocity();
    }
    if (d->qpos[s.fl_qadr] >= s.stroke - 1e-4) break;  // closed on nothing
    // Stalled: the finger moved less than stall_speed * stall_time over the last window (a
    // displacement test, so contact vibration does not count as motion).
    if (d->time - stall_since >= std::max(o.stall_time, m->opt.timestep)) {
      const double q = d->qpos[s.fl_qadr];
      if (d->time > 0.05 && std::abs(q - window_q) < o.stall_speed * o.stall_time) break;
      stall_since = d->time;
      window_q = q;
    }
  }
  r.width = opening();
  snap("closed");
  if (!held_now) {
    // Lost while closing (it was between both pads), flung away by one finger, or never
    // between both pads.
    const bool held = touched_both_at >= 0 && lost_at >= 0;
    if (held) {
      r.outcome = flung(lost_velocity) ? Outcome::Ejected : Outcome::Slipped;
      r.time = lost_at;
    } else {
      r.outcome = flung(relative_velocity()) ? Outcome::Ejected : Outcome::Missed;
      r.time = d->time;
    }
    return r;
  }
  const Eigen::Isometry3d T_hold = body_pose(d, s.palm_body).inverse() * body_pose(d, s.obj_body);

  // 3. Gravity on, settle, lift, shake, hold: the target moves, the weld drags the gripper.
  const double weight = s.model->body_mass[s.obj_body] * o.gravity;
  d->xfrc_applied[6 * s.obj_body + 2] = -weight;
  const Eigen::Isometry3d T0 = T_start;
  const double t0 = d->time, period = 1.0 / o.shake_frequency;
  const double t_lift = t0 + o.settle_time, t_shake = t_lift + o.lift_time;
  const double t_hold = t_shake + 6 * period, t_end = t_hold + o.hold_time;
  // The shake order and signs come from the trial's seed: axes 0-2 translate along world
  // x, y, z; axes 3-5 rotate about the gripper's x, y, z at the TCP.
  std::array<int, 6> order = {0, 1, 2, 3, 4, 5};
  std::array<double, 6> sign{};
  Rng rng = Rng::of(o.seed, stream::kSimTrial, static_cast<uint64_t>(trial));
  for (int i = 5; i > 0; --i) std::swap(order[i], order[rng.integer(i + 1)]);
  for (auto& v : sign) v = rng.uniform() < 0.5 ? -1.0 : 1.0;
  auto target = [&](double t) {
    Eigen::Isometry3d T = T0;
    T.translation().z() += o.lift_height * min_jerk((t - t_lift) / o.lift_time);
    if (t >= t_shake && t < t_hold) {
      const int seg = std::min(5, static_cast<int>((t - t_shake) / period));
      const double u = (t - t_shake - seg * period) / period;
      const int axis = order[static_cast<size_t>(seg)];
      // sin(2πu) − ½ sin(4πu), scaled to a unit peak: zero offset, speed and acceleration at
      // both ends of every segment, so the target never jumps in velocity between axes.
      const double a = sign[static_cast<size_t>(seg)] *
                       (std::sin(2 * kPi * u) - 0.5 * std::sin(4 * kPi * u)) / 1.2990381056766580;
      if (axis < 3) {
        T.translation()[axis] += o.shake_amplitude * a;
      } else {
        T.linear() =
            T.linear() * Eigen::AngleAxisd(o.shake_angle * a, Eigen::Vector3d::Unit(axis - 3))
                             .toRotationMatrix();
      }
    }
    return T;
  };
  struct Mark {
    double t;
    const char* phase;
    bool done;
  };
  std::array<Mark, 5> marks = {Mark{t_lift, "settled", false},
                               {t_lift + o.lift_time / 2, "lifting", false},
                               {t_shake, "lifted", false},
                               {t_shake + 3 * period, "shaking", false},
                               {t_hold, "shaken", false}};
  while (d->time < t_end) {
    const Eigen::Isometry3d T = target(d->time + m->opt.timestep);
    set_pose(d->mocap_pos + 3 * s.mocap, d->mocap_quat + 4 * s.mocap, T);
    if (!step()) return unstable();
    for (auto& mk : marks)
      if (!mk.done && d->time >= mk.t) {
        mk.done = true;
        snap(mk.phase);
      }
    if (gripped()) continue;
    {
      // Lost since the first of the two pads let go.
      r.outcome = flung(relative_velocity()) ? Outcome::Ejected : Outcome::Slipped;
      r.time = std::min(last_l, last_r);
      r.final_offset =
          ((body_pose(d, s.palm_body).inverse() * body_pose(d, s.obj_body)).translation() -
           T_hold.translation())
              .norm();
      snap("lost");
      return r;
    }
  }
  r.time = d->time;
  r.final_offset = ((body_pose(d, s.palm_body).inverse() * body_pose(d, s.obj_body)).translation() -
                    T_hold.translation())
                       .norm();
  r.outcome = gripped() && r.final_offset < o.success_offset ? Outcome::Success : Outcome::Slipped;
  snap("end");
  return r;
}

std::vector<TrialResult> Simulator::run_all(const std::vector<Eigen::Isometry3d>& grasps,
                                            int threads, Progress* progress) const {
  std::vector<TrialResult> out(grasps.size());
  parallel_for_each(grasps.size(), threads, [&](size_t i) {
    out[i] = run(grasps[i], i);
    if (progress) progress->advance(1);
  });
  return out;
}

}  // namespace hgf::sim
