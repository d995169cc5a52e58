// `simulate`: execute grasps on an object in MuJoCo (sim/) and report the outcomes.
#include <algorithm>
#include <filesystem>
#include <iostream>
#include <limits>

#include "cli/commands.hpp"
#include "cli/common.hpp"
#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/json_io.hpp"
#include "core/progress.hpp"
#include "eval/grasp_io.hpp"
#include "labels/gripper.hpp"
#include "labels/mesh.hpp"
#include "labels/primitive.hpp"
#include "sim/filmstrip.hpp"
#include "sim/io.hpp"
#include "sim/simulator.hpp"

namespace hgf::cli {

namespace {

// Up to `n` trials for the filmstrip: the first of each outcome, then the next ones in order.
std::vector<size_t> pick_for_filmstrip(const std::vector<sim::TrialResult>& r, size_t n) {
  std::vector<size_t> out;
  for (int k = 0; k < sim::kNumOutcomes && out.size() < n; ++k)
    for (size_t i = 0; i < r.size(); ++i)
      if (static_cast<int>(r[i].outcome) == k) {
        out.push_back(i);
        break;
      }
  for (size_t i = 0; i < r.size() && out.size() < n; ++i)
    if (std::find(out.begin(), out.end(), i) == out.end()) out.push_back(i);
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace

void add_sim_commands(CLI::App& app, Commands& cmds) {
  auto* sub = app.add_subcommand(
      "simulate", "execute grasps on an object in MuJoCo: close, lift, shake; report outcomes");
  struct Args {
    std::string object, primitive, grasps, key = "T_obj_grasp", object_pose, gripper, options;
    std::string out = "build/simulate";
    double scale = 1.0;
    int threads = 0, filmstrip = 6, hand = -1;
    int64_t seed = -1;
  };
  auto a = std::make_shared<Args>();
  sub->add_option("--object", a->object, "object mesh (.obj / .ply), collided by its convex hull");
  sub->add_option("--scale", a->scale, "multiplies the mesh coordinates into metres")
      ->check(positive());
  sub->add_option("--primitive", a->primitive,
                  "analytic object as JSON text or file, e.g. '{\"type\": \"cylinder\", "
                  "\"radius\": 0.03, \"height\": 0.16}' (box: size [x,y,z]; sphere: radius; "
                  "capsule: radius, height; torus: major, minor)");
  sub->add_option("--grasps", a->grasps,
                  "grasp file: a list of 4x4 poses or {\"grasps\": [{KEY: 4x4, ...}]} "
                  "(grasps, sample and infer outputs)")
      ->required();
  sub->add_option("--key", a->key,
                  "pose key in the grasp file; without --object-pose it must be in the object "
                  "frame (T_obj_grasp)");
  sub->add_option("--hand", a->hand,
                  "which hand of infer's grasps.json (0-based; needed when it lists several)")
      ->check(CLI::Range(0, 63));
  sub->add_option("--object-pose", a->object_pose,
                  "JSON 4x4 T_frame_obj: the object in the frame of --key (e.g. T_cam_obj for "
                  "T_cam_grasp); grasps become T_obj_grasp = T_frame_obj^-1 T_frame_grasp");
  sub->add_option("--gripper", a->gripper, "gripper JSON (default: Robotiq 2F-85-like)");
  sub->add_option("--options", a->options, "trial protocol JSON (docs/simulation.md)");
  sub->add_option("--seed", a->seed, "overrides the options' seed")->check(non_negative());
  sub->add_option("--threads", a->threads, "worker threads (0: all cores)")
      ->check(CLI::Range(0, 256));
  sub->add_option("--filmstrip", a->filmstrip, "trials drawn in filmstrip.png (0: none)")
      ->check(CLI::Range(0, 32));
  sub->add_option("--out", a->out, "output folder (results.json, filmstrip.png)");
  cmds.add(sub, [a] {
    check(a->object.empty() != a->primitive.empty(), "simulate",
          "give exactly one of --object and --primitive");
    sim::SimObject object;
    if (!a->primitive.empty()) {
      const bool literal = a->primitive.find('{') != std::string::npos;
      const std::string where = literal ? "--primitive" : a->primitive;
      const auto j = literal ? parse_json(a->primitive, "--primitive")
                             : read_json_file(a->primitive, "the primitive description");
      object = sim::SimObject::from_primitive(labels::primitive_from_json(j, where));
    } else {
      object = sim::SimObject::from_mesh(labels::load_mesh(a->object, a->scale),
                                         std::filesystem::path(a->object).filename().string());
    }
    const auto gripper =
        a->gripper.empty() ? labels::default_gripper() : labels::load_gripper(a->gripper);
    auto opts = a->options.empty() ? sim::SimOptions{} : sim::load_sim_options(a->options);
    if (a->seed >= 0) opts.seed = static_cast<uint64_t>(a->seed);
    const auto poses = eval::read_pose_set(a->grasps, a->key, a->hand);
    Eigen::Matrix4d T_obj_frame = Eigen::Matrix4d::Identity();
    if (!a->object_pose.empty()) {
      const auto T =
          pose_from_json(read_json_file(a->object_pose, "the object pose"), a->object_pose);
      T_obj_frame = T.inverse();
    } else {
      check(a->key == "T_obj_grasp", "--key " + a->key,
            "poses not in the object frame need --object-pose (T_frame_obj)");
    }
    std::vector<Eigen::Isometry3d> grasps;
    for (const auto& T : poses) grasps.emplace_back(T_obj_frame * T);
    const sim::Simulator simulator(gripper, object, opts);  // validates everything first
    const bool closed = sim::is_closed(object.mesh);
    const double convexity =
        closed ? sim::convexity(object.mesh) : std::numeric_limits<double>::quiet_NaN();
    if (!closed)
      std::cerr << "warning: " << object.name << " is not a closed, outward-oriented surface: "
                << "MuJoCo collides the convex hull of its vertices; convexity is unknown\n";
    if (object.uses_convex_hull() && closed && convexity < 0.9)
      std::cerr << "warning: " << object.name << " is far from convex (convexity " << convexity
                << "): MuJoCo collides its convex hull, so grasps into its "
                << "concavities collide or hold on hull faces that are not there\n";

    std::error_code ec;
    std::filesystem::create_directories(a->out, ec);
    check(!ec, a->out, "cannot create the output folder: " + ec.message());
    Progress bar("simulate", static_cast<int64_t>(grasps.size()), "grasps");
    const auto results = simulator.run_all(grasps, a->threads, &bar);
    bar.finish();
    const auto doc =
        sim::results_json(object, simulator.object_mass(), convexity, gripper, opts, results);
    const std::string results_path = (std::filesystem::path(a->out) / "results.json").string();
    fs::write_file_atomic(results_path, doc.dump(1) + "\n");
    std::string film;
    if (a->filmstrip > 0) {
      std::vector<sim::FilmstripRow> rows;
      for (size_t i : pick_for_filmstrip(results, static_cast<size_t>(a->filmstrip)))
        rows.push_back({"grasp " + std::to_string(i), simulator.run(grasps[i], i, true)});
      film = (std::filesystem::path(a->out) / "filmstrip.png").string();
      sim::write_filmstrip(film, gripper, object.mesh, rows);
    }
    const auto c = sim::count_outcomes(results);
    std::cout << "simulated " << c.trials << " grasps on " << object.name << ": success "
              << 100.0 * c.success_rate() << " % (";
    for (int k = 0; k < sim::kNumOutcomes; ++k)
      std::cout << (k ? ", " : "") << sim::outcome_name(static_cast<sim::Outcome>(k)) << " "
                << c.count[static_cast<size_t>(k)];
    std::cout << "); " << results_path << (film.empty() ? "" : ", " + film) << "\n";
    return 0;
  });
}

}  // namespace hgf::cli
