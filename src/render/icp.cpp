#include "render/icp.hpp"

#include <nanoflann.hpp>

#include <Eigen/Geometry>
#include <Eigen/SVD>

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstdint>
#include <memory>

#include "core/error.hpp"
#include "core/parallel.hpp"

namespace hgf::render {

namespace {

struct Cloud {
  const std::vector<Eigen::Vector3d>& pts;
  size_t kdtree_get_point_count() const { return pts.size(); }
  double kdtree_get_pt(size_t i, size_t d) const { return pts[i][static_cast<Eigen::Index>(d)]; }
  template <class B>
  bool kdtree_get_bbox(B&) const {
    return false;
  }
};
using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, Cloud>, Cloud,
                                                 3, uint32_t>;

}  // namespace

// The points, the adaptor and the tree in one heap object: the adaptor refers to the points and
// the tree to the adaptor, so none of them may move after construction.
// nanoflann's constructor builds the tree itself unless told not to; built here once. With no
// points a query would find nothing and return index 0, so the registrations refuse too few
// points before any query (nearest() asserts it).
struct DepthPoints::Impl {
  std::vector<Eigen::Vector3d> pts;
  Cloud cloud;
  Tree tree;
  explicit Impl(std::vector<Eigen::Vector3d> p)
      : pts(std::move(p)),
        cloud{pts},
        tree(3, cloud,
             nanoflann::KDTreeSingleIndexAdaptorParams(
                 10, nanoflann::KDTreeSingleIndexAdaptorFlags::SkipInitialBuildIndex)) {
    if (!pts.empty()) tree.buildIndex();
  }
  Impl(const Impl&) = delete;
  Impl& operator=(const Impl&) = delete;
};

DepthPoints::DepthPoints(std::vector<Eigen::Vector3d> points)
    : impl_(std::make_shared<const Impl>(std::move(points))) {}

const std::vector<Eigen::Vector3d>& DepthPoints::points() const {
  return impl_->pts;
}

uint32_t DepthPoints::nearest(const Eigen::Vector3d& x, double& d2) const {
  assert(!impl_->pts.empty());
  uint32_t idx = 0;
  d2 = 0;
  impl_->tree.knnSearch(x.data(), 1, &idx, &d2);
  return idx;
}

namespace {

double median(std::vector<double> v) {
  const size_t h = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<long>(h), v.end());
  return v[h];
}

}  // namespace

ZIcpReport z_only_icp(const std::vector<Eigen::Vector3d>& observed,
                      const std::vector<Eigen::Vector3d>& model,
                      const std::vector<Eigen::Vector3d>& normals, const Eigen::Vector3d& ray,
                      const ZIcpOptions& o) {
  return z_only_icp(DepthPoints(observed), model, normals, ray, o);
}

