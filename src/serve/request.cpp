#include "serve/request.hpp"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <optional>

#include "core/error.hpp"
#include "core/json_io.hpp"
#include "generative/solvers.hpp"

namespace hgf::serve {

namespace sfs = std::filesystem;

namespace {

bool starts_with(std::string_view s, std::string_view prefix) {
  return s.size() >= prefix.size() && s.compare(0, prefix.size(), prefix) == 0;
}

const std::string kPng("\x89PNG\r\n\x1a\n", 8), kJpeg("\xff\xd8\xff", 3), kNpy("\x93NUMPY", 6);

std::string join(const std::vector<std::string>& v) {
  std::string s;
  for (size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + v[i];
  return s;
}

// The file name a part is stored under: the field name and the extension its content calls for
// (the readers pick the depth format by extension, as the CLI's do).
std::string file_name(const Part& p) {
  const auto& c = p.content;
  if (p.name == "rgb") {
    if (starts_with(c, kPng)) return "rgb.png";
    if (starts_with(c, kJpeg)) return "rgb.jpg";
    throw Error("rgb: the part is not a PNG or JPEG image (its first bytes are neither signature)");
  }
  if (p.name == "depth") {
    if (starts_with(c, kPng)) return "depth.png";
    if (starts_with(c, kNpy)) return "depth.npy";
    throw Error(
        "depth: the part is neither a 16-bit PNG nor a .npy array (its first bytes are "
        "neither signature)");
  }
  return p.name + ".json";
}

void write_part(const std::string& path, std::string_view content) {
  std::ofstream f(path, std::ios::binary);
  f.write(content.data(), static_cast<std::streamsize>(content.size()));
  f.close();
  check(static_cast<bool>(f), path, "cannot store the request part (scratch disk full?)");
}

// The options part over the server's defaults; the names are the CLI's flags.
void apply_options(const nlohmann::json& j, deploy::InferOptions& o, double& depth_unit) {
  const std::string where = "options";
  JsonFields f(j, where, "request options");
  auto& s = o.sampler;
  int64_t grasps = s.grasps, steps = 0, top_k = o.rank.top_k;
  std::string solver = generative::ode_solver_name(s.ode.solver);
  bool guidance = s.guidance.enabled, collision = o.rank.collision_check;
  std::string rigid_vertices = render::rigid_vertices_name(o.icp_rigid_vertices);
  double restart_deg = o.rigid_options.restart_angle * 180 / 3.14159265358979323846;
  std::string rigid_solver = render::rigid_solver_name(o.rigid_options.solver);
  int64_t restart_axes = o.rigid_options.restart_axes;
  f.get("grasps", grasps).get("steps", steps).get("solver", solver).get("seed", s.seed);
  f.get("cfg", s.cfg_weight).get("guidance", guidance);
  f.get("probability_flow", s.sde.probability_flow).get("top_k", top_k);
  f.get("icp", o.icp).get("point_to_plane", o.icp_options.point_to_plane);
  f.get("icp_rigid", o.icp_rigid).get("icp_rigid_vertices", rigid_vertices);
  f.get("icp_rigid_restart_deg", restart_deg).get("icp_rigid_solver", rigid_solver);
  f.get("icp_rigid_restart_axes", restart_axes);
  f.get("collision_check", collision).get("keep_infeasible", o.rank.keep_infeasible);
  f.get("hand_clearance", o.rank.hand_clearance).get("depth_unit", depth_unit);
  f.finish();
  s.grasps = grasps;
  s.ode.solver = generative::parse_ode_solver(solver, where + ": field 'solver'");
  o.icp_rigid_vertices =
      render::parse_rigid_vertices(rigid_vertices, where + ": field 'icp_rigid_vertices'");
  o.rigid_options.solver =
      render::parse_rigid_solver(rigid_solver, where + ": field 'icp_rigid_solver'");
  for (const char* field : {"icp_rigid_vertices", "icp_rigid_restart_deg", "icp_rigid_restart_axes",
                            "icp_rigid_solver"})
    check(!f.has(field) || (o.icp_rigid && o.icp), where,
          std::string(field) + " needs the rigid refinement (icp and icp_rigid true)");
  check(restart_deg >= 0 && restart_deg <= 180, where,
        "icp_rigid_restart_deg must be in [0, 180] degrees, got " + format_number(restart_deg));
  o.rigid_options.restart_angle = restart_deg * 3.14159265358979323846 / 180;
  check(restart_axes == 3 || restart_axes == 7 || restart_axes == 13, where,
        "icp_rigid_restart_axes must be 3, 7 or 13, got " + std::to_string(restart_axes));
  o.rigid_options.restart_axes = static_cast<int>(restart_axes);
  check(!f.has("icp_rigid_restart_axes") || o.rigid_options.restart_angle > 0, where,
        "icp_rigid_restart_axes needs restarts (icp_rigid_restart_deg > 0)");
  if (f.has("steps")) {
    check(steps >= 1, where, "steps must be at least 1, got " + std::to_string(steps));
    s.ode.steps = s.sde.steps = steps;
    s.ode.grid.clear();  // an explicit grid fixes its own step count
  }
  s.guidance.enabled = guidance;
  o.rank.collision_check = collision;
  check(top_k >= 0, where, "top_k must be >= 0 (0: all kept), got " + std::to_string(top_k));
  o.rank.top_k = static_cast<int>(std::min<int64_t>(top_k, s.kMaxGrasps));
  o.rank.validate(where);  // the ranking's own checks (hand_clearance in [0, 0.1] m, …)
  check(depth_unit >= 1e-6 && depth_unit <= 1.0, where,
        "depth_unit must be in [1e-06, 1] metres per count, got " + format_number(depth_unit));
  s.validate(where);
  deploy::check_rank_memory(grasps, where + ": field 'grasps'");
}

}  // namespace

const std::vector<std::string>& form_fields() {
  static const std::vector<std::string> v = {"rgb",   "depth",      "intrinsics", "hands",
                                             "boxes", "extrinsics", "options"};
  return v;
}

const std::vector<std::string>& option_fields() {
  static const std::vector<std::string> v = {"grasps",
                                             "steps",
                                             "solver",
                                             "seed",
                                             "cfg",
                                             "guidance",
                                             "probability_flow",
                                             "top_k",
                                             "icp",
                                             "point_to_plane",
                                             "icp_rigid",
                                             "icp_rigid_vertices",
                                             "icp_rigid_restart_deg",
                                             "icp_rigid_restart_axes",
                                             "icp_rigid_solver",
                                             "collision_check",
                                             "keep_infeasible",
                                             "hand_clearance",
                                             "depth_unit"};
  return v;
}

InferRequest read_infer_request(const std::vector<Part>& parts,
                                const deploy::InferOptions& defaults, bool reconstructor,
                                const std::string& scratch) {
  const auto& fields = form_fields();
  std::vector<const Part*> by_field(fields.size(), nullptr);
  for (const auto& p : parts) {
    const auto it = std::find(fields.begin(), fields.end(), p.name);
    check(it != fields.end(), "request",
          "unknown form field '" + p.name.substr(0, 100) + "' (expected " + join(fields) + ")");
    auto& slot = by_field[static_cast<size_t>(it - fields.begin())];
    check(slot == nullptr, "request", "form field '" + p.name + "' is given twice");
    slot = &p;
  }
  const auto part = [&](const std::string& name) -> const Part* {
    return by_field[static_cast<size_t>(std::find(fields.begin(), fields.end(), name) -
                                        fields.begin())];
  };
  check(part("rgb") != nullptr, "request", "the form field 'rgb' (PNG or JPEG image) is required");
  check(part("intrinsics") != nullptr, "request",
        "the form field 'intrinsics' (JSON {fx, fy, cx, cy, width, height}) is required");
  check((part("hands") != nullptr) != (part("boxes") != nullptr), "request",
        "give either the form field 'hands' (reconstructions) or 'boxes' (for the server's "
        "reconstructor)");
  check(part("boxes") == nullptr || reconstructor, "request",
        "form field 'boxes' needs a server started with --reconstructor; send 'hands' "
        "(reconstructions) instead");

  InferRequest r;
  r.options = defaults;
  deploy::FrameFiles files, shown;
  if (const auto* p = part("options"))
    apply_options(parse_json(std::string(p->content), "options"), r.options, files.depth_unit);
  shown.depth_unit = files.depth_unit;
  const auto store = [&](const std::string& name, std::string& path, std::string& name_shown) {
    const auto* p = part(name);
    if (!p) return;
    name_shown = file_name(*p);
    path = (sfs::path(scratch) / name_shown).string();
    write_part(path, p->content);
  };
  store("rgb", files.rgb, shown.rgb);
  store("depth", files.depth, shown.depth);
  store("intrinsics", files.intrinsics, shown.intrinsics);
  store("hands", files.hands, shown.hands);
  store("boxes", files.boxes, shown.boxes);
  store("extrinsics", files.extrinsics, shown.extrinsics);
  r.frame = deploy::load_frame(files);
  r.frame.files = shown;  // the document's "inputs" name the parts, not the scratch folder
  return r;
}

std::string without_folder(std::string message, const std::string& folder) {
  if (folder.empty()) return message;
  const std::string prefix = folder + "/";
  for (size_t at = message.find(prefix); at != std::string::npos; at = message.find(prefix, at))
    message.erase(at, prefix.size());
  return message;
}

}  // namespace hgf::serve
