#include "hand/procedural.hpp"

#include <ATen/ATen.h>

#include <cmath>
#include <map>
#include <numbers>

#include "core/error.hpp"

namespace hgf::hand {

namespace {

constexpr double kPi = std::numbers::pi;
constexpr int kA = 6, kB = 4, kC = 16;  // palm lattice: length (x), thickness (y), width (z)
constexpr int kRing = 12;               // vertices per finger ring (boundary of a 3x3 patch)

struct V3 {
  double x = 0, y = 0, z = 0;
};
V3 operator+(V3 a, V3 b) {
  return {a.x + b.x, a.y + b.y, a.z + b.z};
}
V3 operator-(V3 a, V3 b) {
  return {a.x - b.x, a.y - b.y, a.z - b.z};
}
V3 operator*(double s, V3 a) {
  return {s * a.x, s * a.y, s * a.z};
}
double dot(V3 a, V3 b) {
  return a.x * b.x + a.y * b.y + a.z * b.z;
}
V3 cross(V3 a, V3 b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
V3 unit(V3 a) {
  return (1.0 / std::sqrt(dot(a, a))) * a;
}

// A finger in MANO order terms: its three joints, region block, and generator constants.
struct FingerSpec {
  const char* name;
  std::array<int64_t, 3> joints;  // MANO joint ids, proximal -> distal
  int64_t region0;                // first of its three A-MANO regions
  int shape_index;                // β index of its length
  std::array<double, 3> bones;    // bone lengths (m), proximal -> distal
  double radius;                  // base radius (m)
  double spread;                  // z component of the direction before normalisation
  bool thumb;
};

// Fingers in the order their tubes are built: index, middle, ring, little, thumb.
const std::array<FingerSpec, 5> kFingers = {{
    {"index", {1, 2, 3}, 3, 4, {0.046, 0.027, 0.021}, 0.0094, 0.10, false},
    {"middle", {4, 5, 6}, 6, 5, {0.050, 0.031, 0.022}, 0.0097, 0.02, false},
    {"ring", {10, 11, 12}, 9, 6, {0.047, 0.029, 0.021}, 0.0091, -0.06, false},
    {"little", {7, 8, 9}, 12, 7, {0.037, 0.022, 0.019}, 0.0080, -0.15, false},
    {"thumb", {13, 14, 15}, 0, 3, {0.040, 0.032, 0.028}, 0.0108, 0.0, true},
}};

// Rings along each tube as (bone, fraction of the bone); a fraction of 1 sits on a joint.
const std::vector<std::pair<int, double>> kFingerRings = {{0, 0.35}, {0, 0.7},  {0, 1.0}, {1, 0.5},
                                                          {1, 1.0},  {2, 0.45}, {2, 0.85}};
const std::vector<std::pair<int, double>> kThumbRings = {{0, 0.5}, {0, 1.0},  {1, 0.5},
                                                         {1, 1.0}, {2, 0.45}, {2, 0.85}};

// Patch of 3x3 quads on one face of the palm lattice, where a tube is extruded.
struct Patch {
  int face;    // index into kFaces
  int u0, v0;  // lower corner in the face's (u, v) lattice coordinates
};
// Box faces as (fixed axis, fixed at max?, u axis, v axis) with u x v = outward normal.
struct Face {
  int axis;
  bool at_max;
  int u, v;
};
const std::array<Face, 6> kFaces = {{{0, false, 2, 1},   // x = 0, normal -x (wrist)
                                     {0, true, 1, 2},    // x = A, normal +x (knuckles)
                                     {1, false, 0, 2},   // y = 0, normal -y (dorsal)
                                     {1, true, 2, 0},    // y = B, normal +y (palmar)
                                     {2, false, 1, 0},   // z = 0, normal -z (ulnar)
                                     {2, true, 0, 1}}};  // z = C, normal +z (radial, thumb)
// Finger patches on the knuckle face (u = y lattice, v = z lattice) and the thumb's on the
// radial face (u = x lattice, v = y lattice), in kFingers order.
const std::array<Patch, 5> kPatches = {{{1, 0, 12}, {1, 0, 8}, {1, 0, 4}, {1, 0, 0}, {5, 1, 1}}};

struct Topology {
  std::map<std::array<int, 3>, int64_t> lattice_id;   // palm surface lattice point -> vertex
  std::vector<std::array<int, 3>> lattice_of;         // palm vertex -> lattice point
  std::array<std::array<int64_t, kRing>, 5> loops{};  // patch boundaries, CCW about the normal
  std::array<std::array<int64_t, 4>, 5> caps{};       // patch interiors (moved to the tips)
  std::array<std::vector<std::array<int64_t, kRing>>, 5> rings;  // tube rings
  std::vector<std::array<int64_t, 3>> faces;
  int64_t num_vertices = 0;
};

int lat_size(int axis) {
  return axis == 0 ? kA : (axis == 1 ? kB : kC);
}

std::array<int, 3> face_point(const Face& f, int u, int v) {
  std::array<int, 3> p{};
  p[static_cast<size_t>(f.axis)] = f.at_max ? lat_size(f.axis) : 0;
  p[static_cast<size_t>(f.u)] = u;
  p[static_cast<size_t>(f.v)] = v;
  return p;
}

const Topology& topology() {
  static const Topology topo = [] {
    Topology t;
    for (int i = 0; i <= kA; ++i)
      for (int j = 0; j <= kB; ++j)
        for (int k = 0; k <= kC; ++k) {
          if (i != 0 && i != kA && j != 0 && j != kB && k != 0 && k != kC) continue;
          t.lattice_id[{i, j, k}] = static_cast<int64_t>(t.lattice_of.size());
          t.lattice_of.push_back({i, j, k});
        }
    int64_t next = static_cast<int64_t>(t.lattice_of.size());
    auto id = [&](const std::array<int, 3>& p) { return t.lattice_id.at(p); };

    // Patch loops and interiors; quads inside patches are not part of the palm surface.
    std::map<std::array<int64_t, 4>, int> patch_quad;  // quad -> finger
    std::array<std::vector<std::array<int64_t, 4>>, 5> patch_quads;
    for (int f = 0; f < 5; ++f) {
      const Patch& p = kPatches[static_cast<size_t>(f)];
      const Face& fc = kFaces[static_cast<size_t>(p.face)];
      std::vector<std::pair<int, int>> uv;
      for (int s = 0; s < 3; ++s) uv.push_back({p.u0 + s, p.v0});
      for (int s = 0; s < 3; ++s) uv.push_back({p.u0 + 3, p.v0 + s});
      for (int s = 0; s < 3; ++s) uv.push_back({p.u0 + 3 - s, p.v0 + 3});
      for (int s = 0; s < 3; ++s) uv.push_back({p.u0, p.v0 + 3 - s});
      for (int s = 0; s < kRing; ++s)
        t.loops[static_cast<size_t>(f)][static_cast<size_t>(s)] =
            id(face_point(fc, uv[static_cast<size_t>(s)].first, uv[static_cast<size_t>(s)].second));
      int c = 0;
      for (int dv = 1; dv <= 2; ++dv)
        for (int du = 1; du <= 2; ++du)
          t.caps[static_cast<size_t>(f)][static_cast<size_t>(c++)] =
              id(face_point(fc, p.u0 + du, p.v0 + dv));
      for (int du = 0; du < 3; ++du)
        for (int dv = 0; dv < 3; ++dv) {
          const int u = p.u0 + du, v = p.v0 + dv;
          std::array<int64_t, 4> q = {id(face_point(fc, u, v)), id(face_point(fc, u + 1, v)),
                                      id(face_point(fc, u + 1, v + 1)),
                                      id(face_point(fc, u, v + 1))};
          patch_quad[q] = f;
          patch_quads[static_cast<size_t>(f)].push_back(q);
        }
    }
    auto add_quad = [&](const std::array<int64_t, 4>& q) {
      t.faces.push_back({q[0], q[1], q[2]});
      t.faces.push_back({q[0], q[2], q[3]});
    };
    for (const Face& fc : kFaces) {
      for (int u = 0; u < lat_size(fc.u); ++u)
        for (int v = 0; v < lat_size(fc.v); ++v) {
          std::array<int64_t, 4> q = {id(face_point(fc, u, v)), id(face_point(fc, u + 1, v)),
                                      id(face_point(fc, u + 1, v + 1)),
                                      id(face_point(fc, u, v + 1))};
          if (!patch_quad.count(q)) add_quad(q);
        }
    }
    // Tubes: side quads between consecutive loops, then the patch quads as caps on the last ring.
    for (int f = 0; f < 5; ++f) {
      const auto& spec = kFingers[static_cast<size_t>(f)];
      const size_t n = spec.thumb ? kThumbRings.size() : kFingerRings.size();
      auto prev = t.loops[static_cast<size_t>(f)];
      for (size_t r = 0; r < n; ++r) {
        std::array<int64_t, kRing> ring{};
        for (auto& v : ring) v = next++;
        for (int s = 0; s < kRing; ++s) {
          const int s1 = (s + 1) % kRing;
          add_quad({prev[static_cast<size_t>(s)], prev[static_cast<size_t>(s1)],
                    ring[static_cast<size_t>(s1)], ring[static_cast<size_t>(s)]});
        }
        t.rings[static_cast<size_t>(f)].push_back(ring);
        prev = ring;
      }
      std::map<int64_t, int64_t> to_ring;
      for (int s = 0; s < kRing; ++s)
        to_ring[t.loops[static_cast<size_t>(f)][static_cast<size_t>(s)]] =
            prev[static_cast<size_t>(s)];
      for (auto q : patch_quads[static_cast<size_t>(f)]) {
        for (auto& v : q)
          if (to_ring.count(v)) v = to_ring[v];
        add_quad(q);
      }
    }
    t.num_vertices = next;
    return t;
  }();
  return topo;
}

struct Dims {
  double scale, palm_w, palm_l, palm_t, finger_r;
  std::array<double, 5> len;  // per kFingers entry
};

Dims dims(const std::array<double, 10>& b) {
  Dims d;
  d.scale = 1 + 0.06 * b[0];
  d.palm_w = 0.084 * (1 + 0.05 * b[1]);
  d.palm_l = 0.094 * (1 + 0.05 * b[2]);
  for (size_t f = 0; f < 5; ++f)
    d.len[f] = 1 + 0.06 * b[static_cast<size_t>(kFingers[f].shape_index)];
  d.finger_r = 1 + 0.08 * b[8];
  d.palm_t = 0.028 * (1 + 0.08 * b[9]);
  return d;
}

// Palm lattice point -> position: a box with a tapered width and a superellipse cross-section.
V3 palm_point(const std::array<int, 3>& p, const Dims& d) {
  const double fx = static_cast<double>(p[0]) / kA;
  const double x = d.palm_l * fx;
  const double hy = d.palm_t / 2, hz = d.palm_w / 2 * (0.82 + 0.18 * fx);
  double Y = -1 + 2.0 * p[1] / kB, Z = -1 + 2.0 * p[2] / kC;
  const double m = std::max(std::abs(Y), std::abs(Z));
  const double r = std::pow(std::pow(std::abs(Y), 4) + std::pow(std::abs(Z), 4), 0.25);
  if (r > 0) {
    Y *= m / r;
    Z *= m / r;
  }
  return {x, Y * hy, Z * hz};
}

struct Tube {
  V3 base, dir, U, V;  // (U, V, dir) right-handed; U is the palmar side of the cross-section
  std::array<double, 3> bones;
  double radius;
};

Tube tube(size_t f, const Dims& d) {
  const auto& s = kFingers[f];
  Tube t;
  const Patch& p = kPatches[f];
  if (!s.thumb) {
    const double z = (-1 + 2.0 * (p.v0 + 1.5) / kC) * d.palm_w / 2;
    t.base = {d.palm_l, 0.0, z};
    t.dir = unit({1.0, 0.0, s.spread});
    t.U = {0.0, 1.0, 0.0};
  } else {
    const double fx = (p.u0 + 1.5) / kA;
    t.base = {d.palm_l * fx, d.palm_t * (-0.5 + (p.v0 + 1.5) / kB),
              d.palm_w / 2 * (0.82 + 0.18 * fx)};
    t.dir = unit({0.75, 0.35, 1.0});
    const V3 x{1.0, 0.0, 0.0};
    t.U = unit(x - dot(x, t.dir) * t.dir);
  }
  t.V = cross(t.dir, t.U);
  for (size_t b = 0; b < 3; ++b) t.bones[b] = s.bones[b] * d.len[f];
  t.radius = s.radius * d.finger_r;
  return t;
}

// Position on a tube's cross-section at arc length s and ring angle index k.
V3 ring_point(const Tube& t, double s, double r, int k) {
  const double a = -0.75 * kPi + 2 * kPi * k / kRing;
  return t.base + s * t.dir + (0.9 * r * std::cos(a)) * t.U + (r * std::sin(a)) * t.V;
}

double arc(const Tube& t, int bone, double frac) {
  double s = 0;
  for (int b = 0; b < bone; ++b) s += t.bones[static_cast<size_t>(b)];
  return s + frac * t.bones[static_cast<size_t>(bone)];
}

double length(const Tube& t) {
  return t.bones[0] + t.bones[1] + t.bones[2];
}
double radius_at(const Tube& t, double s) {
  return t.radius * (1 - 0.22 * s / length(t));
}

const std::vector<std::pair<int, double>>& rings_of(size_t f) {
  return kFingers[f].thumb ? kThumbRings : kFingerRings;
}

std::vector<V3> build_vertices(const std::array<double, 10>& beta) {
  const Topology& topo = topology();
  const Dims d = dims(beta);
  std::vector<V3> v(static_cast<size_t>(topo.num_vertices));
  for (size_t i = 0; i < topo.lattice_of.size(); ++i) v[i] = palm_point(topo.lattice_of[i], d);
  for (size_t f = 0; f < 5; ++f) {
    const Tube t = tube(f, d);
    for (int k = 0; k < kRing; ++k)
      v[static_cast<size_t>(topo.loops[f][static_cast<size_t>(k)])] = ring_point(t, 0, t.radius, k);
    const auto& rs = rings_of(f);
    for (size_t r = 0; r < rs.size(); ++r) {
      const double s = arc(t, rs[r].first, rs[r].second);
      for (int k = 0; k < kRing; ++k)
        v[static_cast<size_t>(topo.rings[f][r][static_cast<size_t>(k)])] =
            ring_point(t, s, radius_at(t, s), k);
    }
    // Cap: the patch interior as a small dome at the tip, in the patch's (u, v) layout.
    const double L = length(t), rt = radius_at(t, L);
    const std::array<std::pair<double, double>, 4> offs = {{{-1, -1}, {1, -1}, {-1, 1}, {1, 1}}};
    for (size_t c = 0; c < 4; ++c)
      v[static_cast<size_t>(topo.caps[f][c])] = t.base + (L - 0.15 * rt) * t.dir +
                                                (0.4 * rt * offs[c].first) * t.U +
                                                (0.4 * rt * offs[c].second) * t.V;
  }
  for (auto& p : v) p = dims(beta).scale * p;
  return v;
}

at::Tensor to_tensor(const std::vector<V3>& v) {
  auto out = at::empty({static_cast<int64_t>(v.size()), 3}, at::TensorOptions().dtype(at::kDouble));
  auto a = out.accessor<double, 2>();
  for (size_t i = 0; i < v.size(); ++i) {
    a[static_cast<int64_t>(i)][0] = v[i].x;
    a[static_cast<int64_t>(i)][1] = v[i].y;
    a[static_cast<int64_t>(i)][2] = v[i].z;
  }
  return out;
}

LbsData build_data() {
  const Topology& topo = topology();
  check(topo.num_vertices == kNumVerts, "ProceduralHand",
        "generator produced " + std::to_string(topo.num_vertices) + " vertices, expected 778");
  const auto f64 = at::TensorOptions().dtype(at::kDouble);
  LbsData d;
  d.v_template = procedural_rest_vertices({});
  // Shape blend shapes: the generator is linear in each β_k, so central differences are exact.
  d.shapedirs = at::zeros({kNumVerts, 3, kShapeDim}, f64);
  for (int64_t k = 0; k < kShapeDim; ++k) {
    std::array<double, 10> bp{}, bm{};
    bp[static_cast<size_t>(k)] = 1;
    bm[static_cast<size_t>(k)] = -1;
    d.shapedirs.select(2, k).copy_((procedural_rest_vertices(bp) - procedural_rest_vertices(bm)) /
                                   2);
  }
  d.posedirs = at::zeros({kNumVerts, 3, 135}, f64);
  d.parents = {-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14};
  d.J_regressor = at::zeros({kNumJoints, kNumVerts}, f64);
  d.weights = at::zeros({kNumVerts, kNumJoints}, f64);
  d.regions = at::full({kNumVerts}, 16, at::TensorOptions().dtype(at::kLong));
  auto J = d.J_regressor.accessor<double, 2>();
  auto W = d.weights.accessor<double, 2>();
  auto R = d.regions.accessor<int64_t, 1>();

  // Palm: rigid on the wrist; its palmar face (y = B, outside the patches) is region 15.
  int64_t wrist_n = 0;
  for (size_t i = 0; i < topo.lattice_of.size(); ++i) {
    const auto& p = topo.lattice_of[i];
    W[static_cast<int64_t>(i)][0] = 1;
    if (p[1] == kB) R[static_cast<int64_t>(i)] = 15;
    if (p[0] == 0) ++wrist_n;
  }
  for (size_t i = 0; i < topo.lattice_of.size(); ++i)
    if (topo.lattice_of[i][0] == 0)
      J[0][static_cast<int64_t>(i)] = 1.0 / static_cast<double>(wrist_n);

  for (size_t f = 0; f < 5; ++f) {
    const auto& s = kFingers[f];
    const auto& ch = s.joints;
    for (const int64_t v : topo.loops[f]) {  // the base ring sits on the first joint
      W[v][0] = 0.5;
      W[v][ch[0]] = 0.5;
      R[v] = 16;
      J[ch[0]][v] = 1.0 / kRing;
    }
    const auto& rs = rings_of(f);
    for (size_t r = 0; r < rs.size(); ++r) {
      const auto [bone, frac] = rs[r];
      for (const int64_t v : topo.rings[f][r]) {
        R[v] = s.region0 + bone;
        if (frac >= 1.0 && bone < 2) {
          W[v][ch[static_cast<size_t>(bone)]] = 0.5;
          W[v][ch[static_cast<size_t>(bone) + 1]] = 0.5;
          J[ch[static_cast<size_t>(bone) + 1]][v] = 1.0 / kRing;
        } else if (frac > 0.75 && bone < 2) {
          const double wn = 0.5 * (frac - 0.75) / 0.25;
          W[v][ch[static_cast<size_t>(bone)]] = 1 - wn;
          W[v][ch[static_cast<size_t>(bone) + 1]] = wn;
        } else {
          W[v][ch[static_cast<size_t>(bone)]] = 1;
        }
      }
    }
    for (const int64_t v : topo.caps[f]) {
      W[v][0] = 0;
      W[v][ch[2]] = 1;
      R[v] = s.region0 + 2;
    }
  }
  auto faces =
      at::empty({static_cast<int64_t>(topo.faces.size()), 3}, at::TensorOptions().dtype(at::kLong));
  auto F = faces.accessor<int64_t, 2>();
  for (size_t i = 0; i < topo.faces.size(); ++i)
    for (size_t k = 0; k < 3; ++k)
      F[static_cast<int64_t>(i)][static_cast<int64_t>(k)] = topo.faces[i][k];
  d.faces = faces;
  d.hands_components = at::eye(kPoseDim, f64);  // no PCA prior: components = raw axis-angle
  d.hands_mean = at::zeros({kPoseDim}, f64);
  // Fingertips (thumb..little): the palmar-distal cap vertex of each tube.
  const std::array<size_t, 5> tip_order = {4, 0, 1, 2, 3};
  for (size_t k = 0; k < 5; ++k) d.fingertips[k] = topo.caps[tip_order[k]][1];
  return d;
}

}  // namespace

at::Tensor procedural_rest_vertices(const std::array<double, 10>& beta) {
  return to_tensor(build_vertices(beta));
}

ProceduralHand::ProceduralHand(HandOptions opts) : HandModel(build_data(), opts) {}

at::Tensor ProceduralHand::pose_limits() {
  // Fingers flex about +z (towards the palm, +y); abduction about y; a little twist about x.
  auto lim = at::zeros({kPoseDim, 2}, at::TensorOptions().dtype(at::kDouble));
  auto set = [&](int64_t joint, std::array<double, 6> v) {
    for (int64_t c = 0; c < 3; ++c) {
      lim[(joint - 1) * 3 + c][0] = v[static_cast<size_t>(2 * c)];
      lim[(joint - 1) * 3 + c][1] = v[static_cast<size_t>(2 * c + 1)];
    }
  };
  for (const auto& f : kFingers) {
    if (f.thumb) continue;
    set(f.joints[0], {-0.15, 0.15, -0.35, 0.35, -0.35, 1.6});  // MCP
    set(f.joints[1], {-0.05, 0.05, -0.05, 0.05, 0.0, 1.9});    // PIP
    set(f.joints[2], {-0.05, 0.05, -0.05, 0.05, 0.0, 1.3});    // DIP
  }
  set(13, {-0.6, 0.9, -0.6, 0.6, -0.3, 0.9});  // thumb CMC
  set(14, {-0.3, 0.9, -0.2, 0.2, -0.2, 0.9});  // thumb MCP
  set(15, {-0.2, 1.1, -0.1, 0.1, -0.2, 1.1});  // thumb IP
  return lim;
}

at::Tensor ProceduralHand::random_pose(int64_t B, c10::optional<at::Generator> gen) {
  const auto lim = pose_limits();
  const auto u = at::rand({B, kPoseDim}, gen, at::TensorOptions().dtype(at::kDouble));
  return lim.select(1, 0) + u * (lim.select(1, 1) - lim.select(1, 0));
}

at::Tensor ProceduralHand::named_pose(const std::string& name) {
  auto p = at::zeros({15, 3}, at::TensorOptions().dtype(at::kDouble));
  // The thumb's own flexion axis (across the palm), in the canonical frame.
  const V3 td = unit({0.75, 0.35, 1.0});
  const V3 tax = unit(cross(td, {0.0, 1.0, 0.0}));
  // Positive angles about tax turn the thumb towards the palm (+y).
  auto thumb = [&](int64_t joint, double a) {
    p[joint - 1][0] = a * tax.x;
    p[joint - 1][1] = a * tax.y;
    p[joint - 1][2] = a * tax.z;
  };
  auto set = [&](int64_t joint, V3 aa) {
    p[joint - 1][0] = aa.x;
    p[joint - 1][1] = aa.y;
    p[joint - 1][2] = aa.z;
  };
  auto flex = [&](int64_t joint, double a) { p[joint - 1][2] = a; };
  if (name == "flat") {
  } else if (name == "fist") {
    for (const auto& f : kFingers) {
      if (f.thumb) continue;
      flex(f.joints[0], 1.45);
      flex(f.joints[1], 1.7);
      flex(f.joints[2], 1.1);
    }
    thumb(13, 0.5);
    thumb(14, 0.6);
    thumb(15, 0.7);
  } else if (name == "pinch") {
    flex(1, 0.75);
    flex(2, 0.85);
    flex(3, 0.45);
    for (int64_t j : {4, 7, 10}) flex(j, 1.2);
    for (int64_t j : {5, 8, 11}) flex(j, 1.4);
    for (int64_t j : {6, 9, 12}) flex(j, 0.9);
    // Thumb CMC: the rotation taking the rest thumb direction onto the index fingertip, seen
    // from the CMC joint (positions of the default shape); MCP and IP slightly flexed.
    const V3 target = unit({0.076, 0.071, -0.003});
    const V3 ax = cross(td, target);
    const double ang = std::atan2(std::sqrt(dot(ax, ax)), dot(td, target));
    set(13, ang * unit(ax));
    thumb(14, 0.15);
    thumb(15, 0.15);
  } else {
    throw Error("pose '" + name + "': unknown named pose (expected flat, fist or pinch)");
  }
  return p.reshape({kPoseDim});
}

}  // namespace hgf::hand
