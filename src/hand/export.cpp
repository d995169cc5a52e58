#include "hand/export.hpp"

#include <ATen/ATen.h>

#include <cmath>
#include <fstream>
#include <iomanip>
#include <sstream>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/json_io.hpp"
#include "core/limits.hpp"
#include "hand/procedural.hpp"
#include "render/raster.hpp"

namespace hgf::hand {

void write_mesh(const std::string& path, const at::Tensor& vertices, const at::Tensor& faces,
                const at::Tensor& regions) {
  const auto ext = path.size() >= 4 ? path.substr(path.size() - 4) : "";
  check(ext == ".obj" || ext == ".ply", path, "unknown mesh format (expected .obj or .ply)");
  const auto V = vertices.to(at::kDouble).contiguous();
  const auto F = faces.to(at::kLong).contiguous();
  check(V.dim() == 2 && V.size(1) == 3, path,
        "vertices must be [N, 3], got " + c10::str(V.sizes()));
  auto v = V.accessor<double, 2>();
  auto f = F.accessor<int64_t, 2>();
  std::ostringstream os;
  os << std::setprecision(9);
  if (ext == ".obj") {
    os << "# hograspflow hand mesh, metres\n";
    for (int64_t i = 0; i < V.size(0); ++i)
      os << "v " << v[i][0] << ' ' << v[i][1] << ' ' << v[i][2] << '\n';
    for (int64_t i = 0; i < F.size(0); ++i)
      os << "f " << f[i][0] + 1 << ' ' << f[i][1] + 1 << ' ' << f[i][2] + 1 << '\n';
  } else {
    const bool reg = regions.defined();
    const auto R = reg ? regions.to(at::kLong).contiguous() : at::Tensor();
    os << "ply\nformat ascii 1.0\ncomment hograspflow hand mesh, metres\nelement vertex "
       << V.size(0) << "\nproperty float x\nproperty float y\nproperty float z\n";
    if (reg) os << "property int region\n";
    os << "element face " << F.size(0) << "\nproperty list uchar int vertex_indices\nend_header\n";
    for (int64_t i = 0; i < V.size(0); ++i) {
      os << v[i][0] << ' ' << v[i][1] << ' ' << v[i][2];
      if (reg) os << ' ' << R[i].item<int64_t>();
      os << '\n';
    }
    for (int64_t i = 0; i < F.size(0); ++i)
      os << "3 " << f[i][0] << ' ' << f[i][1] << ' ' << f[i][2] << '\n';
  }
  fs::write_file_atomic(path, os.str());
}

void render_poses(const std::string& path, const HandModel& model,
                  const std::vector<at::Tensor>& poses, int cell) {
  check(!poses.empty(), path, "no poses to render");
  const int n = static_cast<int>(poses.size());
  render::Image img(cell * n, cell * 2);
  const auto& d = model.data();
  render::Mesh mesh;
  const auto F = d.faces.contiguous();
  auto fa = F.accessor<int64_t, 2>();
  for (int64_t i = 0; i < F.size(0); ++i) {
    mesh.faces.push_back({fa[i][0], fa[i][1], fa[i][2]});
    mesh.face_colors.push_back(render::palette(d.regions[fa[i][0]].item<int64_t>()));
  }
  for (int k = 0; k < n; ++k) {
    const auto out = model.forward({poses[static_cast<size_t>(k)].to(at::kDouble).reshape({1, -1}),
                                    at::zeros({1, kShapeDim}, at::kDouble),
                                    {},
                                    {}});
    const auto V = out.vertices[0].contiguous();
    auto va = V.accessor<double, 2>();
    mesh.vertices.clear();
    for (int64_t i = 0; i < V.size(0); ++i) mesh.vertices.push_back({va[i][0], va[i][1], va[i][2]});
    const auto c = V.mean(0);
    const std::array<double, 3> ctr{c[0].item<double>(), c[1].item<double>(), c[2].item<double>()};
    // Row 1: looking at the palm (from +y), fingers up. Row 2: from the thumb side (+z).
    render::View palm{{ctr[0], ctr[1] + 1, ctr[2]}, ctr, {1, 0, 0}, 0.13};
    render::View side{{ctr[0], ctr[1], ctr[2] + 1}, ctr, {1, 0, 0}, 0.13};
    render::draw(img, mesh, palm, k * cell, 0, cell, cell);
    render::draw(img, mesh, side, k * cell, cell, cell, cell);
  }
  render::write_png(path, img);
}

HandInput read_hand_input(const std::string& spec) {
  const auto f64 = at::TensorOptions().dtype(at::kDouble);
  if (spec == "flat" || spec == "fist" || spec == "pinch")
    return {ProceduralHand::named_pose(spec).unsqueeze(0), at::zeros({1, 10}, f64), {}, {}};
  const auto j =
      read_json_file(spec, "pose file (or unknown pose name; expected flat, fist, pinch)");
  JsonFields fields(j, spec, "the pose file");
  // The limits of every hand file (core/limits.hpp): axis-angle rotations of at most 2π per
  // joint (degrees are refused), shape coefficients within ±10 standard deviations, and a
  // translation in metres within kMaxTranslation (millimetres are refused).
  enum class Kind { AxisAngles, Shape, Metres };
  auto vec = [&](const char* key, size_t n, bool required, Kind kind) -> at::Tensor {
    std::vector<double> v;
    fields.get(key, v);
    if (!j.contains(key)) {
      check(!required, spec, std::string("missing field '") + key + "'");
      return {};
    }
    const std::string where = spec + ":" + key;
    check(v.size() == n, where, "expected an array of " + std::to_string(n) + " numbers");
    for (const double x : v) check(std::isfinite(x), where, "expected finite numbers");
    for (size_t k = 0; k < n; k += kind == Kind::Shape ? 1 : 3) {
      const double size = kind == Kind::Shape
                              ? std::abs(v[k])
                              : std::sqrt(v[k] * v[k] + v[k + 1] * v[k + 1] + v[k + 2] * v[k + 2]);
      if (kind == Kind::AxisAngles)
        check(size <= limits::kMaxJointAngle, where,
              "rotation " + std::to_string(k / 3) + " has an angle of " + format_number(size) +
                  " rad, beyond 2π (axis-angle radians expected; degrees given?)");
      else if (kind == Kind::Shape)
        check(size <= limits::kMaxShapeCoefficient, where,
              "entry " + std::to_string(k) + " = " + format_number(v[k]) +
                  " is beyond ±10 standard deviations of the MANO shape space");
      else
        check(size <= limits::kMaxTranslation, where,
              "is " + format_number(size) + " m from the origin, beyond " +
                  format_number(limits::kMaxTranslation) + " m (metres expected; millimetres?)");
    }
    return at::tensor(v, f64).unsqueeze(0);
  };
  HandInput in{vec("pose", 45, true, Kind::AxisAngles), vec("shape", 10, false, Kind::Shape),
               vec("global_orient", 3, false, Kind::AxisAngles),
               vec("transl", 3, false, Kind::Metres)};
  fields.finish();
  if (!in.shape.defined()) in.shape = at::zeros({1, 10}, f64);
  return in;
}

}  // namespace hgf::hand
