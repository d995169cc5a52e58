// Deployment sub-commands: `infer` (camera frame -> ranked grasps in the camera / base frame,
// grasps.json + overlay.png + scene.ply) and `example` (render a synthetic camera frame with its
// inputs files, as bundled under examples/).
#include <filesystem>
#include <iostream>
#include <optional>

#include "cli/commands.hpp"
#include "cli/common.hpp"
#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/runtime.hpp"
#include "data/synth.hpp"
#include "data/taxonomy.hpp"
#include "deploy/example.hpp"
#include "deploy/infer.hpp"
#include "deploy/viewer.hpp"
#include "hand/mano.hpp"

namespace hgf::cli {

namespace sfs = std::filesystem;

namespace {

// Bundled model and example frame, found from the source tree the binary was built from.
std::string bundled(const std::string& rel) {
  return (sfs::path(HGF_SOURCE_DIR) / rel).string();
}
const char* kModel = "models/hograspflow-small";
const char* kExample = "examples/synthetic-frame";

}  // namespace

void add_deploy_commands(CLI::App& app, Commands& cmds) {
  {
    auto* sub = app.add_subcommand(
        "infer",
        "grasps for the hands of one RGB(-D) frame: OUT/grasps.json, overlay.png, scene.ply "
        "(and viewer.html with --viewer) "
        "(no arguments: the bundled model on the bundled example frame)");
    struct Args {
      std::string model, rgb, depth, intrinsics, hands, boxes, reconstructor, extrinsics, gripper;
      std::string hand = "procedural", regions, out = "build/infer", device = "cpu";
      double depth_unit = 1e-3, hand_clearance = 0;
      int top_k = 0, draw = 10;
      bool no_icp = false, no_collision = false, keep_infeasible = false, point_to_plane = false;
      bool icp_rigid = deploy::InferOptions{}.icp_rigid;
      std::string rigid_vertices =
          render::rigid_vertices_name(deploy::InferOptions{}.icp_rigid_vertices);
      double restart_deg =
          deploy::InferOptions{}.rigid_options.restart_angle * 180 / 3.14159265358979323846;
      std::string rigid_solver =
          render::rigid_solver_name(deploy::InferOptions{}.rigid_options.solver);
      int restart_axes = deploy::InferOptions{}.rigid_options.restart_axes;
      bool viewer = false;
      SamplerArgs s;
    };
    auto a = std::make_shared<Args>();
    sub->add_option("--model", a->model, std::string("model folder (default ") + kModel + ")");
    add_device_option(sub, a->device);
    sub->add_option("--rgb", a->rgb, "RGB image (PNG/JPEG)");
    sub->add_option("--depth", a->depth,
                    "depth aligned with the RGB: 16-bit PNG (--depth-unit per count, default mm) "
                    "or float .npy in metres");
    sub->add_option("--depth-unit", a->depth_unit, "metres per count of a 16-bit depth PNG")
        ->check(CLI::Range(1e-6, 1.0));
    sub->add_option("--intrinsics", a->intrinsics,
                    "intrinsics JSON {fx, fy, cx, cy, width, height}");
    sub->add_option("--hands", a->hands, "hand reconstructions JSON (WiLoR's output convention)");
    sub->add_option("--boxes", a->boxes,
                    "hand boxes JSON {hands: [{is_right, box, score}]} for --reconstructor");
    sub->add_option("--reconstructor", a->reconstructor,
                    "TorchScript hand reconstructor (tools/export_wilor.md)");
    sub->add_option("--extrinsics", a->extrinsics, "JSON {T_base_cam: 4x4}: adds T_base_grasp");
    sub->add_option("--gripper", a->gripper, "gripper JSON (default: Robotiq 2F-85-like)");
    sub->add_option("--hand", a->hand,
                    "hand model the network was trained with: procedural or MANO_RIGHT.npz");
    sub->add_option("--regions", a->regions, "CPF region file for a MANO hand model");
    sub->add_option("--out", a->out, "output folder");
    auto* top_k =
        sub->add_option("--top-k", a->top_k, "keep the best K grasps per hand (0: all kept)")
            ->check(non_negative());
    sub->add_option("--draw", a->draw, "grasps drawn per hand in overlay.png and scene.ply")
        ->check(CLI::Range(0, 1000));
    sub->add_flag("--no-icp", a->no_icp, "do not correct the hand depth with the Z-only ICP");
    sub->add_flag("--point-to-plane", a->point_to_plane,
                  "Z-only ICP with the point-to-plane objective");
    sub->add_flag("--icp-rigid,!--no-icp-rigid", a->icp_rigid,
                  "after the Z-only ICP, register the hand to the depth in all six degrees of "
                  "freedom: corrects the reconstructed wrist's rotation too (default on; "
                  "--no-icp-rigid: the paper's Z-only ICP; docs/deployment.md)");
    auto* rigid_vertices =
        sub->add_option("--icp-rigid-vertices", a->rigid_vertices,
                        "the vertices the rigid refinement registers: 'hand-then-palm' (every "
                        "camera-facing one, then the palm's, which moves with the wrist, from "
                        "there; the default), 'hand' or 'palm' (the palm's alone)");
    auto* restart =
        sub->add_option(
               "--icp-rigid-restart-deg", a->restart_deg,
               "the rigid refinement also starts from the hand turned by ± this many degrees "
               "about each camera axis and keeps the best-supported run (0: one start)")
            ->check(CLI::Range(0.0, 180.0));
    auto* restart_axes = add_restart_axes_option(sub, a->restart_axes);
    auto* rigid_solver =
        sub->add_option("--icp-rigid-solver", a->rigid_solver,
                        "the rigid refinement's solver: 'welsch' (annealed Welsch kernel, the "
                        "default) or 'trimmed' (trimmed ICP)");
    auto* no_collision = sub->add_flag("--no-collision", a->no_collision,
                                       "skip the collision checks (depth and contact obstacles)");
    auto* keep_infeasible =
        sub->add_flag("--keep-infeasible", a->keep_infeasible,
                      "keep colliding / too-wide grasps (flagged, ranked last)");
    auto* clearance =
        sub->add_option("--hand-clearance", a->hand_clearance,
                        "depth points this close (m) to the reconstructed hand are the hand's, "
                        "not obstacles: it is gone when the robot grasps (0: the hand stays, e.g. "
                        "a handover; default: the model's ranking.json, else " +
                            format_number(eval::RankOptions{}.hand_clearance) + ")")
            ->check(CLI::Range(0.0, 0.1));
    sub->add_flag("--viewer", a->viewer,
                  "also write viewer.html: an interactive 3D view (point cloud, hand, the --draw "
                  "best grasps) that opens from disk with no network");
    add_sampler_args(sub, a->s);
    cmds.add(sub, [a, clearance, top_k, no_collision, keep_infeasible, rigid_vertices, restart,
                   rigid_solver, restart_axes] {
      Args x = *a;
      const bool example = x.rgb.empty() && x.depth.empty() && x.intrinsics.empty() &&
                           x.hands.empty() && x.boxes.empty() && x.reconstructor.empty();
      if (example) {
        const auto dir = bundled(kExample);
        std::cout << "no frame given: the bundled example " << dir << "\n";
        x.rgb = dir + "/rgb.png";
        x.depth = dir + "/depth.png";
        x.intrinsics = dir + "/intrinsics.json";
        x.hands = dir + "/hands.json";
        if (x.extrinsics.empty()) x.extrinsics = dir + "/extrinsics.json";
      }
      if (x.model.empty()) x.model = bundled(kModel);
      check(x.reconstructor.empty() == x.boxes.empty(), "infer",
            "--reconstructor and --boxes go together");
      check(x.hands.empty() != x.reconstructor.empty(), "infer",
            "give either --hands (reconstructions) or --reconstructor with --boxes");
      const auto vertices = render::parse_rigid_vertices(x.rigid_vertices, "--icp-rigid-vertices");
      const auto solver = render::parse_rigid_solver(x.rigid_solver, "--icp-rigid-solver");
      for (auto* opt : {rigid_vertices, restart, restart_axes, rigid_solver})
        check(opt->count() == 0 || (x.icp_rigid && !x.no_icp), opt->get_name(),
              "needs the rigid refinement (not with --no-icp-rigid or --no-icp)");
      check(restart_axes->count() == 0 || x.restart_deg > 0, "--icp-rigid-restart-axes",
            "needs restarts (--icp-rigid-restart-deg > 0)");
      // Everything is read and checked before the network runs and before anything is written.
      auto frame = deploy::load_frame(
          {x.rgb, x.depth, x.intrinsics, x.hands, x.boxes, x.extrinsics, x.depth_unit});
      deploy::InferOptions o;
      if (!x.gripper.empty()) o.gripper = labels::load_gripper(x.gripper);
      o.sampler = sampler_options(x.s, deploy::model_sampler_options(x.model));
      deploy::check_rank_memory(o.sampler.grasps, "infer --grasps");
      o.icp = !x.no_icp;
      o.icp_options.point_to_plane = x.point_to_plane;
      o.icp_rigid = x.icp_rigid;  // with --no-icp: skipped, as the ICP it refines
      o.icp_rigid_vertices = vertices;
      o.rigid_options.restart_angle = x.restart_deg * 3.14159265358979323846 / 180;
      o.rigid_options.solver = solver;
      o.rigid_options.restart_axes = x.restart_axes;
      // The model's ranking.json (chosen by sweep-ranking) or the defaults; the flags given on top.
      o.rank = deploy::model_rank_options(x.model);
      // The registrations' threads: the process's (HGF_THREADS or the hardware's), as torch's.
      o.rigid_options.threads = init_runtime().threads;
      if (top_k->count() > 0) o.rank.top_k = x.top_k;
      if (no_collision->count() > 0) o.rank.collision_check = false;
      if (keep_infeasible->count() > 0) o.rank.keep_infeasible = true;
      if (clearance->count() > 0) o.rank.hand_clearance = x.hand_clearance;
      std::optional<deploy::ViewerAssets> viewer;
      if (x.viewer) viewer = deploy::load_viewer_assets(HGF_THREE_DIR);
      auto m = model::load_model(x.model, command_device(x.device, "infer"));
      const auto hand = hand::make_hand_model(x.hand, x.regions);
      if (!x.reconstructor.empty())
        frame = deploy::reconstruct_hands(std::move(frame), deploy::Reconstructor(x.reconstructor),
                                          o.crop_rescale);
      make_dir(x.out);
      const auto results = deploy::infer_frame(m, *hand, frame, o);
      const auto doc =
          deploy::infer_document(frame, results, o, {x.model, x.hand, x.reconstructor});
      deploy::write_infer_outputs(x.out, doc, frame, results, o.gripper, x.draw,
                                  viewer ? &*viewer : nullptr);
      const auto& hands = doc["hands"];
      for (size_t k = 0; k < results.size(); ++k) {
        const auto& r = results[k];
        const auto& h = hands[k];
        std::cout << "hand " << k << " (" << (r.detection.right ? "right" : "left") << "): ICP "
                  << r.icp_status;
        if (r.icp.applied) std::cout << " (shift " << r.icp.shift * 1000 << " mm)";
        std::cout << "; type " << h["taxonomy_top"][0]["name"].get<std::string>() << " (p "
                  << h["taxonomy_top"][0]["probability"].get<double>() << "); kept "
                  << r.ranking.order.size() << " of " << r.T_cam_grasp.size() << " grasps";
        if (!r.ranking.order.empty()) {
          const auto& b = r.ranking.scores[static_cast<size_t>(r.ranking.order[0])];
          std::cout << "; best score " << b.score << ", width " << b.width * 1000 << " mm";
        }
        std::cout << "; " << r.times.total() << " ms\n";
      }
      std::cout << "wrote " << x.out << "/grasps.json, overlay.png, scene.ply"
                << (viewer ? ", viewer.html" : "") << "\n";
      return 0;
    });
  }
  {
    auto* sub = app.add_subcommand(
        "example",
        "render a synthetic camera frame and its infer inputs: OUT/rgb.png, depth.png, "
        "intrinsics.json, hands.json, extrinsics.json, ground_truth.json");
    struct Args {
      std::string out = "build/example";
      uint64_t seed = 7;
      int instances = 48;
      int64_t index = -1;
      double depth_error = 0.04;
      bool left = false;
    };
    auto a = std::make_shared<Args>();
    sub->add_option("--out", a->out, "output folder");
    sub->add_option("--seed", a->seed, "synthetic world seed (7: the bundled model's data)");
    sub->add_option("--instances", a->instances,
                    "object instances per family (48: the bundled model's catalogue, so that a "
                    "test-split object is one it never trained on; docs/dataset.md)")
        ->check(CLI::Range(4, 100000));
    sub->add_option("--index", a->index, "sample index (default: the first test-split sample)");
    sub->add_option("--depth-error", a->depth_error,
                    "metres added to the hand's distance along its ray in hands.json (a WiLoR-like "
                    "depth bias for the Z-only ICP to correct)")
        ->check(CLI::Range(-0.2, 0.2));
    sub->add_flag("--left", a->left, "mirror the frame: a left hand");
    cmds.add(sub, [a] {
      data::SynthOptions opts;
      opts.instances_per_family = a->instances;
      const data::SynthWorld world(opts, a->seed);
      int64_t index = a->index;
      for (int64_t i = 0; index < 0 && i < 10000; ++i)
        if (world.generate(i).split == data::SplitTag::Test) index = i;
      check(index >= 0, "example", "no test-split sample in the first 10000");
      data::FullFrame f;
      const auto s = world.generate(index, &f);
      deploy::write_example(a->out, s, f, a->depth_error, a->left);
      std::cout << "sample " << index << " (" << data::grasp_type_name(s.class_id) << ", "
                << (a->left ? "left" : "right") << " hand): wrote " << a->out
                << "/rgb.png, depth.png, intrinsics.json, hands.json, extrinsics.json, "
                   "ground_truth.json\n";
      return 0;
    });
  }
}

}  // namespace hgf::cli
