#include "labels/antipodal.hpp"

#include <fcl/geometry/bvh/BVH_model.h>
#include <fcl/geometry/shape/box.h>
#include <fcl/math/bv/OBBRSS.h>
#include <fcl/narrowphase/collision.h>

#include <cmath>
#include <map>
#include <random>

#include "core/error.hpp"
#include "core/limits.hpp"

namespace hgf::labels {

struct GripperCollision::Impl {
  std::shared_ptr<fcl::BVHModel<fcl::OBBRSSd>> model;
  std::unique_ptr<fcl::CollisionObjectd> object;
  Gripper gripper;
  const TriMesh* mesh = nullptr;
};

GripperCollision::GripperCollision(const TriMesh& mesh, const Gripper& gripper)
    : impl_(std::make_unique<Impl>()) {
  mesh.check("GripperCollision");
  impl_->gripper = gripper;
  impl_->model = std::make_shared<fcl::BVHModel<fcl::OBBRSSd>>();
  std::vector<fcl::Vector3d> pts;
  std::vector<fcl::Triangle> tris;
  for (Eigen::Index i = 0; i < mesh.vertices.rows(); ++i)
    pts.emplace_back(mesh.vertices.row(i).transpose());
  for (Eigen::Index i = 0; i < mesh.faces.rows(); ++i)
    tris.emplace_back(static_cast<size_t>(mesh.faces(i, 0)), static_cast<size_t>(mesh.faces(i, 1)),
                      static_cast<size_t>(mesh.faces(i, 2)));
  impl_->model->beginModel();
  impl_->model->addSubModel(pts, tris);
  impl_->model->endModel();
  impl_->object =
      std::make_unique<fcl::CollisionObjectd>(impl_->model, fcl::Transform3d::Identity());
}

GripperCollision::~GripperCollision() = default;

bool GripperCollision::collides(const Eigen::Isometry3d& T, double width) const {
  for (const auto& b : impl_->gripper.boxes(width)) {
    auto shape = std::make_shared<fcl::Boxd>(b.size.x(), b.size.y(), b.size.z());
    fcl::Transform3d tf = fcl::Transform3d::Identity();
    const Eigen::Isometry3d world = T * b.pose;
    tf.linear() = world.linear();
    tf.translation() = world.translation();
    fcl::CollisionObjectd box(shape, tf);
    fcl::CollisionRequestd req;
    fcl::CollisionResultd res;
    fcl::collide(impl_->object.get(), &box, req, res);
    if (res.isCollision()) return true;
  }
  return false;
}

namespace {

// Unit vector within `cone` of `axis`, uniform on the spherical cap.
Eigen::Vector3d perturb(const Eigen::Vector3d& axis, double cone, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> U(0, 1);
  const double cz = 1 - U(rng) * (1 - std::cos(cone));
  const double phi = 2 * std::numbers::pi * U(rng);
  const double sz = std::sqrt(std::max(0.0, 1 - cz * cz));
  Eigen::Vector3d a = axis.unitOrthogonal(), b = axis.cross(a);
  return (cz * axis + sz * (std::cos(phi) * a + std::sin(phi) * b)).normalized();
}

}  // namespace

AntipodalResult sample_antipodal(const RayCaster& caster, const Gripper& gripper,
                                 const AntipodalOptions& o) {
  gripper.validate("sample_antipodal(gripper)");
  check(o.num_points > 0 && o.rays_per_point > 0 && o.approaches > 0, "sample_antipodal",
        "num_points, rays_per_point and approaches must be positive");
  const long double poses =
      static_cast<long double>(o.num_points) * o.rays_per_point * o.approaches;
  check(poses <= limits::kMaxAntipodalPoses, "sample_antipodal",
        "points x rays per point x approaches = " + std::to_string(o.num_points) + " x " +
            std::to_string(o.rays_per_point) + " x " + std::to_string(o.approaches) +
            " gripper poses to check, above the limit of " +
            std::to_string(limits::kMaxAntipodalPoses) + " (fewer --points or --approaches)");
  check(o.friction > 0 && o.cone >= 0 && o.cone < std::numbers::pi / 2, "sample_antipodal",
        "friction must be > 0 and cone in [0, π/2)");
  const TriMesh& m = caster.mesh();
  const GripperCollision coll(m, gripper);
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> U(0, 1);
  // Area-weighted face choice.
  std::vector<double> area(static_cast<size_t>(m.faces.rows()));
  for (Eigen::Index i = 0; i < m.faces.rows(); ++i) {
    const Eigen::Vector3d p0 = m.vertices.row(m.faces(i, 0)), p1 = m.vertices.row(m.faces(i, 1)),
                          p2 = m.vertices.row(m.faces(i, 2));
    area[static_cast<size_t>(i)] = 0.5 * (p1 - p0).cross(p2 - p0).norm();
  }
  std::discrete_distribution<int> pick(area.begin(), area.end());
  const double cos_fc = std::cos(std::atan(o.friction));

  AntipodalResult out;
  for (int64_t s = 0; s < o.num_points; ++s) {
    const int f = pick(rng);
    double a = U(rng), b = U(rng);
    if (a + b > 1) a = 1 - a, b = 1 - b;
    const auto F = m.faces.row(f);
    const Eigen::Vector3d p = (1 - a - b) * m.vertices.row(F(0)).transpose() +
                              a * m.vertices.row(F(1)).transpose() +
                              b * m.vertices.row(F(2)).transpose();
    Eigen::Vector3d np = (1 - a - b) * m.normals.row(F(0)).transpose() +
                         a * m.normals.row(F(1)).transpose() + b * m.normals.row(F(2)).transpose();
    np.normalize();
    for (int r = 0; r < o.rays_per_point; ++r) {
      const Eigen::Vector3d d = perturb(-np, o.cone, rng);
      ++out.stats.rays;
      const auto hit = caster.closest(p, d, 1e-5, gripper.max_opening + 1e-9);
      if (!hit || hit->normal.dot(d) <= 0) continue;  // must leave the object there
      const Eigen::Vector3d q = hit->point;
      const double w = (q - p).norm();
      if (w < o.min_width || w > gripper.max_opening) continue;
      ++out.stats.pairs;
      const Eigen::Vector3d c = (q - p) / w;  // closing axis, from p to q
      if ((-np).dot(c) < cos_fc || hit->normal.dot(c) < cos_fc) continue;
      ++out.stats.antipodal;
      const Eigen::Vector3d ea = c.unitOrthogonal(), eb = c.cross(ea);
      const double off = 2 * std::numbers::pi * U(rng);
      for (int k = 0; k < o.approaches; ++k) {
        const double al = off + 2 * std::numbers::pi * k / o.approaches;
        const Eigen::Vector3d z = std::cos(al) * ea + std::sin(al) * eb;
        Eigen::Matrix3d R;
        R.col(0) = c;
        R.col(1) = z.cross(c);
        R.col(2) = z;
        Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
        T.linear() = R;
        T.translation() = (p + q) / 2;
        ++out.stats.tried;
        if (coll.collides(T, w)) continue;
        // FCL tests surfaces only: also refuse fingers or palm entirely inside the object.
        bool buried = false;
        for (const auto& bx : gripper.boxes(w))
          buried = buried || caster.inside(T * bx.pose.translation());
        if (buried) continue;
        out.grasps.push_back({T, w, {p, q}});
      }
    }
  }
  out.stats.accepted = static_cast<int64_t>(out.grasps.size());
  return out;
}

ContactMatch match_contacts(const std::array<Eigen::Vector3d, 2>& jaw_points,
                            const Eigen::MatrixX3d& hand_vertices,
                            const std::vector<bool>& in_contact, const std::vector<int>& regions,
                            double radius) {
  check(static_cast<Eigen::Index>(in_contact.size()) == hand_vertices.rows() &&
            static_cast<Eigen::Index>(regions.size()) == hand_vertices.rows(),
        "match_contacts", "in_contact and regions must have one entry per hand vertex");
  check(std::isfinite(radius) && radius > 0, "match_contacts", "radius must be positive");
  ContactMatch out;
  for (size_t j = 0; j < 2; ++j) {
    std::map<int, int> votes;
    for (Eigen::Index v = 0; v < hand_vertices.rows(); ++v) {
      if (!in_contact[static_cast<size_t>(v)]) continue;
      if ((hand_vertices.row(v).transpose() - jaw_points[j]).norm() <= radius)
        ++votes[regions[static_cast<size_t>(v)]];
    }
    for (const auto& [r, n] : votes)  // ascending region id: ties keep the smaller id
      if (n > out.jaws[j].votes) out.jaws[j] = {r, n};
  }
  out.accepted = out.jaws[0].region >= 0 && out.jaws[1].region >= 0 &&
                 out.jaws[0].region != out.jaws[1].region;
  return out;
}

}  // namespace hgf::labels
