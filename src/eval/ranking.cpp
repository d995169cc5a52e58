#include "eval/ranking.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <numeric>

#include "core/error.hpp"
#include "core/json_io.hpp"
#include "core/limits.hpp"
#include "eval/emd.hpp"

namespace hgf::eval {

double grasp_distance(const Eigen::Matrix4d& a, const Eigen::Matrix4d& b) {
  const double rot =
      rotation_distance(a.topLeftCorner<3, 3>(), b.topLeftCorner<3, 3>(), Symmetry::FingerSwap);
  return (a.topRightCorner<3, 1>() - b.topRightCorner<3, 1>()).norm() + rot;
}

namespace {

// How far from the TCP anything the width or the collision check looks at can be: the region
// between the fingers and the corners of the gripper's boxes opened fully (plus the margin).
double gripper_reach(const labels::Gripper& g, double inflation) {
  double r = 0;
  const double half = g.max_opening / 2;
  for (double z : {g.finger_tip_depth - g.finger_length, g.finger_tip_depth})
    r = std::max(r, Eigen::Vector3d(half + g.finger_thickness, g.finger_width / 2, z).norm());
  for (const auto& b : g.boxes(g.max_opening))
    for (int k = 0; k < 8; ++k) {
      const Eigen::Vector3d corner((k & 1 ? 0.5 : -0.5) * b.size.x(),
                                   (k & 2 ? 0.5 : -0.5) * b.size.y(),
                                   (k & 4 ? 0.5 : -0.5) * b.size.z());
      r = std::max(r, (b.pose * corner).norm());
    }
  return (r + std::sqrt(3.0) * inflation) * (1 + 1e-9) + 1e-9;
}

// The observed points bucketed in a uniform grid (counting sort by cell), so that each grasp
// visits the points of the cells around it instead of every point of the scene.
class PointGrid {
 public:
  PointGrid(const std::vector<Eigen::Vector3d>& points, double cell) {
    if (points.empty()) return;
    Eigen::Vector3d hi = points[0];
    lo_ = points[0];
    for (const auto& p : points) lo_ = lo_.cwiseMin(p), hi = hi.cwiseMax(p);
    // Cells of the reach (a query spans at most 3 per axis), coarser for a scene so wide that
    // the grid would be large.
    // Sized in doubles before anything is cast: a tiny cell (a hand clearance of 1e-9 m) would
    // overflow the integer product.
    cell_ = cell;
    for (;;) {
      double cells = 1;
      for (int a = 0; a < 3; ++a) cells *= std::floor((hi[a] - lo_[a]) / cell_) + 1;
      if (cells <= static_cast<double>(int64_t{1} << 20)) break;
      cell_ *= 2;
    }
    for (int a = 0; a < 3; ++a) dims_[a] = static_cast<int64_t>((hi[a] - lo_[a]) / cell_) + 1;
    std::vector<int64_t> cell_of(points.size());
    start_.assign(static_cast<size_t>(dims_[0] * dims_[1] * dims_[2] + 1), 0);
    for (size_t i = 0; i < points.size(); ++i) {
      cell_of[i] = index(coords(points[i]));
      ++start_[static_cast<size_t>(cell_of[i]) + 1];
    }
    for (size_t c = 1; c < start_.size(); ++c) start_[c] += start_[c - 1];
    sorted_.resize(points.size());
    std::vector<int64_t> fill(start_.begin(), start_.end() - 1);
    for (size_t i = 0; i < points.size(); ++i)
      sorted_[static_cast<size_t>(fill[static_cast<size_t>(cell_of[i])]++)] = points[i];
  }
  // f(p) for every point of the cells that meet the cube [c - r, c + r] (a superset of the ball).
  template <class F>
  void near(const Eigen::Vector3d& c, double r, F&& f) const {
    if (sorted_.empty()) return;
    const auto a = coords(c - Eigen::Vector3d::Constant(r)),
               b = coords(c + Eigen::Vector3d::Constant(r));
    for (int64_t z = a[2]; z <= b[2]; ++z)
      for (int64_t y = a[1]; y <= b[1]; ++y) {
        const auto row = index({a[0], y, z});
        for (auto k = start_[static_cast<size_t>(row)];
             k < start_[static_cast<size_t>(row + b[0] - a[0] + 1)]; ++k)
          f(sorted_[static_cast<size_t>(k)]);
      }
  }