ZIcpReport z_only_icp(const DepthPoints& cloud, const std::vector<Eigen::Vector3d>& model,
                      const std::vector<Eigen::Vector3d>& normals, const Eigen::Vector3d& ray,
                      const ZIcpOptions& o, int threads) {
  const auto& observed = cloud.points();
  ZIcpReport r;
  r.observed = static_cast<int64_t>(observed.size());
  r.model = static_cast<int64_t>(model.size());
  if (!ray.allFinite() || ray.norm() < 1e-9) {
    r.reason = "the ray to the hand centre is undefined";
    return r;
  }
  r.ray = ray.normalized();
  const Eigen::Vector3d d = r.ray;
  // At least one of each, whatever min_points says: the medians and the tree need points.
  const int64_t need = std::max(1, o.min_points);
  if (r.observed < need || r.model < need) {
    r.reason = "too few points: " + std::to_string(r.observed) + " depth points and " +
               std::to_string(r.model) + " camera-facing hand vertices (need " +
               std::to_string(need) + " each)";
    return r;
  }
  if (o.consensus_range > 0 &&
      !(std::isfinite(o.consensus_range) && o.consensus_step > 0 && o.consensus_distance > 0 &&
        o.consensus_range / o.consensus_step <= 1e4 && o.consensus_points >= 1)) {
    r.reason =
        "the consensus search needs a step, a distance and voters > 0 and at most 10^4 steps";
    return r;
  }
  const bool p2p = !o.point_to_plane;
  if (!p2p && normals.size() != model.size()) {
    r.reason = "point-to-plane needs one normal per model point";
    return r;
  }
  std::vector<double> dq, dm;
  for (const auto& q : observed) dq.push_back(d.dot(q));
  for (const auto& m : model) dm.push_back(d.dot(m));
  const double s0 = median(dq) - median(dm);
  double s = s0;
  // Consensus over shifts around the start: the shift that puts the most model points within
  // consensus_distance of a depth point. Least squares over the trimmed correspondences can
  // settle where object points in front of an occluded part of the hand pull it forward; the
  // count of close matches peaks where the visible hand surface lies on its depth. Counted on
  // at most consensus_points model points, evenly spread: the count is a vote, and 128 voters
  // find its peak as well as every vertex (ZIcp tests) at a fraction of the k-d tree queries.
  const double r2 = o.consensus_distance * o.consensus_distance;
  const size_t voters = std::min(model.size(), static_cast<size_t>(o.consensus_points));
  auto votes = [&](double shift) {
    int64_t count = 0;
    for (size_t j = 0; j < voters; ++j) {
      double d2 = 0;
      cloud.nearest(model[j * model.size() / voters] + shift * d, d2);
      count += d2 <= r2;
    }
    return count;
  };
  std::vector<std::pair<double, size_t>> res(model.size());
  std::vector<Eigen::Vector3d> nn(model.size());
  const size_t keep =
      std::max<size_t>(1, static_cast<size_t>(std::ceil(std::clamp(o.trim, 0.05, 1.0) *
                                                        static_cast<double>(model.size()))));
  auto rms = [&](double shift) {
    for (size_t i = 0; i < model.size(); ++i) {
      double d2 = 0;
      nn[i] = observed[cloud.nearest(model[i] + shift * d, d2)];
      res[i] = {d2, i};
    }
    std::nth_element(res.begin(), res.begin() + static_cast<long>(keep - 1), res.end());
    double acc = 0;
    for (size_t k = 0; k < keep; ++k) acc += res[k].first;
    return std::sqrt(acc / static_cast<double>(keep));
  };
  // Trimmed least squares from `start`: the shift, and its iterations / convergence in r.
  auto least_squares = [&](double start) {
    double sh = start;
    r.residual = rms(sh);  // the matches at the start
    r.converged = false;
    for (r.iterations = 1; r.iterations <= o.max_iterations; ++r.iterations) {
      double num = 0, den = 0;
      for (size_t k = 0; k < keep; ++k) {
        const size_t i = res[k].second;
        const Eigen::Vector3d e = nn[i] - (model[i] + sh * d);
        if (p2p) {
          num += d.dot(e);
          den += 1;
        } else {
          const double nd = normals[i].dot(d);
          num += nd * normals[i].dot(e);
          den += nd * nd;
        }
      }
      const double ds = den > 1e-12 ? num / den : 0.0;
      sh += ds;
      r.residual = rms(sh);
      if (std::abs(ds) < o.tol) {
        r.converged = true;
        break;
      }
    }
    r.iterations = std::min(r.iterations, o.max_iterations);
    return sh;
  };
  r.residual_before = rms(s0);
  s = least_squares(s0);
  if (o.consensus_range > 0 && std::isfinite(s)) {
    // The consensus check: the shifts within ±consensus_range of s₀ (and ±max_shift), nearest
    // s₀ first so that ties stay near it. Where the least squares' answer has clearly fewer
    // votes than the best shift (below 80 %), it settled on the wrong surface: it starts again
    // from the best shift and is kept if that ends with more votes. Otherwise the answer is
    // the least squares' from s₀ alone (a frame the check does not flag is unchanged by it).
    const int n = static_cast<int>(std::ceil(o.consensus_range / o.consensus_step));
    std::vector<double> shifts;
    for (int k = 0; k <= 2 * n; ++k) {
      const int step = k % 2 ? (k + 1) / 2 : -(k / 2);  // 0, +1, −1, +2, −2, ...
      const double sk = s0 + step * o.consensus_step;
      if (std::abs(sk) <= o.max_shift) shifts.push_back(sk);
    }
    // The votes are independent (the tree is read only); the best is then taken in the order
    // above, so that the answer does not depend on the threads.
    std::vector<int64_t> counts(shifts.size());
    parallel_for_each(shifts.size(), threads, [&](size_t k) { counts[k] = votes(shifts[k]); });
    int64_t best = -1;
    double best_s = s0;
    for (size_t k = 0; k < shifts.size(); ++k)
      if (counts[k] > best) best = counts[k], best_s = shifts[k];
    r.consensus_votes = votes(s);
    const int64_t floor = std::max<int64_t>(3, static_cast<int64_t>(voters) / 10);
    if (best >= floor && static_cast<double>(r.consensus_votes) < 0.8 * static_cast<double>(best)) {
      const auto first = r;
      const double again = least_squares(best_s);
      const int64_t v = votes(again);
      if (std::isfinite(again) && v > first.consensus_votes) {
        s = again;
        r.consensus_votes = v;
        r.consensus_restarted = true;
      } else {
        r = first;
      }
    }
  }
  r.inliers = static_cast<int64_t>(keep);
  if (!std::isfinite(s) || std::abs(s) > o.max_shift) {
    r.reason = "the correction of " + std::to_string(s) + " m exceeds max_shift " +
               std::to_string(o.max_shift) + " m (depth and hand do not overlap?)";
    return r;
  }
  r.shift = s;
  r.applied = true;
  return r;
}

