// labels/: offline grasp supervision (the paper's "Data preparation"): object meshes, ray
// casting, the parallel-jaw gripper, antipodal grasp sampling and region-conditioned contact
// matching. Torch-free (Eigen, Embree 3, FCL), so it runs in data-generation workers and fuzzers.
#pragma once

#include <Eigen/Core>

#include <string>

namespace hgf::labels {

// A triangle mesh in metres. `normals` are per-vertex unit normals: analytic for the procedural
// primitives (vertices are duplicated along sharp edges so the normals stay exact), area-weighted
// face normals for loaded meshes. Faces are counter-clockwise seen from outside.
struct TriMesh {
  Eigen::MatrixX3d vertices;
  Eigen::MatrixX3i faces;
  Eigen::MatrixX3d normals;

  double area() const;
  // Signed volume by the divergence theorem (positive when outward-oriented and closed).
  double volume() const;
  void check(const std::string& where) const;  // indices in range, finite, unit normals
};

// OBJ (tinyobjloader) or ASCII/binary-little-endian PLY, chosen by extension; positions are
// multiplied by `scale` (e.g. 0.001 for millimetre files). Errors name the file.
TriMesh load_mesh(const std::string& path, double scale = 1.0);
// The geometry checks of every loaded object (after TriMesh::check): an extent of 1 mm to 10 m
// (catches a wrong --scale before it reaches Embree or MuJoCo), zero-area triangles dropped
// (refused if none remain), and, for a closed mesh, not inside out (signed volume < 0 beyond
// 0.1 % of the bounding box; an open surface is not judged). Errors name `where`.
void validate_object_mesh(TriMesh& m, const std::string& where);
// Recomputes area-weighted vertex normals from the faces.
void compute_vertex_normals(TriMesh& m);

// Procedural primitives centred at the origin, with analytic normals.
TriMesh make_box(const Eigen::Vector3d& size);                           // full extents
TriMesh make_cylinder(double radius, double height, int segments = 48);  // axis z
TriMesh make_sphere(double radius, int rings = 24, int segments = 48);
TriMesh make_capsule(double radius, double height, int rings = 12,
                     int segments = 48);  // axis z, height of the straight part
TriMesh make_plate(const Eigen::Vector2d& size, double thickness);  // thin box, normal z
TriMesh make_torus(double major, double minor, int rings = 48,
                   int segments = 24);  // handle, axis z

}  // namespace hgf::labels
