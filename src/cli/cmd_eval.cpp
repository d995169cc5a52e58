// Sampling and evaluation sub-commands: `sample` (grasps for one dataset sample), `eval` (the
// paper's metrics on a split, report + plots), `emd` (between two grasp files), `ablate` (the
// 8-variant ablation on the synthetic benchmark), `noise-curve` (ablations at several
// hand-noise levels as curves) and `compare` (two evaluations of the same samples, paired).
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <optional>

#include "cli/commands.hpp"
#include "cli/common.hpp"
#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/json_io.hpp"
#include "core/runtime.hpp"
#include "data/hand_noise.hpp"
#include "data/objects.hpp"
#include "data/preview.hpp"
#include "data/taxonomy.hpp"
#include "deploy/infer.hpp"
#include "eval/ablate.hpp"
#include "eval/compare.hpp"
#include "eval/evaluate.hpp"
#include "eval/grasp_io.hpp"
#include "eval/image_probe.hpp"
#include "eval/noise_curve.hpp"
#include "eval/rank_sweep.hpp"
#include "eval/report.hpp"
#include "eval/sweep.hpp"
#include "eval/wrist_study.hpp"
#include "geometry/se3.hpp"
#include "labels/gripper.hpp"

namespace hgf::cli {

namespace sfs = std::filesystem;

namespace {
// The samples a command measures against the model's training objects, said on stderr when some
// were trained on: a number over them would not measure unseen objects.
std::optional<data::ObjectOverlap> seen_in_training(const std::string& model,
                                                    const data::Dataset& ds,
                                                    const std::string& split, int64_t max_samples) {
  auto seen = eval::training_overlap(model, ds, max_samples);
  if (seen && seen->objects_seen > 0)
    std::cerr << "warning: " << model << ": " << seen->describe() << " of split '" << split
              << "' of " << ds.dir() << " were in the model's training split ("
              << data::kTrainingObjectsFile << "): those samples do not measure unseen objects\n";
  return seen;
}
}  // namespace

void add_eval_commands(CLI::App& app, Commands& cmds) {
  {
    auto* sub = app.add_subcommand(
        "sample",
        "generate grasps for one dataset sample: OUT/grasps.json, ground_truth.json, grasps.png");
    struct Args {
      std::string model, data, split = "test", out = "build/sample", device = "cpu";
      int64_t index = 0;
      SamplerArgs s;
    };
    auto a = std::make_shared<Args>();
    sub->add_option("--model", a->model, "model folder (config.json + model.safetensors)")
        ->required();
    add_device_option(sub, a->device);
    sub->add_option("--data", a->data, "dataset folder")->required();
    sub->add_option("--split", a->split, "split the index counts in")
        ->check(CLI::IsMember({"train", "val", "test", "all"}));
    sub->add_option("--index", a->index, "sample index within the split")->check(non_negative());
    sub->add_option("--out", a->out, "output folder");
    add_sampler_args(sub, a->s);
    cmds.add(sub, [a] {
      auto m = model::load_model(a->model, command_device(a->device, "sample"));
      const data::Dataset ds(a->data, a->split);
      check(a->index < ds.size(), a->data,
            "--index " + std::to_string(a->index) + " outside the " + std::to_string(ds.size()) +
                " samples of split '" + a->split + "'");
      const auto o = sampler_options(a->s);
      const auto gs = sampling::sample_grasps(m, eval::hand_inputs(m, ds, {a->index}), o);
      const auto s = ds.get(a->index);
      make_dir(a->out);
      const auto probs = torch::sigmoid(gs.perception.contact_logits[0]).contiguous();
      const auto cls = torch::softmax(gs.perception.class_logits[0], 0).contiguous();
      const auto tax = data::taxonomy_top(
          std::vector<float>(cls.data_ptr<float>(), cls.data_ptr<float>() + cls.numel()), 5);
      const auto gripper = labels::default_gripper();
      const auto poses = se3::to_pose_set(gs.T_wrist_grasp[0]);
      nlohmann::json grasps = nlohmann::json::array();
      for (const auto& P : poses)
        grasps.push_back(
            {{"T_wrist_grasp", pose_to_json(P)}, {"T_cam_grasp", pose_to_json(s.T_cam_wrist * P)}});
      const nlohmann::json frames = {
          {"units", "metres, radians"},
          {"T_a_b", "maps b coordinates into frame a (row-major 4x4)"},
          {"wrist", "W: MANO root joint, model canonical axes (docs/frames.md)"},
          {"cam", "C: OpenCV camera (x right, y down, z forward)"},
          {"grasp", "G: TCP origin, z approach, x closing (docs/gripper.md)"}};
      const nlohmann::json head = {{"schema", "hograspflow.grasp_set/1"},
                                   {"frames", frames},
                                   {"gripper", labels::gripper_json(gripper)},
                                   {"model", a->model},
                                   {"data", a->data},
                                   {"split", a->split},
                                   {"index", a->index},
                                   {"T_cam_wrist", pose_to_json(s.T_cam_wrist)},
                                   // The networks read the estimated hand; its wrist is what a
                                   // deployment would map the grasps with (docs/dataset.md).
                                   {"T_cam_wrist_estimate", pose_to_json(s.estimate.T_cam_wrist)},
                                   {"sampler", o.to_json()}};
      auto out = head;
      out["source"] = "generated";
      out["taxonomy_top5"] = tax;
      out["contact"] =
          std::vector<float>(probs.data_ptr<float>(), probs.data_ptr<float>() + probs.numel());
      out["grasps"] = grasps;
      fs::write_file_atomic(a->out + "/grasps.json", out.dump(1) + "\n");
      auto gt = head;
      gt["source"] = "ground truth";
      gt["class_id"] = s.class_id;
      gt["grasps"] = nlohmann::json::array();
      for (size_t g = 0; g < s.T_wrist_grasp.size(); ++g)
        gt["grasps"].push_back({{"T_wrist_grasp", pose_to_json(s.T_wrist_grasp[g])},
                                {"T_cam_grasp", pose_to_json(s.T_cam_wrist * s.T_wrist_grasp[g])},
                                {"width", s.grasp_width[g]}});
      fs::write_file_atomic(a->out + "/ground_truth.json", gt.dump(1) + "\n");
      // Picture: generated (left, with predicted contacts) | ground truth (right, labels).
      const int S = ds.crop_size();
      const std::vector<float> pc(probs.data_ptr<float>(), probs.data_ptr<float>() + probs.numel());
      const size_t shown = std::min<size_t>(poses.size(), 24);
      const std::vector<Eigen::Matrix4d> few(poses.begin(),
                                             poses.begin() + static_cast<long>(shown));
      const std::vector<double> w(shown, gripper.max_opening * 0.6);
      const auto left = data::grasp_panel(s, S, few, w, gripper, 2, pc);
      const auto right =
          data::grasp_panel(s, S, s.T_wrist_grasp, s.grasp_width, gripper, 2, s.contact);
      render::Image img(left.width * 2 + 6, left.height);
      render::blit(img, left, 0, 0);
      render::blit(img, right, left.width + 6, 0);
      render::write_png(a->out + "/grasps.png", img);
      const auto e = eval::emd(poses, s.T_wrist_grasp);
      std::cout << "sample " << a->index << " (" << data::grasp_type_name(s.class_id)
                << "): " << poses.size() << " grasps; predicted type "
                << tax[0]["name"].get<std::string>()
                << " (p = " << tax[0]["probability"].get<double>() << "); EMD to the "
                << s.num_grasps() << " ground-truth grasps " << e.emd << " (rotation " << e.rotation
                << " rad, translation " << e.translation << " m)\n"
                << "wrote " << a->out << "/grasps.json, ground_truth.json, grasps.png\n";
      return 0;
    });
  }
  {
    auto* sub = app.add_subcommand(
        "eval", "evaluate a model on a split: OUT/report.md, metrics.json, plots");
    struct Args {
      std::string model, data, out = "build/eval", device = "cpu";
      eval::EvalOptions e;
      int64_t denoise_index = 0;
      double near_rotation_deg = 20.0;
      SamplerArgs s;
      double restart_deg =
          deploy::InferOptions{}.rigid_options.restart_angle * 180 / 3.14159265358979323846;
      std::string sim_options,
          wrist = "true", depth_noise = "none",
          rigid_vertices = render::rigid_vertices_name(deploy::InferOptions{}.icp_rigid_vertices),
          rigid_solver = render::rigid_solver_name(deploy::InferOptions{}.rigid_options.solver);
    };
    auto a = std::make_shared<Args>();
    sub->add_option("--model", a->model, "model folder")->required();
    add_device_option(sub, a->device);
    sub->add_option("--data", a->data, "dataset folder")->required();
    sub->add_option("--split", a->e.split, "split to evaluate")
        ->check(CLI::IsMember({"train", "val", "test", "all"}));
    sub->add_option("--out", a->out, "report folder");
    sub->add_option("--max-samples", a->e.max_samples,
                    "evaluate this many (evenly spaced); 0 = all")
        ->check(non_negative());
    sub->add_option("--coverage-radius", a->e.coverage_radius,
                    "geodesic radius (m + rad) for coverage / precision")
        ->check(positive());
    sub->add_option("--near-translation", a->e.near_translation,
                    "coverage / precision 'near': translation within this many metres (and the "
                    "rotation within --near-rotation-deg)")
        ->check(positive());
    sub->add_option("--near-rotation-deg", a->near_rotation_deg,
                    "coverage / precision 'near': rotation within this many degrees")
        ->check(CLI::Range(0.0, 180.0));
    sub->add_option("--denoise-index", a->denoise_index, "sample drawn in denoising.png")
        ->check(non_negative());
    sub->add_flag("--simulate", a->e.simulate,
                  "also execute the grasps in MuJoCo: success@1 / @10 / all, labels, baselines "
                  "(docs/simulation.md)");
    sub->add_option("--sim-options", a->sim_options, "trial protocol JSON for --simulate");
    sub->add_option("--wrist", a->wrist,
                    "--simulate: where the generated grasps sit on the object: 'true' (the "
                    "labels' wrist, as if the hand estimate's wrist were right) or 'estimated' "
                    "(as infer places them: the reconstructed wrist, the Z-only ICP on the depth "
                    "crop for the RGB-D ranking; docs/evaluation.md)");
    auto* rigid =
        sub->add_flag("--icp-rigid,!--no-icp-rigid", a->e.icp_rigid,
                      "--wrist estimated: after the Z-only ICP, register the hand to the depth in "
                      "all six degrees of freedom (corrects the wrist rotation too; default on, as "
                      "infer; --no-icp-rigid: the paper's Z-only ICP)");
    auto* rigid_vertices = sub->add_option(
        "--icp-rigid-vertices", a->rigid_vertices,
        "--wrist estimated: the vertices the rigid refinement registers, 'hand-then-palm' "
        "(every camera-facing one, then the palm's from there; infer's default), 'hand' or "
        "'palm' (the palm's alone)");
    auto* restart =
        sub->add_option(
               "--icp-rigid-restart-deg", a->restart_deg,
               "--wrist estimated: the rigid refinement also starts from the hand turned by ± this "
               "many "
               "degrees about each camera axis and keeps the best-supported run (0: one start; "
               "default: infer's)")
            ->check(CLI::Range(0.0, 180.0));
    auto* restart_axes =
        add_restart_axes_option(sub, a->e.icp_rigid_options.restart_axes, "--wrist estimated: ");
    auto* rigid_solver = sub->add_option(
        "--icp-rigid-solver", a->rigid_solver,
        "--wrist estimated: the rigid refinement's solver, 'welsch' (annealed Welsch kernel) or "
        "'trimmed' (trimmed ICP; default: infer's)");
    sub->add_option("--depth-noise", a->depth_noise,
                    "--simulate: a depth camera's errors added to each depth crop before the "
                    "ICP, the RGB-D ranking and the peer read it: 'none' (exact), 'tof' (a "
                    "time-of-flight camera's) or '2x' (docs/evaluation.md)");
    sub->add_option("--sim-max-labels", a->e.sim_max_labels,
                    "ground-truth labels simulated per sample (evenly spaced)")
        ->check(CLI::Range(1, 100000));
    auto* clearance =
        sub->add_option("--hand-clearance", a->e.rank.hand_clearance,
                        "RGB-D ranking: depth points this close (m) to the estimated hand are "
                        "the hand's, not obstacles (infer's --hand-clearance; 0: the hand stays; "
                        "default: the model's ranking.json, else " +
                            format_number(eval::RankOptions{}.hand_clearance) + ")")
            ->check(CLI::Range(0.0, 0.1));
    sub->add_option("--hand", a->e.hand_model,
                    "the dataset's hand model: 'procedural' (synth) or MANO_RIGHT.npz "
                    "(label-hograspnet data)");
    sub->add_option("--regions", a->e.hand_regions, "CPF region file for a MANO hand model");
    add_sampler_args(sub, a->s);
    cmds.add(sub, [a, clearance, rigid, rigid_vertices, restart, rigid_solver, restart_axes] {
      auto o = a->e;
      o.icp_rigid_options.threads = init_runtime().threads;  // the process's, as torch's
      o.near_rotation = a->near_rotation_deg * 3.14159265358979323846 / 180.0;
      // Ranked as infer ranks with this model (its ranking.json), the clearance as given.
      o.rank = deploy::model_rank_options(a->model);
      if (clearance->count() > 0) o.rank.hand_clearance = a->e.rank.hand_clearance;
      if (!a->sim_options.empty()) {
        check(o.simulate, "--sim-options", "needs --simulate");
        o.sim = sim::load_sim_options(a->sim_options);
      }
      o.wrist = eval::parse_wrist(a->wrist, "--wrist");
      check(o.simulate || o.wrist == eval::Wrist::True, "--wrist", "needs --simulate");
      check(rigid->count() == 0 || o.wrist == eval::Wrist::Estimated, "--icp-rigid",
            "needs --wrist estimated (the true wrist is not corrected)");
      o.icp_rigid_vertices =
          render::parse_rigid_vertices(a->rigid_vertices, "--icp-rigid-vertices");
      check(rigid_vertices->count() == 0 || (o.wrist == eval::Wrist::Estimated && o.icp_rigid),
            "--icp-rigid-vertices", "needs --wrist estimated and the rigid refinement");
      check(restart->count() == 0 || (o.wrist == eval::Wrist::Estimated && o.icp_rigid),
            "--icp-rigid-restart-deg", "needs --wrist estimated and the rigid refinement");
      o.icp_rigid_options.restart_angle = a->restart_deg * 3.14159265358979323846 / 180;
      o.icp_rigid_options.solver =
          render::parse_rigid_solver(a->rigid_solver, "--icp-rigid-solver");
      check(rigid_solver->count() == 0 || (o.wrist == eval::Wrist::Estimated && o.icp_rigid),
            "--icp-rigid-solver", "needs --wrist estimated and the rigid refinement");
      check(restart_axes->count() == 0 || (o.wrist == eval::Wrist::Estimated && o.icp_rigid),
            "--icp-rigid-restart-axes", "needs --wrist estimated and the rigid refinement");
      check(restart_axes->count() == 0 || o.icp_rigid_options.restart_angle > 0,
            "--icp-rigid-restart-axes", "needs restarts (--icp-rigid-restart-deg > 0)");
      o.depth_noise = render::depth_noise(a->depth_noise, "--depth-noise");
      check(o.simulate || !o.depth_noise.enabled(), "--depth-noise",
            "needs --simulate (only the simulated rankings and the ICP read the depth)");
      auto m = model::load_model(a->model, command_device(a->device, "eval"));
      const data::Dataset ds(a->data, a->e.split);
      // Sampled as infer samples with this model (its sampler.json), the flags on top.
      o.sampler = sampler_options(a->s, deploy::model_sampler_options(a->model));
      const auto seen = seen_in_training(a->model, ds, o.split, o.max_samples);
      auto r = eval::evaluate(m, ds, o,
                              model::method_name(m->config().method) + " / " +
                                  model::variant_name(m->config().perception.variant));
      r.seen_in_training = seen;
      eval::write_report({r}, o, a->out, "Evaluation of " + a->model + " on " + a->data);
      eval::denoising_figure(m, ds, std::min(a->denoise_index, ds.size() - 1), o.sampler,
                             a->out + "/denoising.png");
      const auto s = r.summary();
      std::cout << "TA " << s["ta_top1"].get<double>() << " %, CA " << s["ca"].get<double>()
                << " %, EMD " << s["emd"]["mean"].get<double>() << " ± "
                << s["emd"]["std"].get<double>() << " over " << r.samples.size() << " samples\n";
      if (o.simulate) {
        const auto& sm = s["sim"];
        auto pct = [](const nlohmann::json& v) {
          return v.is_number() ? std::to_string(v.get<double>()) + " %" : std::string("n/a");
        };
        std::cout << "simulated on " << sm["samples"].get<int64_t>() << " samples: success@1 "
                  << pct(sm["success_at_1"]) << ", @10 " << pct(sm["success_at_10"])
                  << " (ranked with depth: @1 " << pct(sm["success_at_1_depth"]) << ", @10 "
                  << pct(sm["success_at_10_depth"]) << "), all " << pct(sm["success_all"])
                  << "; labels " << pct(sm["labels"]) << "\n";
        if (sm["wrist"].is_object())
          std::cout << "estimated wrist: median error " << sm["wrist"]["rotation_error_deg"]
                    << " deg, " << sm["wrist"]["translation_error_mm"] << " mm; after the ICP "
                    << sm["wrist"]["rotation_error_icp_deg"] << " deg, "
                    << sm["wrist"]["translation_error_icp_mm"] << " mm (applied on "
                    << pct(sm["wrist"]["icp_applied"])
                    << " of the samples, the rigid refinement on "
                    << pct(sm["wrist"]["rigid_applied"]) << ")\n";
      }
      std::cout << "wrote " << a->out << "/report.md\n";
      return 0;
    });
  }
  {
    auto* sub = app.add_subcommand(
        "sweep-guidance",
        "choose CFG w and approach guidance λ_gd on a split (default val): OUT/sweep.md, .jsonl, "
        ".png");
    struct Args {
      std::string model, data, out = "build/sweep", device = "cpu";
      eval::GuidanceSweepOptions g;
      SamplerArgs s;
      std::string sim_options;
    };
    auto a = std::make_shared<Args>();
    sub->add_option("--model", a->model, "model folder")->required();
    add_device_option(sub, a->device);
    sub->add_option("--data", a->data, "dataset folder")->required();
    sub->add_option("--split", a->g.eval.split, "split to choose on (default val)")
        ->check(CLI::IsMember({"train", "val", "test", "all"}));
    sub->add_option("--out", a->out, "output folder");
    sub->add_option("--max-samples", a->g.eval.max_samples,
                    "samples per grid point (evenly spaced; default 40)")
        ->check(CLI::Range(int64_t{1}, int64_t{100000}));
    sub->add_option("--cfg-weights", a->g.cfg_weights, "CFG weights w (default 1 1.5 2 3)")
        ->delimiter(',')
        ->check(CLI::Range(0.0, 20.0));
    sub->add_option("--guidance-weights", a->g.guidance_weights,
                    "approach guidance weights λ_gd (default 0 1e-3 1e-2 3e-2 1e-1)")
        ->delimiter(',')
        ->check(CLI::Range(0.0, 10.0));
    sub->add_flag("--simulate", a->g.eval.simulate,
                  "also simulate the grasps and choose by success@10 (docs/simulation.md)");
    sub->add_option("--sim-options", a->sim_options, "trial protocol JSON for --simulate");
    add_sampler_args(sub, a->s);
    cmds.add(sub, [a] {
      auto g = a->g;
      if (!a->sim_options.empty()) {
        check(g.eval.simulate, "--sim-options", "needs --simulate");
        g.eval.sim = sim::load_sim_options(a->sim_options);
      }
      auto m = model::load_model(a->model, command_device(a->device, "sweep-guidance"));
      const data::Dataset ds(a->data, g.eval.split);
      seen_in_training(a->model, ds, g.eval.split, g.eval.max_samples);
      // On top of the model's sampler.json (what infer runs), since the choice goes into it.
      g.eval.sampler = sampler_options(a->s, deploy::model_sampler_options(a->model));
      g.eval.rank = deploy::model_rank_options(a->model);
      const auto s = eval::sweep_guidance(m, ds, g);
      eval::write_guidance_sweep(s, g, a->out, "Guidance sweep of " + a->model + " on " + a->data);
      const auto& b = s.points[s.best];
      std::cout << "chosen by " << s.criterion << ": w = " << b.cfg_weight
                << ", λ_gd = " << b.guidance_weight << " (symmetric EMD " << b.emd_symmetric()
                << "); wrote " << a->out << "/sweep.md\n";
      return 0;
    });
  }
  {
    auto* sub = app.add_subcommand(
        "sweep-ranking",
        "choose the ranking's options by simulated success@10 on a split (default val): every "
        "generated grasp simulated once, ranked under each grid point: OUT/rank_sweep.md, "
        ".jsonl, .png");
    struct Args {
      std::string model, data, out = "build/rank-sweep", device = "cpu", sim_options, write_ranking;
      eval::RankSweepOptions r;
      std::vector<int> at_max_opening{0, 1}, contact_obstacles{0};
      SamplerArgs s;
    };
    auto a = std::make_shared<Args>();
    sub->add_option("--model", a->model, "model folder")->required();
    add_device_option(sub, a->device);
    sub->add_option("--data", a->data, "dataset folder")->required();
    sub->add_option("--split", a->r.eval.split, "split to choose on (default val)")
        ->check(CLI::IsMember({"train", "val", "test", "all"}));
    sub->add_option("--out", a->out, "output folder");
    sub->add_option("--max-samples", a->r.eval.max_samples, "samples (evenly spaced; default 120)")
        ->check(CLI::Range(int64_t{1}, int64_t{100000}));
    sub->add_option("--contact-sigmas", a->r.contact_sigmas,
                    "contact σ values, m (default 0.015,0.02,0.03,0.05)")
        ->delimiter(',')
        ->check(CLI::Range(1e-4, 1.0));
    sub->add_option("--contact-thresholds", a->r.contact_thresholds,
                    "contact probability thresholds (default 0.3,0.5,0.7)")
        ->delimiter(',')
        ->check(CLI::Range(0.0, 1.0));
    sub->add_option("--density-powers", a->r.density_powers,
                    "density exponents p in density^p · contact (default 0.5,1,2,4)")
        ->delimiter(',')
        ->check(CLI::Range(0.0, 16.0));
    sub->add_option("--max-collision-points", a->r.max_collision_points,
                    "depth points tolerated in the gripper boxes (default 0,1,3)")
        ->delimiter(',')
        ->check(CLI::Range(0, 1000));
    sub->add_option("--box-inflations", a->r.box_inflations,
                    "collision box growth, m (default 0,0.003,0.006,0.01)")
        ->delimiter(',')
        ->check(CLI::Range(0.0, 0.05));
    sub->add_option("--hand-clearances", a->r.hand_clearances,
                    "hand clearances, m (default 0.01,0.015,0.02,0.025)")
        ->delimiter(',')
        ->check(CLI::Range(0.0, 0.1));
    sub->add_option(
           "--collision-at-max-opening", a->at_max_opening,
           "collision boxes at the planned width (0) and/or opened fully (1) (default 0,1)")
        ->delimiter(',')
        ->check(CLI::Range(0, 1));
    sub->add_option("--contact-obstacles", a->contact_obstacles,
                    "predicted contact vertices as object points in the collision check, "
                    "demoting the grasps that hit them: no (0) and/or yes (1) (default 0: it "
                    "did not generalise on the bundled model)")
        ->delimiter(',')
        ->check(CLI::Range(0, 1));
    sub->add_option("--sim-options", a->sim_options, "trial protocol JSON");
    sub->add_option("--write-ranking", a->write_ranking,
                    "write the chosen ranking options here (the model's ranking.json is what "
                    "infer, serve and eval rank with)");
    add_sampler_args(sub, a->s);
    cmds.add(sub, [a] {
      auto r = a->r;
      // Checked before the sweep, so a bad path fails now, not after the simulation. The report
      // folder is made first: the ranking file may go inside it.
      if (!a->write_ranking.empty()) {
        std::error_code ec;
        std::filesystem::create_directories(a->out, ec);
        check(!ec, a->out, "cannot create the output folder: " + ec.message());
        fs::check_output_target(a->write_ranking);
      }
      r.collision_at_max_opening.clear();
      for (int v : a->at_max_opening) r.collision_at_max_opening.push_back(v != 0);
      r.contact_obstacles.clear();
      for (int v : a->contact_obstacles) r.contact_obstacles.push_back(v != 0);
      if (!a->sim_options.empty()) r.eval.sim = sim::load_sim_options(a->sim_options);
      auto m = model::load_model(a->model, command_device(a->device, "sweep-ranking"));
      const data::Dataset ds(a->data, r.eval.split);
      seen_in_training(a->model, ds, r.eval.split, r.eval.max_samples);
      // The model's sampler.json (what infer runs): the grasps ranked are infer's.
      r.eval.sampler = sampler_options(a->s, deploy::model_sampler_options(a->model));
      r.current = deploy::model_rank_options(a->model);  // the baseline: how it ranks now
      const auto s = eval::sweep_ranking(m, ds, r);
      eval::write_rank_sweep(s, r, a->out, "Ranking sweep of " + a->model + " on " + a->data);
      const auto& b = s.points[s.best];
      std::cout << "chosen: " << b.rank.to_json().dump() << " (criterion "
                << eval::format_fixed(b.criterion(), 2) << " %, current "
                << eval::format_fixed(s.current.criterion(), 2) << " %); wrote " << a->out
                << "/rank_sweep.md\n";
      if (!a->write_ranking.empty()) {
        fs::write_file_atomic(a->write_ranking, b.rank.to_json().dump(1) + "\n");
        std::cout << "wrote " << a->write_ranking << "\n";
      }
      return 0;
    });
  }
  {
    auto* sub = app.add_subcommand(
        "sweep-steps",
        "choose the ODE solver and step count by simulated success@10 against 40 Euler steps: "
        "OUT/steps.md, .jsonl, .png (--write-sampler: the chosen setting into a sampler.json)");
    struct Args {
      std::string model, data, out = "build/sweep-steps", sim_options, write_sampler;
      std::string device = "cpu";
      eval::StepsSweepOptions g;
      bool no_simulate = false;
      SamplerArgs s;
    };
    auto a = std::make_shared<Args>();
    sub->add_option("--model", a->model, "model folder (a flow model)")->required();
    add_device_option(sub, a->device);
    sub->add_option("--data", a->data, "dataset folder")->required();
    sub->add_option("--split", a->g.eval.split, "split (default test)")
        ->check(CLI::IsMember({"train", "val", "test", "all"}));
    sub->add_option("--out", a->out, "output folder");
    sub->add_option("--max-samples", a->g.eval.max_samples,
                    "samples per point (evenly spaced; default 120)")
        ->check(CLI::Range(int64_t{1}, int64_t{100000}));
    sub->add_option("--solvers", a->g.solvers, "ODE solvers (default euler,rk4)")
        ->delimiter(',')
        ->check(CLI::IsMember({"euler", "rk4"}));
    sub->add_option("--step-counts", a->g.steps, "step counts (default 4,6,8,10,20,40)")
        ->delimiter(',')
        ->check(CLI::Range(int64_t{1}, sampling::SamplerOptions::kMaxSteps));
    sub->add_option("--reference-steps", a->g.reference_steps,
                    "Euler steps of the reference (default 40, the paper's)")
        ->check(CLI::Range(int64_t{1}, sampling::SamplerOptions::kMaxSteps));
    sub->add_flag("--no-simulate", a->no_simulate,
                  "no MuJoCo trials: choose by symmetric EMD (within 1 % of the reference)");
    sub->add_option("--sim-options", a->sim_options, "trial protocol JSON");
    sub->add_option("--write-sampler", a->write_sampler,
                    "write the sampler options with the chosen solver and steps here (e.g. the "
                    "model's sampler.json)");
    add_sampler_args(sub, a->s);
    cmds.add(sub, [a] {
      auto g = a->g;
      g.eval.simulate = !a->no_simulate;
      if (!a->sim_options.empty()) {
        check(g.eval.simulate, "--sim-options", "cannot go with --no-simulate");
        g.eval.sim = sim::load_sim_options(a->sim_options);
      }
      // Checked before the sweep, so a bad path fails now, not after the report is written. The
      // report folder is made first: the sampler file may go inside it (as in the docs).
      if (!a->write_sampler.empty()) {
        std::error_code ec;
        std::filesystem::create_directories(a->out, ec);
        check(!ec, a->out, "cannot create the output folder: " + ec.message());
        fs::check_output_target(a->write_sampler);
      }
      auto m = model::load_model(a->model, command_device(a->device, "sweep-steps"));
      const data::Dataset ds(a->data, g.eval.split);
      seen_in_training(a->model, ds, g.eval.split, g.eval.max_samples);
      g.eval.sampler = sampler_options(a->s, deploy::model_sampler_options(a->model));
      g.eval.rank = deploy::model_rank_options(a->model);
      const auto s = eval::sweep_steps(m, ds, g);
      eval::write_steps_sweep(s, g, a->out, "Solver steps of " + a->model + " on " + a->data);
      const auto& c = s.points[s.chosen];
      std::cout << "chosen by " << s.criterion << ": " << c.solver << " " << c.steps
                << " steps; wrote " << a->out << "/steps.md\n";
      if (!a->write_sampler.empty()) {
        auto o = g.eval.sampler;
        o.ode.solver = generative::parse_ode_solver(c.solver);
        o.ode.steps = c.steps;
        o.ode.grid.clear();
        fs::write_file_atomic(a->write_sampler, o.to_json().dump(1) + "\n");
        std::cout << "wrote " << a->write_sampler << "\n";
      }
      return 0;
    });
  }
  {
    auto* sub = app.add_subcommand("emd", "EMD between two grasp-set JSON files (same frame)");
    struct Args {
      std::string a, b, key = "T_wrist_grasp";
      bool json = false;
      int hand = -1;
    };
    auto a = std::make_shared<Args>();
    sub->add_option("A", a->a,
                    "first grasp file: a list of 4x4 poses, {\"grasps\": [...]} or infer's "
                    "grasps.json")
        ->required();
    sub->add_option("B", a->b, "second grasp file")->required();
    sub->add_option("--key", a->key,
                    "pose key in {\"grasps\": [...]} files (T_wrist_grasp, T_cam_grasp)");
    sub->add_option("--hand", a->hand,
                    "which hand of an infer grasps.json (0-based; needed when it lists several; "
                    "a plain grasp file ignores it)")
        ->check(CLI::Range(0, 63));
    sub->add_flag("--json", a->json, "print JSON");
    cmds.add(sub, [a] {
      const auto e = eval::emd(eval::read_pose_set(a->a, a->key, a->hand),
                               eval::read_pose_set(a->b, a->key, a->hand));
      if (a->json)
        std::cout << nlohmann::json({{"emd", e.emd},
                                     {"rotation", e.rotation},
                                     {"translation", e.translation},
                                     {"n", e.n},
                                     {"m", e.m}})
                         .dump()
                  << "\n";
      else
        std::cout << "EMD " << e.emd << " (rotation part " << e.rotation
                  << " rad, translation part " << e.translation << " m) between " << e.n << " and "
                  << e.m << " grasps\n";
      return 0;
    });
  }
  {
    auto* sub = app.add_subcommand(
        "probe-image",
        "what the image adds to a model's taxonomy head: its TA with the image, the image alone, "
        "a blank image and another sample's image (eval/image_probe.hpp)");
    struct Args {
      std::string model, device = "cpu", data, split = "test", out;
      int64_t max_samples = 400;
    };
    auto a = std::make_shared<Args>();
    sub->add_option("--model", a->model, "model folder (a variant with an image)")->required();
    add_device_option(sub, a->device);
    sub->add_option("--data", a->data, "dataset folder")->required();
    sub->add_option("--split", a->split, "split to probe (default test)")
        ->check(CLI::IsMember({"train", "val", "test", "all"}));
    sub->add_option("--max-samples", a->max_samples,
                    "probe this many, evenly spaced (default 400; 0 = all)")
        ->check(non_negative());
    sub->add_option("--out", a->out, "folder for probe.json and probe.md (default: print only)");
    cmds.add(sub, [a] {
      auto m = model::load_model(a->model, command_device(a->device, "probe-image"));
      const data::Dataset ds(a->data, a->split);
      const auto r = eval::probe_image(m, ds, a->max_samples);
      const auto md = "# Image probe of " + a->model + " on " + a->data + " (" + a->split +
                      ")\n\n" + r.to_markdown();
      if (!a->out.empty()) {
        std::error_code ec;
        std::filesystem::create_directories(a->out, ec);
        check(!ec, a->out, "cannot create the output folder: " + ec.message());
        auto j = r.to_json();
        j["model"] = a->model;
        j["data"] = a->data;
        j["split"] = a->split;
        j["max_samples"] = a->max_samples;
        j["variant"] = model::variant_name(m->config().perception.variant);
        fs::write_file_atomic(a->out + "/probe.json", j.dump(2) + "\n");
        fs::write_file_atomic(a->out + "/probe.md", md);
      }
      std::cout << md;
      return 0;
    });
  }
  {
    auto* sub = app.add_subcommand(
        "ablate", "train + evaluate the 8 ablation variants on the synthetic benchmark");
    struct Args {
      std::string budget = "smoke", out, hand_noise = "none", train_overrides;
      std::vector<std::string> variants;
      bool simulate = true;
      int64_t samples = 0;        // 0: the budget's
      int64_t eval_samples = -1;  // -1: the budget's; 0: the whole test split
      int instances_per_family = eval::AblateBudget::kDefaultInstancesPerFamily;
    };
    auto a = std::make_shared<Args>();
    sub->add_option("--budget", a->budget, "smoke (minutes) or full (the committed report)")
        ->check(CLI::IsMember({"smoke", "full"}));
    sub->add_option("--hand-noise", a->hand_noise,
                    "the hand the networks read: none (the true hand), wilor, 2x or 4x (an "
                    "estimate; docs/dataset.md)")
        ->check(CLI::IsMember(data::hand_noise_levels()));
    sub->add_option("--out", a->out,
                    "output folder (default build/ablate-<budget>, build/ablate-<budget>-<noise> "
                    "with --hand-noise)");
    sub->add_option("--variants", a->variants,
                    "only these of the 8, comma-separated <method>/<conditioning> (e.g. "
                    "flow/hand-only,flow/image+codebook); default all")
        ->delimiter(',');
    sub->add_flag("--simulate,!--no-simulate", a->simulate,
                  "execute every variant's grasps in MuJoCo (default on; docs/simulation.md)");
    sub->add_option("--train-overrides", a->train_overrides,
                    "JSON file of training-config fields replaced for all 8 runs, e.g. "
                    "{\"lr\": 0.001, \"model\": {\"t_schedule\": \"logit-normal\"}}; needs --out");
    sub->add_option("--samples", a->samples,
                    "synthetic samples to generate, all splits (default the budget's: 48 smoke, "
                    "1600 full), at the same training length; samples are made by index, so a "
                    "larger set holds the smaller one; needs --out")
        ->check(CLI::Range(int64_t{1}, int64_t{1} << 24));
    sub->add_option("--eval-samples", a->eval_samples,
                    "test samples evaluated, evenly spaced (default the budget's: 3 smoke, 120 "
                    "full; 0: the whole test split); a folder's runs are reused and evaluated "
                    "again, and variants outside --variants evaluated with other options are "
                    "left out of the report")
        ->check(CLI::Range(int64_t{0}, int64_t{1} << 24));
    sub->add_option("--instances", a->instances_per_family,
                    "object instances per family in the synthetic catalogue, as synth's "
                    "--instances (default 12: 9 train, 1 val, 2 test per family; more give more "
                    "training objects and other test objects); other than 12 needs --out")
        ->check(CLI::Range(eval::AblateBudget::kMinInstancesPerFamily,
                           eval::AblateBudget::kMaxInstancesPerFamily));
    cmds.add(sub, [a] {
      // A folder's finished runs are reused, so another recipe needs a folder of its own.
      for (const auto& [given, flag] :
           {std::pair{!a->train_overrides.empty(), "--train-overrides"},
            std::pair{a->samples > 0, "--samples"},
            std::pair{a->instances_per_family != eval::AblateBudget::kDefaultInstancesPerFamily,
                      "--instances"}})
        check(
            !given || !a->out.empty(), flag,
            "needs --out: a folder of its own (finished runs in a folder are reused as they are)");
      const auto out = !a->out.empty() ? a->out
                       : a->hand_noise == "none"
                           ? "build/ablate-" + a->budget
                           : "build/ablate-" + a->budget + "-" + a->hand_noise;
      auto budget = eval::ablate_budget(a->budget, a->hand_noise);
      budget.eval.simulate = a->simulate;
      if (a->samples > 0) budget.samples = a->samples;
      budget.instances_per_family = a->instances_per_family;
      if (a->eval_samples >= 0) budget.eval.max_samples = a->eval_samples;
      if (!a->train_overrides.empty())
        eval::override_training(budget,
                                read_json_file(a->train_overrides, "the training overrides"),
                                a->train_overrides);
      const auto md = eval::ablate(budget, out, false, a->variants);
      std::cout << md << "wrote " << out << "/report.md\n";
      return 0;
    });
  }
  {
    auto* sub = app.add_subcommand(
        "eval-wrist",
        "register every sample's reconstructed hand to its depth crop as infer does and measure "
        "the wrist's error (no networks, no simulation): OUT/report.md, summary.json, "
        "wrist.jsonl, wrist_cdf.png");
    struct Args {
      std::string data, out, depth_noise = "none";
      eval::WristStudyOptions o;
      std::string rigid_solver = render::rigid_solver_name(render::RigidIcpOptions{}.solver),
                  rigid_vertices =
                      render::rigid_vertices_name(eval::WristStudyOptions{}.rigid_vertices);
      double restart_deg = render::RigidIcpOptions{}.restart_angle * 180 / 3.14159265358979323846;
      std::vector<double> widths_mm, palm_widths_mm;
    };
    auto a = std::make_shared<Args>();
    for (const double w : a->o.rigid.welsch_widths) a->widths_mm.push_back(w * 1e3);
    for (const double w : a->o.rigid.palm_widths) a->palm_widths_mm.push_back(w * 1e3);
    sub->add_option("--data", a->data, "dataset folder (its samples carry the estimate)")
        ->required();
    sub->add_option("--split", a->o.split, "split to register")
        ->check(CLI::IsMember({"train", "val", "test", "all"}));
    sub->add_option("--out", a->out, "report folder")->required();
    sub->add_option("--max-samples", a->o.max_samples,
                    "register this many (evenly spaced, as eval); 0 = all")
        ->check(non_negative());
    sub->add_option("--hand", a->o.hand_model,
                    "the dataset's hand model: 'procedural' (synth) or MANO_RIGHT.npz");
    sub->add_option("--regions", a->o.hand_regions, "CPF region file for a MANO hand model");
    sub->add_flag("--icp-rigid,!--no-icp-rigid", a->o.icp_rigid,
                  "the rigid refinement after the Z-only ICP (default on, as infer)");
    auto* solver = sub->add_option("--icp-rigid-solver", a->rigid_solver,
                                   "'welsch' (annealed Welsch kernel, infer's) or 'trimmed'");
    auto* vertices = sub->add_option(
        "--icp-rigid-vertices", a->rigid_vertices,
        "'hand-then-palm' (every camera-facing vertex, then the palm's; infer's), 'hand' or "
        "'palm'");
    auto* restart = sub->add_option("--icp-rigid-restart-deg", a->restart_deg,
                                    "restarts turned by ± this many degrees (0: one start)")
                        ->check(CLI::Range(0.0, 180.0));
    auto* axes = add_restart_axes_option(sub, a->o.rigid.restart_axes);
    auto* widths =
        sub->add_option("--welsch-widths-mm", a->widths_mm,
                        "the Welsch solver's kernel widths, one stage each, widest first (mm, "
                        "comma-separated; default infer's)")
            ->delimiter(',');
    auto* palm_widths =
        sub->add_option("--palm-widths-mm", a->palm_widths_mm,
                        "hand-then-palm: the kernel widths of the palm's registration, widest "
                        "first (mm, comma-separated; default infer's)")
            ->delimiter(',');
    auto* iterations = sub->add_option("--welsch-iterations", a->o.rigid.welsch_iterations,
                                       "the Welsch solver's iterations per width")
                           ->check(CLI::Range(1, 1000));
    sub->add_option("--depth-noise", a->depth_noise,
                    "a depth camera's errors added to each crop first: 'none', 'tof' or '2x' (the "
                    "noise eval --depth-noise draws with the same --seed)");
    auto* seed = sub->add_option("--seed", a->o.seed,
                                 "the depth noise's seed (eval draws it from the sampler's seed; "
                                 "the bundled sampler.json's is 0)");
    cmds.add(sub, [a, solver, vertices, restart, axes, widths, palm_widths, iterations, seed] {
      auto o = a->o;
      o.rigid.threads = init_runtime().threads;  // the process's (HGF_THREADS or the hardware's)
      o.rigid.solver = render::parse_rigid_solver(a->rigid_solver, "--icp-rigid-solver");
      o.rigid_vertices = render::parse_rigid_vertices(a->rigid_vertices, "--icp-rigid-vertices");
      o.rigid.restart_angle = a->restart_deg * 3.14159265358979323846 / 180;
      for (auto* opt : {solver, vertices, restart, axes, widths, palm_widths, iterations})
        check(opt->count() == 0 || o.icp_rigid, opt->get_name(),
              "needs the rigid refinement (not with --no-icp-rigid)");
      for (auto* opt : {widths, palm_widths, iterations})
        check(opt->count() == 0 || o.rigid.solver == render::RigidSolver::Welsch, opt->get_name(),
              "needs --icp-rigid-solver welsch");
      check(palm_widths->count() == 0 || o.rigid_vertices == render::RigidVertices::HandThenPalm,
            "--palm-widths-mm", "needs --icp-rigid-vertices hand-then-palm");
      // Kernel widths (mm on the command line, m in the options), checked and annealing.
      auto kernel_widths = [](const std::vector<double>& mm, const std::string& flag) {
        check(!mm.empty(), flag, "needs at least one width");
        std::vector<double> m;
        for (size_t k = 0; k < mm.size(); ++k) {
          // Below 0.1 mm, under any depth camera's noise, the kernel gives every residual
          // zero weight and the stage cannot move the hand.
          check(std::isfinite(mm[k]) && mm[k] >= 0.1 && mm[k] <= 1000, flag,
                "each width must be in [0.1, 1000] mm, got " + format_number(mm[k]));
          check(k == 0 || mm[k] <= mm[k - 1], flag,
                "the widths anneal, widest first: " + format_number(mm[k]) + " mm follows " +
                    format_number(mm[k - 1]) + " mm");
          m.push_back(mm[k] * 1e-3);
        }
        return m;
      };
      o.rigid.welsch_widths = kernel_widths(a->widths_mm, "--welsch-widths-mm");
      o.rigid.palm_widths = kernel_widths(a->palm_widths_mm, "--palm-widths-mm");
      check(axes->count() == 0 || o.rigid.restart_angle > 0, "--icp-rigid-restart-axes",
            "needs restarts (--icp-rigid-restart-deg > 0)");
      o.depth_noise = render::depth_noise(a->depth_noise, "--depth-noise");
      check(seed->count() == 0 || o.depth_noise.enabled(), "--seed",
            "seeds the depth noise: needs --depth-noise tof or 2x");
      const data::Dataset ds(a->data, o.split);
      {  // a bad output path fails now, not after the registrations
        std::error_code ec;
        std::filesystem::create_directories(a->out, ec);
        check(!ec, "--out " + a->out, "cannot create the output folder: " + ec.message());
        fs::check_output_target((std::filesystem::path(a->out) / "report.md").string());
      }
      const auto st = eval::study_wrist(ds, o);
      eval::write_wrist_study(st, a->out);
      const auto sum = st.summary();
      std::cout << "median rotation error " << sum["median_rotation_error_deg"].get<double>()
                << " deg as reconstructed, " << sum["median_rotation_error_icp_deg"].get<double>()
                << " deg after; beyond 8 deg: " << sum["samples_beyond_deg"]["8"].get<int64_t>()
                << " of " << sum["samples"].get<int64_t>() << "\nwrote " << a->out
                << "/report.md\n";
      return 0;
    });
  }
  {
    auto* sub = app.add_subcommand(
        "noise-curve", "metrics against the hand-noise level, from ablations at several levels");
    struct Args {
      std::vector<std::string> ablations;
      std::string out;
    };
    auto a = std::make_shared<Args>();
    sub->add_option("ablations", a->ablations,
                    "ablation folders (`ablate --hand-noise none|wilor|2x|4x`), same budget")
        ->required();
    sub->add_option("--out", a->out, "output folder (report.md, curve.json, one PNG per metric)")
        ->required();
    cmds.add(sub, [a] {
      const auto curve = eval::read_noise_curve(a->ablations);
      eval::write_noise_curve(curve, a->out);
      std::cout << "wrote " << a->out << "/report.md\n";
      return 0;
    });
  }
  {
    auto* sub = app.add_subcommand(
        "compare",
        "paired change B - A of every headline metric, with its standard error, between two "
        "evaluations of the same samples: OUT/compare.md, compare.json, delta_emd_symmetric.png");
    struct Args {
      std::string a, b, result_a, result_b, out;
      std::vector<int> exclude_types;
      std::string data;
    };
    auto a = std::make_shared<Args>();
    sub->add_option("a", a->a,
                    "evaluation folder A (`eval` or `ablate` output: metrics.json, "
                    "per_sample.jsonl)")
        ->required();
    sub->add_option("b", a->b, "evaluation folder B, of the same samples")->required();
    sub->add_option("--result-a", a->result_a,
                    "which result of A (e.g. 'flow / image+codebook'; default: its only one)");
    sub->add_option("--result-b", a->result_b,
                    "which result of B (default: --result-a, or B's "
                    "only one)");
    sub->add_option("--out", a->out, "also write compare.md, compare.json and the histogram here");
    sub->add_option("--exclude-types", a->exclude_types,
                    "GRASP type ids whose samples are left out (e.g. 2: the types whose objects "
                    "one side trained on)")
        ->delimiter(',');
    sub->add_option("--data", a->data,
                    "the dataset both evaluated: the samples' objects for the by-object standard "
                    "error, for records written before eval recorded them");
    cmds.add(sub, [a] {
      auto run_a = eval::read_eval_run(a->a, a->result_a);
      auto run_b = eval::read_eval_run(a->b, a->result_b.empty() ? a->result_a : a->result_b);
      if (!a->data.empty()) {
        for (auto* run : {&run_a, &run_b}) {
          const auto& o = run->options;
          check(o.contains("split") && o.at("split").is_string(), run->dir + "/metrics.json",
                "field 'options.split' must be a string");
          eval::attach_objects(*run, data::Dataset(a->data, o.at("split").get<std::string>()));
        }
      }
      const auto c = eval::compare(run_a, run_b, a->exclude_types);
      if (a->out.empty()) {
        std::cout << eval::comparison_markdown(c);
      } else {
        std::cout << eval::write_comparison(c, a->out) << "wrote " << a->out << "/compare.md\n";
      }
      return 0;
    });
  }
}

}  // namespace hgf::cli