const char* rigid_vertices_name(RigidVertices v) {
  return v == RigidVertices::Hand ? "hand" : v == RigidVertices::Palm ? "palm" : "hand-then-palm";
}

RigidVertices parse_rigid_vertices(const std::string& name, const std::string& where) {
  if (name == "hand") return RigidVertices::Hand;
  if (name == "palm") return RigidVertices::Palm;
  check(name == "hand-then-palm", where,
        "the rigid refinement's vertices are '" + name +
            "'; expected 'hand' (every camera-facing vertex), 'palm' (those of the palm) or "
            "'hand-then-palm' (every one, then the palm's from there)");
  return RigidVertices::HandThenPalm;
}

std::vector<Eigen::Vector3d> restart_axes(int n) {
  check(n == 3 || n == 7 || n == 13, "restart_axes",
        "the restarts turn about 3, 7 or 13 axes, not " + std::to_string(n));
  std::vector<Eigen::Vector3d> axes = {Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY(),
                                       Eigen::Vector3d::UnitZ()};
  if (n >= 7)
    for (const double y : {1.0, -1.0})
      for (const double z : {1.0, -1.0}) axes.push_back(Eigen::Vector3d(1, y, z).normalized());
  if (n == 13)
    for (int a = 0; a < 3; ++a)
      for (const double sign : {1.0, -1.0}) {
        Eigen::Vector3d v = Eigen::Vector3d::Zero();
        v[(a + 1) % 3] = 1;
        v[(a + 2) % 3] = sign;
        axes.push_back(v.normalized());
      }
  return axes;
}

const char* rigid_solver_name(RigidSolver s) {
  return s == RigidSolver::Welsch ? "welsch" : "trimmed";
}

RigidSolver parse_rigid_solver(const std::string& name, const std::string& where) {
  if (name == "welsch") return RigidSolver::Welsch;
  check(name == "trimmed", where,
        "the rigid refinement's solver is '" + name +
            "'; expected 'welsch' (annealed Welsch kernel) or 'trimmed' (trimmed ICP)");
  return RigidSolver::Trimmed;
}

