#include "eval/emd.hpp"

#include <lemon/network_simplex.h>
#include <lemon/smart_graph.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <numeric>
#include <string>

#include "core/error.hpp"
#include "core/limits.hpp"
#include "geometry/so3_eigen.hpp"

namespace hgf::eval {

namespace {
void check_set(const PoseSet& s, const char* name) {
  check(!s.empty(), "emd", std::string("grasp set ") + name + " is empty");
  for (size_t k = 0; k < s.size(); ++k)
    check(s[k].allFinite(), "emd",
          std::string("grasp set ") + name + " pose " + std::to_string(k) + " is not finite");
}
}  // namespace

const char* symmetry_name(Symmetry s) {
  return s == Symmetry::FingerSwap ? "finger_swap" : "none";
}

double rotation_distance(const Eigen::Matrix3d& Ra, const Eigen::Matrix3d& Rb, Symmetry s) {
  const Eigen::Matrix3d D = Ra.transpose() * Rb;
  const double r = so3::angle(D);
  if (s == Symmetry::None) return r;
  // D Rz(π) negates D's first two columns.
  Eigen::Matrix3d F = D;
  F.leftCols<2>() *= -1.0;
  return std::min(r, so3::angle(F));
}

namespace {
// The transport problem's size, bounded before its n·m costs and arcs are allocated.
void check_pairs(double n, double m, const std::string& where) {
  check(n * m <= static_cast<double>(limits::kMaxEmdPairs), where,
        "between " + std::to_string(static_cast<int64_t>(n)) + " and " +
            std::to_string(static_cast<int64_t>(m)) +
            " grasps: " + std::to_string(static_cast<int64_t>(n * m)) +
            " pose pairs, above the limit of " + std::to_string(limits::kMaxEmdPairs) +
            " (4096 × 4096; docs/robustness.md, \"Limits\"): subsample the sets");
}
}  // namespace

PairCosts pair_costs(const PoseSet& a, const PoseSet& b, double rot_weight, Symmetry sym) {
  PairCosts c;
  const size_t n = a.size(), m = b.size();
  check_pairs(static_cast<double>(n), static_cast<double>(m), "emd");
  c.total.resize(n * m);
  c.rotation.resize(n * m);
  c.translation.resize(n * m);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Matrix3d Ra = a[i].topLeftCorner<3, 3>();
    for (size_t j = 0; j < m; ++j) {
      const double r = rotation_distance(Ra, b[j].topLeftCorner<3, 3>(), sym);
      const double t = (a[i].topRightCorner<3, 1>() - b[j].topRightCorner<3, 1>()).norm();
      c.rotation[i * m + j] = r;
      c.translation[i * m + j] = t;
      c.total[i * m + j] = std::sqrt(rot_weight * rot_weight * r * r + t * t);
    }
  }
  return c;
}

