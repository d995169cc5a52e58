// Independent mesh checks used by the hand tests: edge manifoldness, orientation, volume,
// region connectivity and brute-force triangle-triangle intersection.
#pragma once

#include <ATen/ATen.h>

#include <array>
#include <map>
#include <set>
#include <vector>

namespace hgf::test {

struct Tri {
  std::array<std::array<double, 3>, 3> p;
};

inline std::vector<std::array<int64_t, 3>> face_list(const at::Tensor& faces) {
  std::vector<std::array<int64_t, 3>> out;
  const auto F = faces.contiguous().to(at::kLong);
  auto a = F.accessor<int64_t, 2>();
  for (int64_t i = 0; i < F.size(0); ++i) out.push_back({a[i][0], a[i][1], a[i][2]});
  return out;
}

// Every directed edge (a, b) appears once and its reverse (b, a) once: closed, 2-manifold along
// edges and consistently oriented.
inline bool closed_and_oriented(const std::vector<std::array<int64_t, 3>>& f) {
  std::map<std::pair<int64_t, int64_t>, int> directed;
  for (const auto& t : f)
    for (int k = 0; k < 3; ++k)
      ++directed[{t[static_cast<size_t>(k)], t[static_cast<size_t>((k + 1) % 3)]}];
  for (const auto& [e, n] : directed) {
    if (n != 1) return false;
    const auto it = directed.find({e.second, e.first});
    if (it == directed.end() || it->second != 1) return false;
  }
  return true;
}

// Signed volume by the divergence theorem: positive for outward-facing triangles.
inline double signed_volume(const at::Tensor& v, const std::vector<std::array<int64_t, 3>>& f) {
  const auto V = v.to(at::kDouble).contiguous();
  auto a = V.accessor<double, 2>();
  double vol = 0;
  for (const auto& t : f) {
    const auto* p0 = &a[t[0]][0];
    const auto* p1 = &a[t[1]][0];
    const auto* p2 = &a[t[2]][0];
    vol += (p0[0] * (p1[1] * p2[2] - p1[2] * p2[1]) - p0[1] * (p1[0] * p2[2] - p1[2] * p2[0]) +
            p0[2] * (p1[0] * p2[1] - p1[1] * p2[0])) /
           6.0;
  }
  return vol;
}

// Number of connected components of the vertices with label `r` (edges from faces).
inline int components(const std::vector<std::array<int64_t, 3>>& f, const at::Tensor& labels,
                      int64_t r) {
  const auto L = labels.to(at::kLong).contiguous();
  auto l = L.accessor<int64_t, 1>();
  const int64_t n = L.size(0);
  std::vector<int64_t> parent(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) parent[static_cast<size_t>(i)] = i;
  std::function<int64_t(int64_t)> find = [&](int64_t x) {
    while (parent[static_cast<size_t>(x)] != x)
      x = parent[static_cast<size_t>(x)] =
          parent[static_cast<size_t>(parent[static_cast<size_t>(x)])];
    return x;
  };
  for (const auto& t : f)
    for (int k = 0; k < 3; ++k) {
      const int64_t a = t[static_cast<size_t>(k)], b = t[static_cast<size_t>((k + 1) % 3)];
      if (l[a] == r && l[b] == r) parent[static_cast<size_t>(find(a))] = find(b);
    }
  std::set<int64_t> roots;
  for (int64_t i = 0; i < n; ++i)
    if (l[i] == r) roots.insert(find(i));
  return static_cast<int>(roots.size());
}

// Möller-style segment/triangle test: does segment pq cross the interior of triangle abc?
inline bool segment_hits_triangle(const double* p, const double* q, const double* a,
                                  const double* b, const double* c) {
  double e1[3], e2[3], d[3], s[3], h[3], qv[3];
  for (int i = 0; i < 3; ++i) {
    e1[i] = b[i] - a[i];
    e2[i] = c[i] - a[i];
    d[i] = q[i] - p[i];
    s[i] = p[i] - a[i];
  }
  h[0] = d[1] * e2[2] - d[2] * e2[1];
  h[1] = d[2] * e2[0] - d[0] * e2[2];
  h[2] = d[0] * e2[1] - d[1] * e2[0];
  const double det = e1[0] * h[0] + e1[1] * h[1] + e1[2] * h[2];
  if (std::abs(det) < 1e-18) return false;
  const double inv = 1 / det;
  const double u = inv * (s[0] * h[0] + s[1] * h[1] + s[2] * h[2]);
  if (u <= 1e-9 || u >= 1 - 1e-9) return false;
  qv[0] = s[1] * e1[2] - s[2] * e1[1];
  qv[1] = s[2] * e1[0] - s[0] * e1[2];
  qv[2] = s[0] * e1[1] - s[1] * e1[0];
  const double w = inv * (d[0] * qv[0] + d[1] * qv[1] + d[2] * qv[2]);
  if (w <= 1e-9 || u + w >= 1 - 1e-9) return false;
  const double t = inv * (e2[0] * qv[0] + e2[1] * qv[1] + e2[2] * qv[2]);
  return t > 1e-9 && t < 1 - 1e-9;
}

// Pairs of non-adjacent triangles that intersect (an edge of one crosses the other), brute force.
inline int64_t self_intersections(const at::Tensor& v,
                                  const std::vector<std::array<int64_t, 3>>& f) {
  const auto V = v.to(at::kDouble).contiguous();
  auto a = V.accessor<double, 2>();
  int64_t hits = 0;
  for (size_t i = 0; i < f.size(); ++i)
    for (size_t j = i + 1; j < f.size(); ++j) {
      bool shared = false;
      for (auto x : f[i])
        for (auto y : f[j]) shared = shared || x == y;
      if (shared) continue;
      bool hit = false;
      for (int e = 0; e < 3 && !hit; ++e) {
        const auto* p = &a[f[i][static_cast<size_t>(e)]][0];
        const auto* q = &a[f[i][static_cast<size_t>((e + 1) % 3)]][0];
        hit = segment_hits_triangle(p, q, &a[f[j][0]][0], &a[f[j][1]][0], &a[f[j][2]][0]);
        const auto* p2 = &a[f[j][static_cast<size_t>(e)]][0];
        const auto* q2 = &a[f[j][static_cast<size_t>((e + 1) % 3)]][0];
        hit = hit || segment_hits_triangle(p2, q2, &a[f[i][0]][0], &a[f[i][1]][0], &a[f[i][2]][0]);
      }
      hits += hit;
    }
  return hits;
}

}  // namespace hgf::test
