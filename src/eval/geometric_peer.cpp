#include "eval/geometric_peer.hpp"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "core/rng.hpp"

namespace hgf::eval {

std::vector<PeerGrasp> geometric_grasps(const std::vector<Eigen::Vector3d>& all,
                                        const Eigen::Vector3d& camera, const labels::Gripper& g,
                                        const GeometricPeerOptions& o) {
  std::vector<Eigen::Vector3d> pts;
  const size_t stride = std::max<size_t>(
      1, all.size() / static_cast<size_t>(o.max_points) + (all.size() % o.max_points != 0));
  for (size_t i = 0; i < all.size(); i += stride) pts.push_back(all[i]);
  const size_t n = pts.size();
  if (n < static_cast<size_t>(std::max(o.min_points, 4))) return {};
  // Normals by PCA over the nearest neighbours (brute force: n is at most max_points).
  std::vector<Eigen::Vector3d> normals(n);
  std::vector<std::pair<double, size_t>> d(n);
  const size_t k = std::min<size_t>(static_cast<size_t>(o.normal_neighbours), n);
  for (size_t i = 0; i < n; ++i) {
    for (size_t j = 0; j < n; ++j) d[j] = {(pts[j] - pts[i]).squaredNorm(), j};
    std::partial_sort(d.begin(), d.begin() + static_cast<std::ptrdiff_t>(k), d.end());
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (size_t a = 0; a < k; ++a) mean += pts[d[a].second];
    mean /= static_cast<double>(k);
    Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
    for (size_t a = 0; a < k; ++a) {
      const Eigen::Vector3d e = pts[d[a].second] - mean;
      C += e * e.transpose();
    }
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
    Eigen::Vector3d nv = es.eigenvectors().col(0);
    if (nv.dot(camera - pts[i]) < 0) nv = -nv;  // outward = towards the camera
    normals[i] = nv;
  }
  const double half_open = g.max_opening / 2, tip = g.finger_tip_depth;
  const double fz0 = tip - g.finger_length, pz0 = fz0 - g.palm_size.z();
  Rng rng = Rng::of(o.seed, stream::kPeer, 0);
  std::vector<PeerGrasp> out;
  std::vector<Eigen::Vector3d> q(n);
  for (int s = 0; s < o.seeds; ++s) {
    const size_t i = static_cast<size_t>(rng.integer(static_cast<int64_t>(n)));
    const Eigen::Vector3d z = -normals[i];  // approach into the surface
    Eigen::Vector3d u = z.unitOrthogonal(), v = z.cross(u);
    for (int a = 0; a < o.closing_axes; ++a) {
      const double th = std::numbers::pi * a / o.closing_axes;
      const Eigen::Vector3d x = std::cos(th) * u + std::sin(th) * v, y = z.cross(x);
      Eigen::Matrix3d R;
      R << x, y, z;
      for (size_t j = 0; j < n; ++j) q[j] = R.transpose() * (pts[j] - pts[i]);
      // Deepest TCP offset along z without a point in a finger or the palm (fully open).
      PeerGrasp best;
      bool found = false;
      for (double depth = 0; depth <= g.finger_length; depth += o.depth_step) {
        double xmin = 1e9, xmax = -1e9;
        int support = 0;
        bool collide = false;
        for (size_t j = 0; j < n && !collide; ++j) {
          const Eigen::Vector3d p = q[j] - Eigen::Vector3d(0, 0, depth);
          if (p.z() > tip) continue;  // beyond the fingertips
          const bool in_y = std::abs(p.y()) <= g.finger_width / 2;
          if (p.z() >= fz0) {
            if (!in_y) continue;
            if (std::abs(p.x()) < half_open) {
              xmin = std::min(xmin, p.x()), xmax = std::max(xmax, p.x());
              ++support;
            } else if (std::abs(p.x()) <= half_open + g.finger_thickness) {
              collide = true;
            }
          } else if (p.z() >= pz0 && std::abs(p.x()) <= g.palm_size.x() / 2 &&
                     std::abs(p.y()) <= g.palm_size.y() / 2) {
            collide = true;
          }
        }
        if (collide) break;  // deeper only collides more
        if (support < o.min_points || xmax - xmin + 2 * g.collision_margin > g.max_opening)
          continue;
        // Centred on the points between the fingers: the fingers and palm must stay clear there.
        const double c = 0.5 * (xmin + xmax);
        for (size_t j = 0; j < n && !collide; ++j) {
          const Eigen::Vector3d p = q[j] - Eigen::Vector3d(c, 0, depth);
          if (p.z() > tip) continue;
          if (p.z() >= fz0)
            collide = std::abs(p.y()) <= g.finger_width / 2 && std::abs(p.x()) >= half_open &&
                      std::abs(p.x()) <= half_open + g.finger_thickness;
          else
            collide = p.z() >= pz0 && std::abs(p.x()) <= g.palm_size.x() / 2 &&
                      std::abs(p.y()) <= g.palm_size.y() / 2;
        }
        if (!collide) {
          best.support = support;
          best.width = xmax - xmin;
          Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
          T.topLeftCorner<3, 3>() = R;
          T.block<3, 1>(0, 3) = pts[i] + depth * z + c * x;
          best.T_frame_grasp = T;
          found = true;
        }
      }
      if (found) out.push_back(best);
    }
  }
  std::stable_sort(out.begin(), out.end(),
                   [](const PeerGrasp& a, const PeerGrasp& b) { return a.support > b.support; });
  if (out.size() > static_cast<size_t>(o.grasps)) out.resize(static_cast<size_t>(o.grasps));
  return out;
}

}  // namespace hgf::eval