RigidIcpReport rigid_icp(const std::vector<Eigen::Vector3d>& observed,
                         const std::vector<Eigen::Vector3d>& all, const RigidIcpOptions& o,
                         const std::vector<bool>* use) {
  return rigid_icp(DepthPoints(observed), all, o, use);
}

RigidIcpReport rigid_icp(const DepthPoints& cloud, const std::vector<Eigen::Vector3d>& all,
                         const RigidIcpOptions& o, const std::vector<bool>* use) {
  const auto& observed = cloud.points();
  RigidIcpReport r;
  r.solver = o.solver;
  const bool widths_ok =
      !o.welsch_widths.empty() && std::all_of(o.welsch_widths.begin(), o.welsch_widths.end(),
                                              [](double w) { return std::isfinite(w) && w > 0; });
  if (!(o.min_points >= 3 && o.max_iterations >= 1 && o.trim > 0 && o.trim <= 1 &&
        o.consensus_distance > 0 && o.max_rotation >= 0 && o.max_translation >= 0 &&
        o.restart_angle >= 0 && o.restart_angle <= 3.14159265358979323846 &&
        (o.restart_axes == 3 || o.restart_axes == 7 || o.restart_axes == 13) && o.threads >= 0 &&
        (o.solver == RigidSolver::Trimmed || (widths_ok && o.welsch_iterations >= 1)))) {
    r.reason =
        "the options need min_points >= 3, max_iterations >= 1, trim in (0, 1], "
        "consensus_distance > 0, limits >= 0, restart_angle in [0, pi], restart_axes 3, 7 or 13, "
        "threads >= 0 and, for the Welsch solver, welsch_widths > 0 (at least one) and "
        "welsch_iterations >= 1";
    return r;
  }
  if (use && use->size() != all.size()) {
    r.reason = "the subset has " + std::to_string(use->size()) + " flags for " +
               std::to_string(all.size()) + " model points";
    return r;
  }
  std::vector<Eigen::Vector3d> flagged;
  if (use)
    for (size_t i = 0; i < all.size(); ++i)
      if ((*use)[i]) flagged.push_back(all[i]);
  r.subset = static_cast<int64_t>(flagged.size()) >= o.min_points;
  const std::vector<Eigen::Vector3d>& model = r.subset ? flagged : all;
  r.model = static_cast<int64_t>(model.size());
  const auto n_obs = static_cast<int64_t>(observed.size()),
             n_mod = static_cast<int64_t>(model.size());
  if (n_obs < o.min_points || n_mod < o.min_points) {
    r.reason = "too few points: " + std::to_string(n_obs) + " depth points and " +
               std::to_string(n_mod) + " camera-facing hand vertices (need " +
               std::to_string(o.min_points) + " each)";
    return r;
  }
  const size_t keep =
      std::max<size_t>(3, static_cast<size_t>(std::ceil(std::clamp(o.trim, 0.05, 1.0) *
                                                        static_cast<double>(model.size()))));
  const double r2 = o.consensus_distance * o.consensus_distance;
  // One registration's buffers: the current points x, their nearest depth points, squared
  // distances, weights, and the residuals sorted so that the first `keep` are the smallest.
  // Each run has its own, so that the runs can go on separate threads (the tree is read only).
  struct Work {
    std::vector<std::pair<double, size_t>> res;
    std::vector<Eigen::Vector3d> x, nn;
    std::vector<double> d2, w;
    int64_t votes = 0;
  };
  auto make_work = [&] {
    Work k;
    k.res.resize(model.size());
    k.x = model;
    k.nn.resize(model.size());
    k.d2.resize(model.size());
    k.w.resize(model.size());
    return k;
  };
  // Matches of the current points: nearest depth point and squared distance; the votes and
  // the trimmed RMS.
  auto match = [&](Work& k) {
    k.votes = 0;
    for (size_t i = 0; i < k.x.size(); ++i) {
      double e2 = 0;
      k.nn[i] = observed[cloud.nearest(k.x[i], e2)];
      k.d2[i] = e2;
      k.res[i] = {e2, i};
      k.votes += e2 <= r2;
    }
    std::nth_element(k.res.begin(), k.res.begin() + static_cast<long>(keep - 1), k.res.end());
    double acc = 0;
    for (size_t j = 0; j < keep; ++j) acc += k.res[j].first;
    return std::sqrt(acc / static_cast<double>(keep));
  };
  {
    Work k = make_work();
    r.residual_before = match(k);
    r.votes_before = k.votes;
  }
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& m : model) c += m;
  c /= static_cast<double>(model.size());
  // One registration from the start S (model points x = S m): weighted Kabsch steps, each stage
  // until the step is below the tolerances or its iterations are spent.
  struct Run {
    Eigen::Matrix4d T;
    double residual = 0, rotation = 0, translation = 0;
    int64_t votes = 0;
    int iterations = 0;
    bool converged = false;
  };
  // The stages: the Welsch widths, or the trimmed solver's one (width 0 marks it).
  const std::vector<double> stages =
      o.solver == RigidSolver::Welsch ? o.welsch_widths : std::vector<double>{0.0};
  const int stage_iterations =
      o.solver == RigidSolver::Welsch ? o.welsch_iterations : o.max_iterations;
  auto run = [&](const Eigen::Matrix4d& S) {
    Work k = make_work();
    auto& x = k.x;
    Run u;
    u.T = S;
    for (size_t i = 0; i < x.size(); ++i) x[i] = (S * model[i].homogeneous()).head<3>();
    u.residual = match(k);
    for (const double nu : stages) {
      u.converged = false;
      for (int it = 0; it < stage_iterations; ++it) {
        // The pairs' weights: the kept fraction (trimmed) or the Welsch kernel of width nu.
        auto& w = k.w;
        if (nu > 0) {
          for (size_t i = 0; i < x.size(); ++i) w[i] = std::exp(-k.d2[i] / (2 * nu * nu));
        } else {
          std::fill(w.begin(), w.end(), 0.0);
          for (size_t j = 0; j < keep; ++j) w[k.res[j].second] = 1;
        }
        // The rigid motion that best maps the weighted points onto their matches.
        double W = 0;
        Eigen::Vector3d cx = Eigen::Vector3d::Zero(), cq = Eigen::Vector3d::Zero();
        for (size_t i = 0; i < x.size(); ++i) W += w[i], cx += w[i] * x[i], cq += w[i] * k.nn[i];
        if (!(W > 1e-12)) break;  // nothing within reach of the kernel: the stage cannot move
        ++u.iterations;
        cx /= W, cq /= W;
        Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
        for (size_t i = 0; i < x.size(); ++i)
          if (w[i] > 0) H += w[i] * (x[i] - cx) * (k.nn[i] - cq).transpose();
        const Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
        Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
        D(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1 : 1;
        const Eigen::Matrix3d R = svd.matrixV() * D * svd.matrixU().transpose();
        const Eigen::Vector3d t = cq - R * cx;
        Eigen::Matrix4d step = Eigen::Matrix4d::Identity();
        step.topLeftCorner<3, 3>() = R;
        step.topRightCorner<3, 1>() = t;
        u.T = step * u.T;
        for (size_t i = 0; i < x.size(); ++i) x[i] = R * x[i] + t;
        u.residual = match(k);
        if (Eigen::AngleAxisd(R).angle() < o.tol_rotation &&
            (R * cx + t - cx).norm() < o.tol_translation) {
          u.converged = true;
          break;
        }
      }
    }
    u.votes = k.votes;
    u.rotation = Eigen::AngleAxisd(Eigen::Matrix3d(u.T.topLeftCorner<3, 3>())).angle();
    u.translation = ((u.T * c.homogeneous()).head<3>() - c).norm();
    return u;
  };
  // The starts: the given pose, and with restart_angle the turns by ±restart_angle about
  // restart_axes axes through the centroid (ICP settles in the nearest minimum; a start nearer
  // the true rotation can reach it).
  std::vector<Eigen::Matrix4d> starts{Eigen::Matrix4d::Identity()};
  if (o.restart_angle > 0) {
    const auto axes = restart_axes(o.restart_axes);
    for (size_t k = 0; k < 2 * axes.size(); ++k) {
      Eigen::Matrix4d S = Eigen::Matrix4d::Identity();
      S.topLeftCorner<3, 3>() =
          Eigen::AngleAxisd((k % 2 ? -1 : 1) * o.restart_angle, axes[k / 2]).toRotationMatrix();
      S.topRightCorner<3, 1>() = c - S.topLeftCorner<3, 3>() * c;
      starts.push_back(S);
    }
  }
  // The runs are independent: on up to `threads` threads, each taking the next start.
  std::vector<Run> runs(starts.size());
  parallel_for_each(starts.size(), o.threads, [&](size_t k) { runs[k] = run(starts[k]); });
  // The run with the most votes among those within the limits, the smaller residual on a tie,
  // the earlier start on a tie of both (the order does not depend on the threads); the first
  // run otherwise (its refusal is reported).
  auto within = [&](const Run& u) {
    return u.T.allFinite() && u.rotation <= o.max_rotation && u.translation <= o.max_translation;
  };
  Run best = runs[0];
  for (size_t k = 1; k < runs.size(); ++k) {
    const Run& u = runs[k];
    if (within(u) && (!within(best) || u.votes > best.votes ||
                      (u.votes == best.votes && u.residual < best.residual))) {
      best = u;
      r.start = static_cast<int>(k);
    }
  }
  const Eigen::Matrix4d T = best.T;
  r.residual = best.residual;
  r.votes = best.votes;
  r.iterations = best.iterations;
  r.converged = best.converged;
  r.rotation = best.rotation;
  r.translation = best.translation;
  if (!T.allFinite()) {
    r.reason = "the registration diverged";
  } else if (r.votes <= r.votes_before) {
    r.reason = "it does not bring more hand vertices onto the depth (" + std::to_string(r.votes) +
               " against " + std::to_string(r.votes_before) + ")";
  } else if (r.rotation > o.max_rotation) {
    r.reason = "the rotation of " + std::to_string(r.rotation) + " rad exceeds max_rotation";
  } else if (r.translation > o.max_translation) {
    r.reason = "the translation of " + std::to_string(r.translation) + " m exceeds max_translation";
  }
  if (!r.reason.empty()) {
    r.T = Eigen::Matrix4d::Identity();
    return r;
  }
  r.T = T;
  r.applied = true;
  return r;
}

