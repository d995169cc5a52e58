// hograspflow: the command-line entry point. Each pipeline stage adds its sub-command here;
// every failure surfaces as "error: <where>: <what>" and exit code 1 (2 for usage errors).
#include <ATen/ATen.h>

#include <CLI/CLI.hpp>
#include <cmath>
#include <iostream>
#include <nlohmann/json.hpp>

#include "cli/commands.hpp"
#include "cli/common.hpp"
#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/json_io.hpp"
#include "core/limits.hpp"
#include "core/message.hpp"
#include "core/runtime.hpp"
#include "geometry/igso3.hpp"
#include "geometry/pose_io.hpp"
#include "geometry/so3.hpp"
#include "hand/export.hpp"
#include "hand/mano.hpp"
#include "hand/procedural.hpp"
#include "labels/antipodal.hpp"

#include <fstream>
#include <memory>

namespace {

void print_version(const hgf::RuntimeInfo& info) {
  std::cout << "hograspflow " << HGF_VERSION << "\n"
            << "libtorch    " << info.torch << "\n"
            << "threads     " << info.threads << " (" << info.threads_src << ")\n"
            << "blas        " << info.blas << "\n";
}

// `hograspflow igso3`: draws IGSO(3)(ε) samples and compares their angle distribution with the
// analytic density (a live check of the geometry core, printed as JSON).
int run_igso3(double eps, int64_t n, uint64_t seed) {
  const auto c = hgf::igso3::check_sampler(eps, n, seed);
  const nlohmann::json out = {{"eps", c.eps},
                              {"samples", c.samples},
                              {"seed", c.seed},
                              {"mean_angle_sampled", c.mean_angle_sampled},
                              {"mean_angle_analytic", c.mean_angle_analytic},
                              {"ks_statistic", c.ks_statistic},
                              {"ks_critical_1pct", c.ks_critical_1pct},
                              {"score_at_median", c.score_at_median}};
  std::cout << out.dump(2) << "\n";
  return 0;
}

int run_hand(const std::string& model, const std::string& regions, const std::string& pose,
             const std::string& out, const std::string& render) {
  const auto hand = hgf::hand::make_hand_model(model, regions);
  if (!out.empty()) {
    const auto res = hand->forward(hgf::hand::read_hand_input(pose));
    hgf::hand::write_mesh(out, res.vertices[0], hand->data().faces, hand->data().regions);
    std::cout << "wrote " << out << " (" << hand->name() << ", " << res.vertices.size(1)
              << " vertices)\n";
  }
  if (!render.empty()) {
    std::vector<at::Tensor> poses;
    for (const char* n : {"flat", "fist", "pinch"})
      poses.push_back(hgf::hand::read_hand_input(n).pose[0]);
    hgf::hand::render_poses(render, *hand, poses);
    std::cout << "wrote " << render << " (flat, fist, pinch; palm and thumb-side views)\n";
  }
  return 0;
}

// `hograspflow grasps`: antipodal parallel-jaw grasps on one object mesh, as JSON.
int run_grasps(const std::string& mesh_path, double scale, const std::string& gripper_path,
               const hgf::labels::AntipodalOptions& opts, const std::string& out) {
  namespace L = hgf::labels;
  const L::TriMesh mesh = L::load_mesh(mesh_path, scale);
  const L::Gripper g = gripper_path.empty() ? L::default_gripper() : L::load_gripper(gripper_path);
  const L::RayCaster caster(mesh);
  const auto res = L::sample_antipodal(caster, g, opts);
  // An empty set is a failure of this object with this gripper, not a result: say which stage
  // removed every candidate.
  if (res.grasps.empty()) {
    const auto& st = res.stats;
    std::string why;
    if (st.pairs == 0)
      why = "no two surfaces face each other within the gripper's " +
            hgf::format_number(g.max_opening) +
            " m opening (a flat or open mesh, or one too large?)";
    else if (st.antipodal == 0)
      why = "none of the " + std::to_string(st.pairs) +
            " opposite surface pairs lies inside both friction cones (friction " +
            hgf::format_number(opts.friction) + ")";
    else
      why = "all " + std::to_string(st.tried) + " gripper poses of the " +
            std::to_string(st.antipodal) + " antipodal pairs collide with the object";
    throw hgf::Error(mesh_path + ": no grasp found: " + why);
  }
  // What the grasp readers (emd, simulate) accept: a larger file could be written but not read.
  hgf::check(static_cast<int64_t>(res.grasps.size()) <= hgf::limits::kMaxGrasps, mesh_path,
             std::to_string(res.grasps.size()) + " grasps found, above the limit of " +
                 std::to_string(hgf::limits::kMaxGrasps) +
                 " a grasp file may hold (fewer --points or --approaches)");
  nlohmann::json j;
  j["frame"] = "object (the mesh's coordinates, metres)";
  j["gripper"] = L::gripper_json(g);
  j["stats"] = {{"rays", res.stats.rays},
                {"pairs", res.stats.pairs},
                {"antipodal", res.stats.antipodal},
                {"tried", res.stats.tried},
                {"accepted", res.stats.accepted}};
  nlohmann::json list = nlohmann::json::array();
  for (const auto& gr : res.grasps) {
    list.push_back({{"T_obj_grasp", hgf::pose_to_json(gr.T_obj_grasp.matrix())},
                    {"width", gr.width},
                    {"contacts",
                     {{gr.contacts[0].x(), gr.contacts[0].y(), gr.contacts[0].z()},
                      {gr.contacts[1].x(), gr.contacts[1].y(), gr.contacts[1].z()}}}});
  }
  j["grasps"] = list;
  hgf::fs::write_file_atomic(out, j.dump(1) + "\n");
  std::cout << "wrote " << out << ": " << res.stats.accepted << " grasps (" << res.stats.rays
            << " rays, " << res.stats.antipodal << " antipodal pairs, " << res.stats.tried
            << " poses checked)\n";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "hograspflow: one RGB(-D) frame of a hand holding an object -> 6-DoF parallel-jaw grasps"};
  app.require_subcommand(0, 1);
  bool version = false;
  app.add_flag("--version", version, "print version, LibTorch, thread count and BLAS");

