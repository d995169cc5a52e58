#include "labels/mesh.hpp"

#include <tiny_obj_loader.h>

#include <Eigen/Geometry>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <numbers>
#include <set>
#include <sstream>
#include <vector>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/limits.hpp"
#include "core/message.hpp"

namespace hgf::labels {

namespace {

constexpr double kPi = std::numbers::pi;

struct Builder {
  std::vector<Eigen::Vector3d> v, n;
  std::vector<Eigen::Vector3i> f;
  int add(const Eigen::Vector3d& p, const Eigen::Vector3d& nn) {
    v.push_back(p);
    n.push_back(nn.normalized());
    return static_cast<int>(v.size()) - 1;
  }
  // Quad a-b-c-d counter-clockwise seen from outside.
  void quad(int a, int b, int c, int d) {
    f.push_back({a, b, c});
    f.push_back({a, c, d});
  }
  TriMesh done() const {
    TriMesh m;
    m.vertices.resize(static_cast<Eigen::Index>(v.size()), 3);
    m.normals.resize(static_cast<Eigen::Index>(v.size()), 3);
    m.faces.resize(static_cast<Eigen::Index>(f.size()), 3);
    for (size_t i = 0; i < v.size(); ++i) {
      m.vertices.row(static_cast<Eigen::Index>(i)) = v[i];
      m.normals.row(static_cast<Eigen::Index>(i)) = n[i];
    }
    for (size_t i = 0; i < f.size(); ++i) m.faces.row(static_cast<Eigen::Index>(i)) = f[i];
    return m;
  }
};

// A surface of revolution about z from a profile (r(t), z(t)) with normals (nr(t), nz(t)),
// rows from bottom to top. A row with r = 0 is a pole: one vertex and a triangle fan (a ring of
// coincident vertices would leave zero-area triangles that rays slip through).
TriMesh revolve(const std::vector<std::array<double, 4>>& profile, int segments) {
  Builder b;
  std::vector<std::vector<int>> rows;
  for (const auto& [r, z, nr, nz] : profile) {
    std::vector<int> row;
    if (r == 0) {
      row.assign(static_cast<size_t>(segments), b.add({0, 0, z}, {0, 0, nz > 0 ? 1.0 : -1.0}));
    } else {
      for (int s = 0; s < segments; ++s) {
        const double a = 2 * kPi * s / segments;
        row.push_back(
            b.add({r * std::cos(a), r * std::sin(a), z}, {nr * std::cos(a), nr * std::sin(a), nz}));
      }
    }
    rows.push_back(row);
  }
  for (size_t k = 0; k + 1 < rows.size(); ++k)
    for (int s = 0; s < segments; ++s) {
      const auto s0 = static_cast<size_t>(s), s1 = static_cast<size_t>((s + 1) % segments);
      const int a = rows[k][s0], bb = rows[k][s1], c = rows[k + 1][s1], d = rows[k + 1][s0];
      if (a == bb) {
        b.f.push_back({a, c, d});  // bottom pole
      } else if (c == d) {
        b.f.push_back({a, bb, c});  // top pole
      } else {
        b.quad(a, bb, c, d);
      }
    }
  return b.done();
}

// PLY, ASCII or binary little-endian: every element is parsed in order (unknown ones skipped);
// x, y, z of `vertex` and the first list property of `face` (triangulated as a fan) are used.
struct PlyProp {
  std::string name, type, count_type;
  bool list = false;
};
struct PlyElement {
  std::string name;
  long count = 0;
  std::vector<PlyProp> props;
};

int ply_size(const std::string& t, const std::string& path) {
  if (t == "char" || t == "uchar" || t == "int8" || t == "uint8") return 1;
  if (t == "short" || t == "ushort" || t == "int16" || t == "uint16") return 2;
  if (t == "int" || t == "uint" || t == "float" || t == "int32" || t == "uint32" || t == "float32")
    return 4;
  if (t == "double" || t == "float64") return 8;
  throw Error(path + ": unknown PLY property type '" + t + "'");
}

double ply_binary_value(std::istream& f, const std::string& t, const std::string& path) {
  char buf[8];
  const int n = ply_size(t, path);
  hgf::check(static_cast<bool>(f.read(buf, n)), path, "truncated binary PLY data");
  auto get = [&](auto v) {
    std::memcpy(&v, buf, sizeof(v));
    return static_cast<double>(v);
  };
  if (t == "char" || t == "int8") return get(int8_t{});
  if (t == "uchar" || t == "uint8") return get(uint8_t{});
  if (t == "short" || t == "int16") return get(int16_t{});
  if (t == "ushort" || t == "uint16") return get(uint16_t{});
  if (t == "int" || t == "int32") return get(int32_t{});
  if (t == "uint" || t == "uint32") return get(uint32_t{});
  if (t == "float" || t == "float32") return get(float{});
  return get(double{});
}

void read_ply(const std::string& path, double scale, Builder& b) {
  std::ifstream f(path, std::ios::binary);
  hgf::check(f.good(), path, "cannot open file");
  std::string line, format;
  std::getline(f, line);
  hgf::check(line.rfind("ply", 0) == 0, path, "not a PLY file");
  std::vector<PlyElement> elems;
  bool ended = false;
  while (std::getline(f, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream ls(line);
    std::string tok;
    ls >> tok;
    if (tok == "format") {
      ls >> format;
    } else if (tok == "element") {
      PlyElement e;
      ls >> e.name >> e.count;
      hgf::check(!ls.fail() && e.count >= 0 && e.count < (1L << 26), path,
                 "bad element line '" + line + "'");
      elems.push_back(e);
    } else if (tok == "property") {
      hgf::check(!elems.empty(), path, "property before any element");
      PlyProp pr;
      ls >> pr.type;
      if (pr.type == "list") {
        pr.list = true;
        ls >> pr.count_type >> pr.type;
        ply_size(pr.count_type, path);
      }
      ls >> pr.name;
      ply_size(pr.type, path);
      elems.back().props.push_back(pr);
    } else if (tok == "end_header") {
      ended = true;
      break;
    }
  }
  hgf::check(ended, path, "PLY header has no end_header");
  const bool ascii = format == "ascii";
  hgf::check(ascii || format == "binary_little_endian", path,
             "unsupported PLY format '" + format + "' (ascii or binary_little_endian)");
  auto value = [&](const std::string& t) {
    if (!ascii) return ply_binary_value(f, t, path);
    // Read as a word first: `>>` into a double fails alike on the end of the file and on a
    // word that is no number ("nan", "1,5"), and the two need different messages.
    std::string word;
    hgf::check(static_cast<bool>(f >> word), path, "truncated ASCII PLY data");
    char* end = nullptr;
    const double v = std::strtod(word.c_str(), &end);
    hgf::check(end != word.c_str() && *end == '\0', path,
               "ASCII PLY value " + quoted_input(word) + " is not a number");
    hgf::check(std::isfinite(v), path, "ASCII PLY value " + quoted_input(word) + " is not finite");
    return v;
  };
  bool have_vertices = false;
  for (const auto& e : elems) {
    int ix = -1, iy = -1, iz = -1;
    for (size_t k = 0; k < e.props.size(); ++k) {
      if (e.props[k].name == "x") ix = static_cast<int>(k);
      if (e.props[k].name == "y") iy = static_cast<int>(k);
      if (e.props[k].name == "z") iz = static_cast<int>(k);
    }
    if (e.name == "vertex") {
      hgf::check(ix >= 0 && iy >= 0 && iz >= 0, path, "vertex element lacks x, y or z");
      have_vertices = true;
    }
    for (long i = 0; i < e.count; ++i) {
      Eigen::Vector3d p = Eigen::Vector3d::Zero();
      bool face_done = false;
      for (size_t k = 0; k < e.props.size(); ++k) {
        const auto& pr = e.props[k];
        if (!pr.list) {
          const double v = value(pr.type);
          if (static_cast<int>(k) == ix) p.x() = v;
          if (static_cast<int>(k) == iy) p.y() = v;
          if (static_cast<int>(k) == iz) p.z() = v;
          continue;
        }
        const double cnt = value(pr.count_type);
        hgf::check(cnt >= 0 && cnt < 64, path,
                   e.name + " " + std::to_string(i) + ": bad list length");
        std::vector<int> idx(static_cast<size_t>(cnt));
        for (auto& x : idx) {
          // Checked before the cast: a double outside int's range has no int (undefined).
          const double v = value(pr.type);
          hgf::check(v >= 0 && v <= std::numeric_limits<int>::max() && v == std::floor(v), path,
                     e.name + " " + std::to_string(i) + ": list value " + format_number(v) +
                         " is not a vertex index (an integer in [0, 2^31))");
          x = static_cast<int>(v);
        }
        if (e.name == "face" && !face_done) {
          hgf::check(idx.size() >= 3, path,
                     "face " + std::to_string(i) + " has fewer than 3 vertices");
          for (size_t k2 = 1; k2 + 1 < idx.size(); ++k2)
            b.f.push_back({idx[0], idx[k2], idx[k2 + 1]});
          face_done = true;
        }
      }
      if (e.name == "vertex") b.add(scale * p, Eigen::Vector3d::UnitZ());
    }
  }
  hgf::check(have_vertices, path, "PLY has no vertex element");
}

}  // namespace

double TriMesh::area() const {
  double a = 0;
  for (Eigen::Index i = 0; i < faces.rows(); ++i) {
    const Eigen::Vector3d p0 = vertices.row(faces(i, 0)), p1 = vertices.row(faces(i, 1)),
                          p2 = vertices.row(faces(i, 2));
    a += 0.5 * (p1 - p0).cross(p2 - p0).norm();
  }
  return a;
}

double TriMesh::volume() const {
  double vol = 0;
  for (Eigen::Index i = 0; i < faces.rows(); ++i) {
    const Eigen::Vector3d p0 = vertices.row(faces(i, 0)), p1 = vertices.row(faces(i, 1)),
                          p2 = vertices.row(faces(i, 2));
    vol += p0.dot(p1.cross(p2)) / 6;
  }
  return vol;
}

void TriMesh::check(const std::string& where) const {
  hgf::check(vertices.rows() >= 3 && faces.rows() >= 1, where, "mesh has no triangles");
  hgf::check(vertices.allFinite(), where, "mesh has NaN or Inf vertex coordinates");
  hgf::check(faces.minCoeff() >= 0 && faces.maxCoeff() < vertices.rows(), where,
             "face index out of range [0, " + std::to_string(vertices.rows()) + ")");
  hgf::check(normals.rows() == vertices.rows(), where, "normals do not match the vertices");
}

void compute_vertex_normals(TriMesh& m) {
  m.normals = Eigen::MatrixX3d::Zero(m.vertices.rows(), 3);
  for (Eigen::Index i = 0; i < m.faces.rows(); ++i) {
    const Eigen::Vector3d p0 = m.vertices.row(m.faces(i, 0)), p1 = m.vertices.row(m.faces(i, 1)),
                          p2 = m.vertices.row(m.faces(i, 2));
    const Eigen::Vector3d n = (p1 - p0).cross(p2 - p0);  // area-weighted
    for (int k = 0; k < 3; ++k) m.normals.row(m.faces(i, k)) += n.transpose();
  }
  for (Eigen::Index i = 0; i < m.normals.rows(); ++i) {
    const double n = m.normals.row(i).norm();
    if (n > 0) m.normals.row(i) /= n;
  }
}

namespace {

// tinyobjloader reads "v nan" and "v abc" as 0 and truncates "f 1.5 2 3": every vertex and face
// record is checked here first, naming the line.
void check_obj_records(const std::string& path) {
  std::ifstream in(path);
  hgf::check(in.good(), path, "cannot open the mesh file");
  std::string line;
  int64_t lineno = 0, triangles = 0;
  while (std::getline(in, line)) {
    ++lineno;
    if (const auto hash = line.find('#'); hash != std::string::npos) line.resize(hash);
    std::istringstream ls(line);
    std::string tag;
    ls >> tag;
    const auto where = path + ":" + std::to_string(lineno);
    if (tag == "v") {
      std::string tok;
      int n = 0;
      while (ls >> tok) {
        char* end = nullptr;
        const double x = std::strtod(tok.c_str(), &end);
        hgf::check(end != tok.c_str() && *end == '\0' && std::isfinite(x), where,
                   "vertex coordinate " + quoted_input(tok) + " is not a finite number");
        ++n;
      }
      hgf::check(
          n == 3 || n == 4 || n == 6 || n == 7, where,
          "a vertex needs x y z (optionally w or r g b), found " + std::to_string(n) + " numbers");
    } else if (tag == "f") {
      std::string tok;
      int n = 0;
      while (ls >> tok) {
        // i, i/t, i/t/n or i//n: each present index a non-zero integer.
        std::stringstream parts(tok);
        std::string idx;
        bool first = true;
        while (std::getline(parts, idx, '/')) {
          if (idx.empty() && !first) continue;
          char* end = nullptr;
          errno = 0;
          const long v = std::strtol(idx.c_str(), &end, 10);
          hgf::check(!idx.empty() && *end == '\0' && v != 0, where,
                     "face index " + quoted_input(tok) + " is not a non-zero integer");
          // tinyobjloader reads indices as int and wraps larger ones onto real vertices.
          hgf::check(errno != ERANGE && v >= -2147483647L && v <= 2147483647L, where,
                     "face index " + quoted_input(tok) + " is out of range");
          first = false;
        }
        ++n;
      }
      hgf::check(n >= 3, where, "a face needs at least 3 vertices, found " + std::to_string(n));
      // Counted here, before tinyobjloader builds the whole mesh in memory.
      triangles += n - 2;
      hgf::check(triangles <= limits::kMaxMeshFaces, where,
                 "the mesh has more than " + std::to_string(limits::kMaxMeshFaces) +
                     " triangles, the limit (decimate it)");
    }
  }
}

}  // namespace

void validate_object_mesh(TriMesh& m, const std::string& where) {
  m.check(where);
  const Eigen::Vector3d lo = m.vertices.colwise().minCoeff(), hi = m.vertices.colwise().maxCoeff();
  const double extent = (hi - lo).norm();
  hgf::check(extent >= 1e-3 && extent <= 10.0, where,
             "the mesh spans " + std::to_string(extent) +
                 " m; an object must span 1 mm to 10 m (wrong --scale or units?)");
  // Triangles without area (coincident or collinear vertices) are dropped: ray casting and
  // collision checks must not see them.
  std::vector<Eigen::Vector3i> kept;
  for (Eigen::Index i = 0; i < m.faces.rows(); ++i) {
    const Eigen::Vector3d a = m.vertices.row(m.faces(i, 0)), b = m.vertices.row(m.faces(i, 1)),
                          c = m.vertices.row(m.faces(i, 2));
    if ((b - a).cross(c - a).norm() > 1e-12 * extent * extent)
      kept.push_back(m.faces.row(i).transpose());
  }
  hgf::check(!kept.empty(), where, "every triangle of the mesh is degenerate (no area)");
  // A face repeated (the same three corners, in the same turning order; the opposite order is
  // the other side of a sheet and is kept) adds nothing to the surface but costs every
  // collision query: coincident triangles cannot be separated by a bounding-volume tree, and
  // 200 000 copies of a cube's faces made one object take hours. Repeats are dropped.
  {
    std::set<std::array<double, 9>> seen;
    std::vector<Eigen::Vector3i> unique;
    unique.reserve(kept.size());
    for (const auto& f : kept) {
      std::array<Eigen::Vector3d, 3> p = {m.vertices.row(f[0]), m.vertices.row(f[1]),
                                          m.vertices.row(f[2])};
      const auto less = [](const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
        return std::lexicographical_compare(a.data(), a.data() + 3, b.data(), b.data() + 3);
      };
      // The rotation of the corners that starts at the smallest keeps the turning order.
      const int first = less(p[1], p[0]) ? (less(p[2], p[1]) ? 2 : 1) : (less(p[2], p[0]) ? 2 : 0);
      std::array<double, 9> key;
      for (int k = 0; k < 3; ++k)
        for (int c = 0; c < 3; ++c) key[static_cast<size_t>(3 * k + c)] = p[(first + k) % 3][c];
      if (seen.insert(key).second) unique.push_back(f);
    }
    kept.swap(unique);
  }
  if (static_cast<Eigen::Index>(kept.size()) < m.faces.rows()) {
    m.faces.resize(static_cast<Eigen::Index>(kept.size()), 3);
    for (size_t i = 0; i < kept.size(); ++i)
      m.faces.row(static_cast<Eigen::Index>(i)) = kept[i].transpose();
    compute_vertex_normals(m);
  }
  // Outward faces (counter-clockwise seen from outside) give a positive volume; an inside-out
  // mesh would make every surface normal point inwards and every label fail. The signed volume
  // means this only for a closed mesh (every edge shared by exactly two faces); an open scan or
  // sheet is not judged.
  // Per undirected edge: the faces that share it, and the sum of the directions they run it in
  // (+1 from the smaller index, -1 towards it).
  std::map<std::pair<int, int>, std::pair<int, int>> edges;
  for (Eigen::Index i = 0; i < m.faces.rows(); ++i)
    for (int k = 0; k < 3; ++k) {
      const int a = m.faces(i, k), b = m.faces(i, (k + 1) % 3);
      auto& e = edges[{std::min(a, b), std::max(a, b)}];
      ++e.first;
      e.second += a < b ? 1 : -1;
    }
  bool closed = true;
  int64_t shared = 0, same_way = 0;
  std::pair<int, int> first_bad{-1, -1};
  for (const auto& [e, use] : edges) {
    closed = closed && use.first == 2;
    if (use.first != 2) continue;
    ++shared;
    // Two faces of one consistent winding run a shared edge in opposite directions; one face
    // flipped runs it the same way as its neighbour, and its normal points the wrong way.
    if (use.second != 0 && ++same_way == 1) first_bad = e;
  }
  hgf::check(same_way == 0, where,
             "the faces are wound inconsistently: " + std::to_string(same_way) + " of the " +
                 std::to_string(shared) +
                 " edges shared by two faces run the same way in both (first: vertices " +
                 std::to_string(first_bad.first + 1) + " and " +
                 std::to_string(first_bad.second + 1) +
                 ", 1-based), so some normals point inwards; orient the faces consistently");
  const double box = (hi - lo).prod(), vol = m.volume();
  hgf::check(!(closed && vol < 0 && -vol > 1e-3 * box), where,
             "the mesh is inside out (signed volume " + std::to_string(vol) +
                 " m³ < 0): its faces are wound clockwise seen from outside; reverse them");
}

TriMesh load_mesh(const std::string& path, double scale) {
  hgf::check(std::isfinite(scale) && scale > 0, path,
             "mesh scale must be positive, got " + std::to_string(scale));
  // A folder, FIFO or link to /dev/zero is refused before anything is read.
  hgf::fs::check_regular_file(path, "the mesh file");
  const auto ext = path.size() >= 4 ? path.substr(path.size() - 4) : "";
  Builder b;
  if (ext == ".obj" || ext == ".OBJ") {
    check_obj_records(path);
    tinyobj::ObjReader reader;
    tinyobj::ObjReaderConfig cfg;
    cfg.triangulate = true;
    if (!reader.ParseFromFile(path, cfg))
      throw Error(path + ": cannot read OBJ: " + reader.Error());
    const auto& attrib = reader.GetAttrib();
    for (size_t i = 0; i + 2 < attrib.vertices.size(); i += 3)
      b.add(scale *
                Eigen::Vector3d(attrib.vertices[i], attrib.vertices[i + 1], attrib.vertices[i + 2]),
            Eigen::Vector3d::UnitZ());
    for (const auto& shape : reader.GetShapes()) {
      for (size_t k = 0; k + 2 < shape.mesh.indices.size(); k += 3)
        b.f.push_back({shape.mesh.indices[k].vertex_index, shape.mesh.indices[k + 1].vertex_index,
                       shape.mesh.indices[k + 2].vertex_index});
    }
  } else if (ext == ".ply" || ext == ".PLY") {
    read_ply(path, scale, b);
  } else {
    throw Error(path + ": unknown mesh format (expected .obj or .ply)");
  }
  hgf::check(static_cast<int64_t>(b.f.size()) <= limits::kMaxMeshFaces, path,
             "the mesh has " + std::to_string(b.f.size()) + " triangles, above the limit of " +
                 std::to_string(limits::kMaxMeshFaces) + " (decimate it)");
  TriMesh m = b.done();
  m.check(path);
  compute_vertex_normals(m);
  validate_object_mesh(m, path);
  return m;
}

TriMesh make_box(const Eigen::Vector3d& size) {
  Builder b;
  const Eigen::Vector3d h = size / 2;
  for (int axis = 0; axis < 3; ++axis)
    for (int sgn : {-1, 1}) {
      Eigen::Vector3d n = Eigen::Vector3d::Zero();
      n[axis] = sgn;
      const int u = (axis + 1) % 3, v = (axis + 2) % 3;  // u x v = +axis
      int ids[4];
      const int cu[4] = {-1, 1, 1, -1}, cv[4] = {-1, -1, 1, 1};
      for (int k = 0; k < 4; ++k) {
        Eigen::Vector3d p;
        p[axis] = sgn * h[axis];
        p[u] = cu[k] * h[u];
        p[v] = cv[k] * h[v];
        ids[k] = b.add(p, n);
      }
      if (sgn > 0)
        b.quad(ids[0], ids[1], ids[2], ids[3]);
      else
        b.quad(ids[0], ids[3], ids[2], ids[1]);
    }
  return b.done();
}

TriMesh make_cylinder(double radius, double height, int segments) {
  const double h = height / 2;
  // Side (radial normals), then the caps with their own vertices (normals ±z).
  TriMesh side = revolve({{radius, -h, 1, 0}, {radius, h, 1, 0}}, segments);
  Builder b;
  for (Eigen::Index i = 0; i < side.vertices.rows(); ++i)
    b.add(side.vertices.row(i), side.normals.row(i));
  for (Eigen::Index i = 0; i < side.faces.rows(); ++i) b.f.push_back(side.faces.row(i));
  for (int sgn : {-1, 1}) {
    const int c = b.add({0, 0, sgn * h}, {0, 0, static_cast<double>(sgn)});
    std::vector<int> ring;
    for (int s = 0; s < segments; ++s) {
      const double a = 2 * kPi * s / segments;
      ring.push_back(b.add({radius * std::cos(a), radius * std::sin(a), sgn * h},
                           {0, 0, static_cast<double>(sgn)}));
    }
    for (int s = 0; s < segments; ++s) {
      const int a = ring[static_cast<size_t>(s)], n = ring[static_cast<size_t>((s + 1) % segments)];
      if (sgn > 0)
        b.f.push_back({c, a, n});
      else
        b.f.push_back({c, n, a});
    }
  }
  return b.done();
}

TriMesh make_sphere(double radius, int rings, int segments) {
  std::vector<std::array<double, 4>> prof;
  for (int k = 0; k <= rings; ++k) {
    const double t = -kPi / 2 + kPi * k / rings;
    const double c = std::cos(t), s = std::sin(t);
    prof.push_back({k == 0 || k == rings ? 0.0 : radius * c, radius * s, c, s});
  }
  return revolve(prof, segments);
}

TriMesh make_capsule(double radius, double height, int rings, int segments) {
  std::vector<std::array<double, 4>> prof;
  const double h = height / 2;
  for (int k = 0; k <= rings; ++k) {  // bottom hemisphere
    const double t = -kPi / 2 + kPi / 2 * k / rings;
    prof.push_back(
        {k == 0 ? 0.0 : radius * std::cos(t), -h + radius * std::sin(t), std::cos(t), std::sin(t)});
  }
  for (int k = 0; k <= rings; ++k) {  // top hemisphere
    const double t = kPi / 2 * k / rings;
    prof.push_back({k == rings ? 0.0 : radius * std::cos(t), h + radius * std::sin(t), std::cos(t),
                    std::sin(t)});
  }
  return revolve(prof, segments);
}

TriMesh make_plate(const Eigen::Vector2d& size, double thickness) {
  return make_box({size.x(), size.y(), thickness});
}

TriMesh make_torus(double major, double minor, int rings, int segments) {
  Builder b;
  std::vector<std::vector<int>> grid;
  for (int i = 0; i < rings; ++i) {
    const double u = 2 * kPi * i / rings;
    std::vector<int> row;
    for (int j = 0; j < segments; ++j) {
      const double v = 2 * kPi * j / segments;
      const Eigen::Vector3d n(std::cos(v) * std::cos(u), std::cos(v) * std::sin(u), std::sin(v));
      const Eigen::Vector3d c(major * std::cos(u), major * std::sin(u), 0);
      row.push_back(b.add(c + minor * n, n));
    }
    grid.push_back(row);
  }
  for (int i = 0; i < rings; ++i)
    for (int j = 0; j < segments; ++j) {
      const int i1 = (i + 1) % rings, j1 = (j + 1) % segments;
      b.quad(grid[static_cast<size_t>(i)][static_cast<size_t>(j)],
             grid[static_cast<size_t>(i1)][static_cast<size_t>(j)],
             grid[static_cast<size_t>(i1)][static_cast<size_t>(j1)],
             grid[static_cast<size_t>(i)][static_cast<size_t>(j1)]);
    }
  return b.done();
}

}  // namespace hgf::labels