HandRegistration register_hand(const Eigen::MatrixX3d& V, const Eigen::MatrixX3i& F,
                               const std::vector<Eigen::Vector3d>& observed, const ZIcpOptions& icp,
                               const RigidIcpOptions* rigid, RigidVertices vertices,
                               const std::vector<bool>* palm) {
  check(!rigid || vertices == RigidVertices::Hand || palm, "register_hand",
        std::string("the rigid refinement's vertices '") + rigid_vertices_name(vertices) +
            "' need the palm's vertex flags");
  check(!palm || palm->size() == static_cast<size_t>(V.rows()), "register_hand",
        "the palm's vertex flags do not match the hand's vertices");
  check(!rigid || vertices != RigidVertices::HandThenPalm || rigid->solver != RigidSolver::Welsch ||
            (!rigid->palm_widths.empty() &&
             std::all_of(rigid->palm_widths.begin(), rigid->palm_widths.end(),
                         [](double w) { return std::isfinite(w) && w > 0; })),
        "register_hand", "the palm's registration needs kernel widths > 0 (palm_widths)");
  HandRegistration h;
  const DepthPoints cloud(observed);  // one tree for the three stages
  std::vector<Eigen::Vector3d> model, normals;
  std::vector<Eigen::Index> rows;
  camera_facing(V, F, model, normals, &rows);
  const Eigen::Vector3d centre = V.colwise().mean().transpose();
  h.icp = z_only_icp(cloud, model, normals, centre, icp, rigid ? rigid->threads : 1);
  if (!h.icp.applied) return h;
  const Eigen::Vector3d shift = h.icp.shift * h.icp.ray;
  h.T.topRightCorner<3, 1>() = shift;
  if (!rigid) return h;
  for (auto& x : model) x += shift;
  std::vector<bool> use;
  if (palm)
    for (const auto v : rows) use.push_back((*palm)[static_cast<size_t>(v)]);
  h.rigid = rigid_icp(cloud, model, *rigid, vertices == RigidVertices::Palm ? &use : nullptr);
  h.rigid_ran = true;
  h.T = h.rigid.T * h.T;  // rigid.T is the identity when refused
  if (vertices != RigidVertices::HandThenPalm) return h;
  // The palm from where the hand's registration left it: near its answer already, so one start
  // and narrow kernels, which see the palm's own depth and not the object's or the fingers'.
  // Too few of the palm's vertices facing the camera: refused, not rigid_icp's fallback to
  // every vertex (that would be a second, unmeasured registration of the whole hand).
  h.palm_ran = true;
  const auto facing = std::count(use.begin(), use.end(), true);
  if (facing < rigid->min_points) {
    h.palm.solver = rigid->solver;
    h.palm.subset = true;  // the palm's stage (grasps.json: vertices "palm")
    h.palm.model = facing;
    h.palm.reason = "only " + std::to_string(facing) +
                    " of the palm's vertices face the camera (need " +
                    std::to_string(rigid->min_points) + ")";
    return h;
  }
  for (auto& x : model) x = (h.rigid.T * x.homogeneous()).head<3>();
  RigidIcpOptions o = *rigid;
  o.restart_angle = 0;
  o.welsch_widths = rigid->palm_widths;
  h.palm = rigid_icp(cloud, model, o, &use);
  h.T = h.palm.T * h.T;
  return h;
}