  auto* igso3 =
      app.add_subcommand("igso3", "sample IGSO(3)(eps) and compare with its analytic density");
  double eps = 0.1;
  int64_t samples = 20000;
  uint64_t seed = 0;
  igso3->add_option("--eps", eps, "concentration ε (= half the Brownian time)")
      ->check(CLI::Range(1e-5, 50.0));
  igso3->add_option("--samples", samples, "number of samples");
  igso3->add_option("--seed", seed, "random seed");

  auto* hand =
      app.add_subcommand("hand", "write a posed hand mesh (OBJ/PLY with regions) or a picture");
  std::string hand_model = "procedural", hand_regions, hand_pose = "flat", hand_out, hand_render;
  hand->add_option("--model", hand_model, "procedural, or a MANO_RIGHT.npz / MANO_LEFT.npz path");
  hand->add_option("--regions", hand_regions, "CPF region file for a MANO model (778 integers)");
  hand->add_option("--pose", hand_pose,
                   "flat, fist, pinch, or a JSON file with pose/shape/global_orient/transl");
  hand->add_option("--out", hand_out, "output mesh, .obj or .ply");
  hand->add_option("--render", hand_render, "also draw flat/fist/pinch into this PNG");

  auto* grasps =
      app.add_subcommand("grasps", "sample antipodal parallel-jaw grasps on an object mesh (JSON)");
  std::string g_mesh, g_gripper, g_out = "grasps.json";
  double g_scale = 1.0;
  hgf::labels::AntipodalOptions g_opts;
  grasps->add_option("--mesh", g_mesh, "object mesh, .obj or .ply")->required();
  grasps->add_option("--scale", g_scale,
                     "multiplies the mesh coordinates into metres (0.001 for mm)");
  grasps->add_option("--gripper", g_gripper, "gripper JSON (default: Robotiq 2F-85-like)");
  grasps->add_option("--points", g_opts.num_points, "surface samples")
      ->check(CLI::Range(1, 1000000));
  grasps->add_option("--approaches", g_opts.approaches, "approach directions per contact pair")
      ->check(CLI::Range(1, 360));
  grasps->add_option("--friction", g_opts.friction, "friction coefficient mu")
      ->check(CLI::Range(0.001, 5.0));
  grasps->add_option("--seed", g_opts.seed, "random seed");
  grasps->add_option("--out", g_out, "output JSON");

  hgf::cli::Commands commands;
  hgf::cli::add_data_commands(app, commands);
  hgf::cli::add_model_commands(app, commands);
  hgf::cli::add_eval_commands(app, commands);
  hgf::cli::add_deploy_commands(app, commands);
  hgf::cli::add_sim_commands(app, commands);
  hgf::cli::add_serve_commands(app, commands);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  try {
    hgf::cli::check_numeric_options(app);
    hgf::cli::check_list_options(app, std::vector<std::string>(argv + 1, argv + argc));
    const auto info = hgf::init_runtime();
    if (version || app.get_subcommands().empty()) {
      print_version(info);
      return 0;
    }
    for (const auto& [sub, run] : commands.list)
      if (sub->parsed()) return run();
    if (igso3->parsed()) return run_igso3(eps, samples, seed);
    if (grasps->parsed()) return run_grasps(g_mesh, g_scale, g_gripper, g_opts, g_out);
    if (hand->parsed()) {
      hgf::check(!hand_out.empty() || !hand_render.empty(), "hand",
                 "nothing to do: give --out and/or --render");
      return run_hand(hand_model, hand_regions, hand_pose, hand_out, hand_render);
    }
  } catch (const hgf::Error& e) {
    std::cerr << "error: " << hgf::one_line(e.what()) << "\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "error: " << hgf::one_line(e.what()) << "\n";
    return 1;
  }
  return 0;
}
