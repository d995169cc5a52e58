#include "labels/raycast.hpp"

#include <embree3/rtcore.h>

#include <Eigen/Geometry>
#include <limits>

#include "core/error.hpp"

namespace hgf::labels {

struct RayCaster::Impl {
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
  ~Impl() {
    if (scene) rtcReleaseScene(scene);
    if (device) rtcReleaseDevice(device);
  }
};

RayCaster::RayCaster(const TriMesh& mesh) : impl_(std::make_unique<Impl>()), mesh_(mesh) {
  mesh_.check("RayCaster");
  impl_->device = rtcNewDevice(nullptr);
  check(impl_->device != nullptr, "RayCaster", "cannot create an Embree device");
  impl_->scene = rtcNewScene(impl_->device);
  rtcSetSceneFlags(impl_->scene, RTC_SCENE_FLAG_ROBUST);
  RTCGeometry g = rtcNewGeometry(impl_->device, RTC_GEOMETRY_TYPE_TRIANGLE);
  auto* vb = static_cast<float*>(
      rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float),
                              static_cast<size_t>(mesh_.vertices.rows())));
  auto* ib = static_cast<unsigned*>(
      rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned),
                              static_cast<size_t>(mesh_.faces.rows())));
  check(vb != nullptr && ib != nullptr, "RayCaster", "cannot allocate Embree buffers");
  for (Eigen::Index i = 0; i < mesh_.vertices.rows(); ++i)
    for (int k = 0; k < 3; ++k) vb[3 * i + k] = static_cast<float>(mesh_.vertices(i, k));
  for (Eigen::Index i = 0; i < mesh_.faces.rows(); ++i)
    for (int k = 0; k < 3; ++k) ib[3 * i + k] = static_cast<unsigned>(mesh_.faces(i, k));
  rtcCommitGeometry(g);
  rtcAttachGeometry(impl_->scene, g);
  rtcReleaseGeometry(g);
  rtcCommitScene(impl_->scene);
}

RayCaster::~RayCaster() = default;

std::optional<Hit> RayCaster::closest(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir_in,
                                      double t_min, double t_max) const {
  const Eigen::Vector3d dir = dir_in.normalized();
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  RTCRayHit rh{};
  rh.ray.org_x = static_cast<float>(origin.x());
  rh.ray.org_y = static_cast<float>(origin.y());
  rh.ray.org_z = static_cast<float>(origin.z());
  rh.ray.dir_x = static_cast<float>(dir.x());
  rh.ray.dir_y = static_cast<float>(dir.y());
  rh.ray.dir_z = static_cast<float>(dir.z());
  rh.ray.tnear = static_cast<float>(t_min);
  rh.ray.tfar = static_cast<float>(std::min(t_max, 1e30));
  rh.ray.mask = 0xFFFFFFFFu;
  rh.ray.flags = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(impl_->scene, &ctx, &rh);
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return std::nullopt;
  Hit h;
  h.face = static_cast<int>(rh.hit.primID);
  const auto f = mesh_.faces.row(h.face);
  const Eigen::Vector3d p0 = mesh_.vertices.row(f(0)), p1 = mesh_.vertices.row(f(1)),
                        p2 = mesh_.vertices.row(f(2));
  // Recompute the hit in double precision on the triangle Embree found (barycentrics u, v).
  const double u = rh.hit.u, v = rh.hit.v;
  h.point = (1 - u - v) * p0 + u * p1 + v * p2;
  h.t = (h.point - origin).dot(dir);
  h.face_normal = (p1 - p0).cross(p2 - p0).normalized();
  Eigen::Vector3d n = (1 - u - v) * mesh_.normals.row(f(0)).transpose() +
                      u * mesh_.normals.row(f(1)).transpose() +
                      v * mesh_.normals.row(f(2)).transpose();
  h.normal = n.norm() > 0 ? n.normalized() : h.face_normal;
  return h;
}

std::vector<Hit> RayCaster::all(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                                double t_max) const {
  std::vector<Hit> out;
  double t0 = 0;
  for (int guard = 0; guard < 1000; ++guard) {
    const auto h = closest(origin, dir, t0, t_max);
    if (!h) break;
    out.push_back(*h);
    t0 = std::max(h->t, t0) + 1e-6;
  }
  return out;
}

bool RayCaster::inside(const Eigen::Vector3d& p) const {
  // A direction unlikely to graze edges of axis-aligned or revolved meshes.
  const Eigen::Vector3d d = Eigen::Vector3d(0.5773, 0.5987, 0.5555).normalized();
  return all(p, d).size() % 2 == 1;
}

}  // namespace hgf::labels