Transport optimal_transport(const std::vector<double>& C, int64_t n, int64_t m) {
  check(n > 0 && m > 0, "optimal_transport", "cost matrix must be [n, m] with n, m > 0");
  check_pairs(static_cast<double>(n), static_cast<double>(m), "optimal_transport");
  check(C.size() == static_cast<size_t>(n * m), "optimal_transport",
        "cost matrix must be [n, m] with n, m > 0");
  double cmax = 0;
  for (double c : C) {
    check(std::isfinite(c) && c >= 0, "optimal_transport", "costs must be finite and >= 0");
    cmax = std::max(cmax, c);
  }
  // Integer supplies: every source sends m/g, every sink takes n/g (g = gcd), total n m / g.
  const int64_t g = std::gcd(n, m), sa = m / g, sb = n / g, total = n * m / g;
  // Integer costs: total * max cost must stay far from int64 overflow.
  const double scale =
      cmax > 0 ? std::min(1e9 / cmax, 1e18 / (static_cast<double>(total) * cmax)) : 1.0;
  lemon::SmartDigraph G;
  G.reserveNode(static_cast<int>(n + m));
  G.reserveArc(static_cast<int>(n * m));
  std::vector<lemon::SmartDigraph::Node> nodes;
  for (int64_t k = 0; k < n + m; ++k) nodes.push_back(G.addNode());
  lemon::SmartDigraph::ArcMap<int64_t> cost(G);
  lemon::SmartDigraph::NodeMap<int64_t> supply(G);
  std::vector<lemon::SmartDigraph::Arc> arcs;
  arcs.reserve(static_cast<size_t>(n * m));
  for (int64_t i = 0; i < n; ++i)
    for (int64_t j = 0; j < m; ++j) {
      const auto a = G.addArc(nodes[static_cast<size_t>(i)], nodes[static_cast<size_t>(n + j)]);
      cost[a] = std::llround(C[static_cast<size_t>(i * m + j)] * scale);
      arcs.push_back(a);
    }
  for (int64_t i = 0; i < n; ++i) supply[nodes[static_cast<size_t>(i)]] = sa;
  for (int64_t j = 0; j < m; ++j) supply[nodes[static_cast<size_t>(n + j)]] = -sb;
  lemon::NetworkSimplex<lemon::SmartDigraph, int64_t, int64_t> ns(G);
  ns.costMap(cost).supplyMap(supply);
  const auto status = ns.run();
  check(status == decltype(ns)::OPTIMAL, "optimal_transport",
        "the network simplex did not find an optimum (status " + std::to_string(status) + ")");
  Transport t;
  for (int64_t i = 0; i < n; ++i)
    for (int64_t j = 0; j < m; ++j) {
      const auto f = ns.flow(arcs[static_cast<size_t>(i * m + j)]);
      if (f == 0) continue;
      const double mass = static_cast<double>(f) / static_cast<double>(total);
      t.plan.push_back({i, j, mass});
      t.cost += mass * C[static_cast<size_t>(i * m + j)];
    }
  return t;
}

EmdResult emd(const PoseSet& a, const PoseSet& b, double rot_weight, Symmetry sym) {
  check_set(a, "A");
  check_set(b, "B");
  const auto c = pair_costs(a, b, rot_weight, sym);
  const auto n = static_cast<int64_t>(a.size()), m = static_cast<int64_t>(b.size());
  const auto t = optimal_transport(c.total, n, m);
  EmdResult r;
  r.n = n;
  r.m = m;
  r.emd = t.cost;
  for (const auto& e : t.plan) {
    r.rotation += e.mass * c.rotation[static_cast<size_t>(e.i * m + e.j)];
    r.translation += e.mass * c.translation[static_cast<size_t>(e.i * m + e.j)];
  }
  return r;
}

namespace {
// Precision and coverage from a predicate near(i, j) over generated i and reference j.
template <class Near>
Coverage coverage_of(size_t n, size_t m, Near near) {
  std::vector<char> hit_ref(m, 0);
  int64_t hit_gen = 0;
  for (size_t i = 0; i < n; ++i) {
    bool any = false;
    for (size_t j = 0; j < m; ++j)
      if (near(i, j)) {
        any = true;
        hit_ref[j] = 1;
      }
    hit_gen += any;
  }
  Coverage r;
  r.precision = static_cast<double>(hit_gen) / static_cast<double>(n);
  r.coverage =
      static_cast<double>(std::count(hit_ref.begin(), hit_ref.end(), 1)) / static_cast<double>(m);
  return r;
}
}  // namespace

Coverage coverage(const PoseSet& generated, const PoseSet& reference, double radius, Symmetry sym) {
  check_set(generated, "generated");
  check_set(reference, "reference");
  const auto c = pair_costs(generated, reference, 1.0, sym);
  const size_t m = reference.size();
  return coverage_of(generated.size(), m,
                     [&](size_t i, size_t j) { return c.total[i * m + j] <= radius; });
}

Coverage coverage_within(const PoseSet& generated, const PoseSet& reference, double max_translation,
                         double max_rotation, Symmetry sym) {
  check_set(generated, "generated");
  check_set(reference, "reference");
  check(max_translation > 0 && max_rotation > 0, "coverage",
        "the translation and rotation thresholds must be > 0");
  const auto c = pair_costs(generated, reference, 1.0, sym);
  const size_t m = reference.size();
  return coverage_of(generated.size(), m, [&](size_t i, size_t j) {
    return c.translation[i * m + j] <= max_translation && c.rotation[i * m + j] <= max_rotation;
  });
}

}  // namespace hgf::eval