 private:
  std::array<int64_t, 3> coords(const Eigen::Vector3d& p) const {
    std::array<int64_t, 3> c{};
    for (int a = 0; a < 3; ++a)
      c[static_cast<size_t>(a)] = std::clamp<int64_t>(
          static_cast<int64_t>(std::floor((p[a] - lo_[a]) / cell_)), 0, dims_[a] - 1);
    return c;
  }
  int64_t index(const std::array<int64_t, 3>& c) const {
    return (c[2] * dims_[1] + c[1]) * dims_[0] + c[0];
  }
  double cell_ = 1;
  Eigen::Vector3d lo_ = Eigen::Vector3d::Zero();
  std::array<int64_t, 3> dims_{1, 1, 1};
  std::vector<int64_t> start_;  // points of cell c: sorted_[start_[c], start_[c + 1])
  std::vector<Eigen::Vector3d> sorted_;
};

}  // namespace

std::vector<Eigen::Vector3d> drop_hand_points(const std::vector<Eigen::Vector3d>& points,
                                              const std::vector<Eigen::Vector3d>& hand_vertices,
                                              double clearance) {
  check(std::isfinite(clearance), "rank", "hand_clearance must be finite");
  if (clearance <= 0 || hand_vertices.empty()) return points;
  const PointGrid grid(hand_vertices, clearance);
  const double r2 = clearance * clearance;
  std::vector<Eigen::Vector3d> out;
  out.reserve(points.size());
  for (const auto& p : points) {
    bool near = false;
    grid.near(p, clearance,
              [&](const Eigen::Vector3d& v) { near = near || (v - p).squaredNorm() <= r2; });
    if (!near) out.push_back(p);
  }
  return out;
}

void RankOptions::validate(const std::string& where) const {
  auto in = [&](double v, double lo, double hi, const char* field, const char* unit) {
    check(std::isfinite(v) && v >= lo && v <= hi, where + ":" + field,
          "expected a value in [" + format_number(lo) + ", " + format_number(hi) + "]" + unit +
              ", got " + format_number(v));
  };
  check(std::isfinite(contact_sigma) && contact_sigma > 0, where + ":contact_sigma",
        "expected a positive length (m), got " + format_number(contact_sigma));
  in(contact_threshold, 0, 1, "contact_threshold", "");
  check(max_collision_points >= 0, where + ":max_collision_points",
        "expected a count >= 0, got " + std::to_string(max_collision_points));
  check(top_k >= 0, where + ":top_k", "expected a count >= 0, got " + std::to_string(top_k));
  in(hand_clearance, 0, 0.1, "hand_clearance", " m");
  in(density_power, 0, 16, "density_power", "");
  in(box_inflation, 0, 0.05, "box_inflation", " m");
}

nlohmann::json RankOptions::to_json() const {
  return {{"contact_sigma", contact_sigma},
          {"contact_threshold", contact_threshold},
          {"density_power", density_power},
          {"max_collision_points", max_collision_points},
          {"collision_check", collision_check},
          {"collision_at_max_opening", collision_at_max_opening},
          {"box_inflation", box_inflation},
          {"contact_obstacles", contact_obstacles},
          {"keep_infeasible", keep_infeasible},
          {"hand_clearance", hand_clearance},
          {"top_k", top_k}};
}

RankOptions RankOptions::from_json(const nlohmann::json& j, const std::string& where) {
  JsonFields f(j, where, "ranking options");
  RankOptions o;
  f.get("contact_sigma", o.contact_sigma).get("contact_threshold", o.contact_threshold);
  f.get("density_power", o.density_power).get("max_collision_points", o.max_collision_points);
  f.get("collision_check", o.collision_check);
  f.get("collision_at_max_opening", o.collision_at_max_opening);
  f.get("box_inflation", o.box_inflation).get("contact_obstacles", o.contact_obstacles);
  f.get("keep_infeasible", o.keep_infeasible);
  f.get("hand_clearance", o.hand_clearance).get("top_k", o.top_k);
  f.finish();
  o.validate(where);
  return o;
}

std::vector<double> grasp_density(const std::vector<Eigen::Matrix4d>& grasps) {
  const size_t M = grasps.size();
  std::vector<double> density(M, 0.0);
  if (M == 0) return density;
  // Gaussian kernel with an adaptive (k-th nearest neighbour) bandwidth, from all M² pair
  // distances (checked against the memory budget before they are allocated).
  limits::check_memory(8.0 * static_cast<double>(M) * static_cast<double>(M), "rank",
                       "the pair distances of " + std::to_string(M) + " grasps");
  std::vector<double> D(M * M, 0.0);
  for (size_t i = 0; i < M; ++i)
    for (size_t j = i + 1; j < M; ++j)
      D[i * M + j] = D[j * M + i] = grasp_distance(grasps[i], grasps[j]);
  double h = 1.0;
  if (M > 1) {
    const size_t k = std::clamp<size_t>(static_cast<size_t>(std::lround(std::sqrt(M))), 1, M - 1);
    std::vector<double> kth;
    for (size_t i = 0; i < M; ++i) {
      std::vector<double> row(D.begin() + static_cast<long>(i * M),
                              D.begin() + static_cast<long>((i + 1) * M));
      std::nth_element(row.begin(), row.begin() + static_cast<long>(k),
                       row.end());  // row[0..] incl. self 0
      kth.push_back(row[k]);
    }
    std::nth_element(kth.begin(), kth.begin() + static_cast<long>(kth.size() / 2), kth.end());
    h = std::max(kth[kth.size() / 2], 1e-6);
  }
  // Leave-one-out: a grasp's own kernel would give every isolated sample a floor of 1/M.
  double dmax = 0;
  for (size_t i = 0; i < M; ++i) {
    double s = 0;
    for (size_t j = 0; j < M; ++j)
      if (j != i) s += std::exp(-0.5 * std::pow(D[i * M + j] / h, 2));
    density[i] = s;
    dmax = std::max(dmax, s);
  }
  for (auto& d : density) d = dmax > 0 ? d / dmax : 1.0;  // one grasp, or all isolated
  return density;
}

std::vector<int> ranked_order(const std::vector<GraspScore>& scores, const RankOptions& o) {
  check(o.top_k >= 0, "rank:top_k", "expected a count >= 0, got " + std::to_string(o.top_k));
  std::vector<int> order;
  for (size_t i = 0; i < scores.size(); ++i)
    if (o.keep_infeasible || !(scores[i].colliding || scores[i].too_wide))
      order.push_back(static_cast<int>(i));
  // Three tiers: feasible and clear of the contacts, feasible but not (kept: the contacts only
  // suggest where the object is), infeasible (with keep_infeasible).
  auto tier = [&](int i) {
    const auto& x = scores[static_cast<size_t>(i)];
    return x.colliding || x.too_wide ? 2 : x.contact_colliding ? 1 : 0;
  };
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    const int ta = tier(a), tb = tier(b);
    if (ta != tb) return ta < tb;
    return scores[static_cast<size_t>(a)].score > scores[static_cast<size_t>(b)].score;
  });
  if (o.top_k > 0 && order.size() > static_cast<size_t>(o.top_k))
    order.resize(static_cast<size_t>(o.top_k));
  return order;
}

