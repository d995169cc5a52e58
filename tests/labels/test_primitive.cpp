// Analytic primitives (labels/primitive.hpp): the exact SDF and inside test against a brute-force
// distance to a dense sample of the primitive's own triangulated surface.
#include "labels/primitive.hpp"

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include <cmath>
#include <random>

#include "labels/mesh.hpp"
#include "labels/raycast.hpp"

namespace hgf::labels {
namespace {

using Eigen::Vector3d;

// Area-weighted points on the mesh surface (independent of the SDF code).
std::vector<Vector3d> surface_points(const labels::TriMesh& m, int n, std::mt19937_64& rng) {
  std::vector<double> cum;
  double tot = 0;
  for (Eigen::Index f = 0; f < m.faces.rows(); ++f) {
    const Vector3d a = m.vertices.row(m.faces(f, 0)), b = m.vertices.row(m.faces(f, 1)),
                   c = m.vertices.row(m.faces(f, 2));
    tot += 0.5 * (b - a).cross(c - a).norm();
    cum.push_back(tot);
  }
  std::uniform_real_distribution<double> U(0, 1);
  std::vector<Vector3d> pts;
  for (int i = 0; i < n; ++i) {
    const auto f = static_cast<Eigen::Index>(
        std::lower_bound(cum.begin(), cum.end(), U(rng) * tot) - cum.begin());
    double u = U(rng), v = U(rng);
    if (u + v > 1) u = 1 - u, v = 1 - v;
    const Vector3d a = m.vertices.row(m.faces(f, 0)), b = m.vertices.row(m.faces(f, 1)),
                   c = m.vertices.row(m.faces(f, 2));
    pts.push_back(a + u * (b - a) + v * (c - a));
  }
  return pts;
}

TEST(Primitive, SdfMatchesBruteForceDistanceAndInsideTest) {
  const std::vector<Primitive> prims = {{Primitive::Kind::Box, {0.06, 0.03, 0.02}},
                                        {Primitive::Kind::Cylinder, {0.02, 0.08, 0}},
                                        {Primitive::Kind::Sphere, {0.03, 0, 0}},
                                        {Primitive::Kind::Capsule, {0.01, 0.05, 0}},
                                        {Primitive::Kind::Torus, {0.03, 0.008, 0}}};
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> U(-1, 1);
  for (const auto& p : prims) {
    SCOPED_TRACE(p.describe());
    const auto mesh = p.mesh();
    const labels::RayCaster caster(mesh);
    const auto surf = surface_points(mesh, 40000, rng);
    const double R = p.bounding_radius() + 0.01;
    for (int i = 0; i < 150; ++i) {
      const Vector3d x(R * U(rng), R * U(rng), R * U(rng));
      const double d = p.sdf(x);
      double best = 1e9;
      for (const auto& s : surf) best = std::min(best, (s - x).norm());
      EXPECT_NEAR(std::abs(d), best, 1.0e-3) << "at " << x.transpose();
      if (std::abs(d) > 1e-3) {
        EXPECT_EQ(d < 0, caster.inside(x)) << "at " << x.transpose();
      }
    }
    EXPECT_GT(p.sdf(Vector3d(R, R, R)), 0);
  }
}

}  // namespace
}  // namespace hgf::labels