void camera_facing(const Eigen::MatrixX3d& V, const Eigen::MatrixX3i& F,
                   std::vector<Eigen::Vector3d>& points, std::vector<Eigen::Vector3d>& normals,
                   std::vector<Eigen::Index>* indices) {
  Eigen::MatrixX3d N = Eigen::MatrixX3d::Zero(V.rows(), 3);
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const Eigen::Vector3d a = V.row(F(f, 0)), b = V.row(F(f, 1)), c = V.row(F(f, 2));
    const Eigen::Vector3d n = (b - a).cross(c - a);  // area-weighted
    for (int k = 0; k < 3; ++k) N.row(F(f, k)) += n.transpose();
  }
  points.clear();
  normals.clear();
  if (indices) indices->clear();
  for (Eigen::Index v = 0; v < V.rows(); ++v) {
    const Eigen::Vector3d n = N.row(v).transpose();
    if (n.norm() < 1e-15) continue;
    const Eigen::Vector3d x = V.row(v).transpose();
    if (n.dot(x) < 0) {
      points.push_back(x);
      normals.push_back(n.normalized());
      if (indices) indices->push_back(v);
    }
  }
}

std::vector<Eigen::Vector3d> observed_points(const DepthImage& depth, const Intrinsics& K,
                                             const std::array<double, 4>& box, double ref,
                                             double window, int stride) {
  std::vector<Eigen::Vector3d> pts;
  const int x0 = std::max(0, static_cast<int>(std::floor(box[0])));
  const int y0 = std::max(0, static_cast<int>(std::floor(box[1])));
  const int x1 = std::min(depth.width, static_cast<int>(std::ceil(box[2])));
  const int y1 = std::min(depth.height, static_cast<int>(std::ceil(box[3])));
  for (int v = y0; v < y1; v += stride)
    for (int u = x0; u < x1; u += stride) {
      const float z = depth.metres[static_cast<size_t>(v) * static_cast<size_t>(depth.width) +
                                   static_cast<size_t>(u)];
      if (!(z > 0) || std::abs(z - ref) > window) continue;
      pts.push_back(K.ray(u + 0.5, v + 0.5) * z);
    }
  return pts;
}

}  // namespace hgf::render