Ranking rank_grasps(const std::vector<Eigen::Matrix4d>& grasps,
                    const std::vector<Eigen::Vector3d>& contact_vertices,
                    const std::vector<Eigen::Vector3d>& observed, bool have_depth,
                    const labels::Gripper& g, const RankOptions& o) {
  return rank_grasps(grasps, grasp_density(grasps), contact_vertices, observed, have_depth, g, o);
}

Ranking rank_grasps(const std::vector<Eigen::Matrix4d>& grasps, const std::vector<double>& density,
                    const std::vector<Eigen::Vector3d>& contact_vertices,
                    const std::vector<Eigen::Vector3d>& observed, bool have_depth,
                    const labels::Gripper& g, const RankOptions& o) {
  o.validate("rank");
  const size_t M = grasps.size();
  check(density.size() == M, "rank",
        "expected one density per grasp (" + std::to_string(M) + "), got " +
            std::to_string(density.size()));
  Ranking r;
  r.scores.resize(M);
  if (M == 0) return r;
  const double half = g.max_opening / 2;
  const double z_lo = g.finger_tip_depth - g.finger_length, z_hi = g.finger_tip_depth;
  const double reach = gripper_reach(g, o.box_inflation);
  const PointGrid grid(have_depth ? observed : std::vector<Eigen::Vector3d>{}, reach);
  for (size_t i = 0; i < M; ++i) {
    auto& s = r.scores[i];
    s.density = density[i];
    const Eigen::Matrix3d Rt = grasps[i].topLeftCorner<3, 3>().transpose();
    const Eigen::Vector3d t = grasps[i].topRightCorner<3, 1>();
    // Contact agreement: nearest contact vertex to the closing segment on either side.
    double dp = std::numeric_limits<double>::infinity(), dm = dp;
    std::vector<Eigen::Vector3d> near_contacts;  // gripper frame, within the gripper's reach
    for (const auto& c : contact_vertices) {
      const Eigen::Vector3d q = Rt * (c - t);
      const double ex = std::max(0.0, std::abs(q.x()) - half);
      const double d = std::sqrt(ex * ex + q.y() * q.y() + q.z() * q.z());
      (q.x() >= 0 ? dp : dm) = std::min(q.x() >= 0 ? dp : dm, d);
      if (o.contact_obstacles && q.squaredNorm() <= reach * reach) near_contacts.push_back(q);
    }
    s.contact = std::isfinite(dp) && std::isfinite(dm)
                    ? std::exp(-(dp * dp + dm * dm) / (2 * o.contact_sigma * o.contact_sigma))
                    : 0.0;
    s.score = (o.density_power == 1 ? s.density : std::pow(s.density, o.density_power)) * s.contact;
    // Contact obstacles (inferred, not observed): the boxes as the depth check opens them (fully
    // without depth: the width is max_opening).
    auto check_contacts = [&] {
      if (!o.collision_check || !o.contact_obstacles) return;
      s.contact_points = static_cast<int>(g.points_inside(
          o.collision_at_max_opening ? g.max_opening : s.width, near_contacts, o.box_inflation));
      s.contact_colliding = s.contact_points > o.max_collision_points;
    };
    if (!have_depth) {
      s.width = g.max_opening;
      s.width_source = "max_opening: no depth";
      check_contacts();
      continue;
    }
    // Width: the object's extent along the closing axis between the fingers.
    std::vector<Eigen::Vector3d> local;
    double xmax = -1;
    grid.near(t, reach, [&](const Eigen::Vector3d& p) {
      const Eigen::Vector3d q = Rt * (p - t);
      if (q.squaredNorm() > reach * reach) return;  // beyond every gripper box
      local.push_back(q);
      // Between the fingers, or where the closing fingers would be: the object's half extent.
      if (std::abs(q.x()) <= half + g.finger_thickness && std::abs(q.y()) <= g.finger_width / 2 &&
          q.z() >= z_lo && q.z() <= z_hi)
        xmax = std::max(xmax, std::abs(q.x()));
    });
    if (xmax < 0) {
      s.width = g.max_opening;
      s.width_source = "max_opening: no depth points between the fingers";
    } else {
      const double w = 2 * xmax + 2 * g.collision_margin;
      s.too_wide = w > g.max_opening;
      s.width = std::min(w, g.max_opening);
      s.width_source = s.too_wide ? "max_opening: object wider than the opening" : "depth";
    }
    check_contacts();
    if (!o.collision_check) continue;
    s.collision_points = static_cast<int>(g.points_inside(
        o.collision_at_max_opening ? g.max_opening : s.width, local, o.box_inflation));
    s.colliding = s.collision_points > o.max_collision_points;
  }
  r.order = ranked_order(r.scores, o);
  return r;
}

}  // namespace hgf::eval
