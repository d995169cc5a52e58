// Data sub-commands: `synth` (the synthetic benchmark), `label-hograspnet` (HOGraspNet to the
// same shards), `show` (pictures of dataset samples), `objects` (a split's objects, and those a
// model trained on).
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>

#include "cli/commands.hpp"
#include "cli/common.hpp"
#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/launch.hpp"
#include "data/hand_noise.hpp"
#include "data/hograspnet_label.hpp"
#include "data/objects.hpp"
#include "data/preview.hpp"
#include "data/shard.hpp"
#include "data/synth.hpp"
#include "hand/mano.hpp"
#include "labels/gripper.hpp"
#include "render/raster.hpp"

namespace hgf::cli {

namespace {

// --rank R --world W of a parallel dataset run (data/rank_parts.hpp), each needing the other.
// Returns --world, whose count says whether they were given.
CLI::Option* add_rank_options(CLI::App* sub, int& rank, int& world, const std::string& unit) {
  auto* r = sub->add_option("--rank", rank,
                            "this process's rank in a parallel run (with --world; default: "
                            "torchrun's RANK or an srun step's SLURM_PROCID, else 0)")
                ->check(CLI::Range(0, kMaxWorld - 1));
  auto* w = sub->add_option("--world", world,
                            "number of ranks of a parallel run, each writing every world-th " +
                                unit + "; the last to finish writes the manifest")
                ->check(CLI::Range(1, kMaxWorld));
  r->needs(w);
  w->needs(r);
  return w;
}

// Without --rank/--world: the launcher's (core/launch.hpp), else a single process.
void rank_from_env(const CLI::Option* world_option, int& rank, int& world) {
  if (world_option->count() > 0) return;
  const auto l = launch_from_env({}, /*rendezvous=*/false);  // the folder is the meeting point
  rank = l.rank;
  world = l.world;
}

// Whether DIR/manifest.json says the set is complete (a merging rank's manifest is not, until
// its last shard is listed).
bool manifest_complete(const std::string& dir) {
  std::ifstream in(std::filesystem::path(dir) / "manifest.json");
  if (!in) return false;
  const auto j = nlohmann::json::parse(in, nullptr, /*allow_exceptions=*/false);
  return j.is_object() && j.value("complete", false) == true;
}

}  // namespace

void add_data_commands(CLI::App& app, Commands& cmds) {
  {
    auto* sub =
        app.add_subcommand("synth", "generate the synthetic hand-object benchmark (HDF5 shards)");
    struct Args {
      std::string out = "build/synth";
      data::SynthOptions opts;
      data::SynthRunOptions run;
    };
    auto a = std::make_shared<Args>();
    sub->add_option("--out", a->out,
                    "output folder (shards, manifest.json, summary.md, synth_log.jsonl)");
    sub->add_option("--samples", a->run.samples, "number of samples")
        ->check(CLI::Range(int64_t{1}, int64_t{100000000}));
    sub->add_option("--seed", a->run.seed,
                    "random seed (same seed, same options: identical shards)");
    sub->add_option("--shard-size", a->run.shard_size, "samples per shard")
        ->check(CLI::Range(1, 100000));
    sub->add_option("--threads", a->run.threads, "worker threads (0: all cores)")
        ->check(CLI::Range(0, 256));
    sub->add_option("--crop-size", a->opts.crop_size, "RGB-D crop side in pixels")
        ->check(CLI::Range(16, 1024));
    sub->add_option("--min-grasps", a->opts.min_grasps, "redraw samples with fewer accepted grasps")
        ->check(CLI::Range(1, 10000));
    sub->add_option("--max-grasps", a->opts.max_grasps, "store at most this many grasps per sample")
        ->check(CLI::Range(1, 100000));
    sub->add_option("--contact-threshold", a->opts.contact_threshold, "contact distance (m)")
        ->check(CLI::Range(1e-4, 0.05));
    sub->add_option("--instances", a->opts.instances_per_family, "object instances per family")
        ->check(CLI::Range(4, 1000));
    auto gp = std::make_shared<std::string>();
    sub->add_option("--gripper", *gp, "gripper JSON (default: Robotiq 2F-85-like)");
    sub->add_flag("--drop-hand-collisions", a->opts.drop_hand_collisions,
                  "drop labels whose open gripper collides with the demonstrating hand (counted "
                  "in summary.md either way)");
    sub->add_option("--hand-collision-points", a->opts.hand_collision_points,
                    "a label collides with the hand when more than this many hand vertices lie "
                    "inside its open gripper (default 0; summary.md gives the distribution)")
        ->check(CLI::Range(0, 3 * 778));
    auto noise = std::make_shared<std::string>("none");
    sub->add_option("--hand-noise", *noise,
                    "the hand the networks read: none (the true hand), wilor (a WiLoR-like "
                    "estimate, docs/dataset.md), 2x or 4x (larger errors, stress levels); default "
                    "none")
        ->check(CLI::IsMember(data::hand_noise_levels()));
    auto* world = add_rank_options(sub, a->run.rank, a->run.world, "shard");
    cmds.add(sub, [a, gp, noise, world] {
      if (!gp->empty()) a->opts.gripper = labels::load_gripper(*gp);
      a->opts.hand_noise = data::hand_noise(*noise);
      rank_from_env(world, a->run.rank, a->run.world);
      data::run_synth(a->out, a->opts, a->run);
      if (a->run.world > 1) {
        const bool complete = manifest_complete(a->out);
        std::cout << "rank " << a->run.rank << " of " << a->run.world << ": wrote its shards to "
                  << a->out
                  << (complete ? "; every rank is done: manifest.json and summary.md written\n"
                               : "; manifest.json follows when the last rank finishes\n");
        return 0;
      }
      std::cout << "wrote " << a->run.samples << " samples to " << a->out << " (see summary.md)\n";
      return 0;
    });
  }
  {
    auto* sub = app.add_subcommand(
        "label-hograspnet",
        "PJ-label HOGraspNet frames and write dataset shards (same format as synth)");
    struct Args {
      std::string root, mano, regions, out = "build/hograspnet", images = "auto";
      data::HOGraspNetLabelOptions opts;
    };
    auto a = std::make_shared<Args>();
    sub->add_option("--root", a->root,
                    "HOGraspNet data/ folder (labeling_data, source_data and/or source_augmented, "
                    "obj_scanned_models)")
        ->required();
    sub->add_option("--mano", a->mano, "MANO_RIGHT.npz (tools/mano_pkl_to_npz.py), or 'procedural'")
        ->required();
    sub->add_option("--regions", a->regions, "CPF region file (778 integers) for the MANO model");
    sub->add_option("--out", a->out, "output folder");
    sub->add_option("--setup", a->opts.split_setup, "official split setup s0..s4")
        ->check(CLI::Range(0, 4));
    sub->add_option("--images", a->images,
                    "auto (source_augmented crops where present, else full frames, as the "
                    "official loader), full, crop (rgb_crop) or aug (rgb_aug)")
        ->check(CLI::IsMember({"auto", "full", "crop", "aug"}));
    sub->add_option("--contact-threshold", a->opts.contact_threshold,
                    "contact value above which a vertex is in contact")
        ->check(CLI::Range(0.0, 1.0));
    sub->add_option("--length-unit", a->opts.length_unit_m,
                    "metres per unit of extrinsic / object_mat translations")
        ->check(CLI::Range(1e-6, 1.0));
    sub->add_option("--mesh-unit", a->opts.mesh_unit_m,
                    "metres per unit of the scanned object OBJ files")
        ->check(CLI::Range(1e-6, 1.0));
    sub->add_option("--depth-unit", a->opts.depth_unit_m,
                    "metres per count of the 16-bit depth PNGs")
        ->check(CLI::Range(1e-6, 1.0));
    sub->add_option("--crop-size", a->opts.crop_size, "crop side in pixels")
        ->check(CLI::Range(16, 1024));
    sub->add_option("--min-grasps", a->opts.min_grasps, "skip frames with fewer accepted grasps")
        ->check(CLI::Range(0, 10000));
    sub->add_option("--max-grasps", a->opts.max_grasps, "store at most this many grasps per frame")
        ->check(CLI::Range(1, 100000));
    auto noise = std::make_shared<std::string>("none");
    sub->add_option("--hand-noise", *noise,
                    "the hand the networks read: none (the annotation), wilor, 2x or 4x "
                    "(docs/dataset.md); default none")
        ->check(CLI::IsMember(data::hand_noise_levels()));
    sub->add_option("--noise-seed", a->opts.noise_seed, "seed of the hand noise");
    sub->add_option("--shard-size", a->opts.shard_size,
                    "frames per block: block b of the sorted frames is shard b (fewer samples "
                    "where frames are skipped)")
        ->check(CLI::Range(1, 100000));
    auto* world =
        add_rank_options(sub, a->opts.rank, a->opts.world, "block of --shard-size frames");
    cmds.add(sub, [a, noise, world] {
      rank_from_env(world, a->opts.rank, a->opts.world);
      a->opts.hand_noise = data::hand_noise(*noise);
      const auto model =
          hand::make_hand_model(a->mano, a->regions, hand::FingertipConvention::HOGraspNet);
      a->opts.images = data::parse_image_source(a->images);
      const auto rep = data::label_hograspnet(a->root, *model, a->out, a->opts);
      if (a->opts.world > 1)
        std::cout << "rank " << a->opts.rank << " of " << a->opts.world << ": "
                  << (rep.manifest_written
                          ? "every rank is done, manifest.json written; all ranks together "
                          : "manifest.json follows when the last rank finishes; this rank ");
      std::cout << "labelled " << rep.frames << " frames: wrote " << rep.written << " to " << a->out
                << " (" << rep.shards.size() << " shards; train " << rep.train << ", val "
                << rep.val << ", test " << rep.test << "; " << rep.full_images
                << " from full frames, " << rep.cropped_images << " from 640x480 crops); skipped "
                << rep.skipped_left << " left-hand and " << rep.skipped_few_grasps
                << " with too few grasps\n";
      const bool no_val = rep.val == 0 && a->opts.split_setup != 0;  // s0 defines no val
      if (rep.manifest_written && rep.written > 0 && (no_val || rep.test == 0))
        std::cerr << "warning: split s" << a->opts.split_setup << " left "
                  << (rep.test == 0 ? "test" : "val")
                  << " empty on this tree (a partial download?); see docs/dataset.md\n";
      return 0;
    });
  }
  {
    auto* sub =
        app.add_subcommand("show", "draw dataset samples (RGB + grasps | depth | mask) into a PNG");
    struct Args {
      std::string data, split = "all", out = "samples.png";
      std::vector<int64_t> index{0};
    };
    auto a = std::make_shared<Args>();
    sub->add_option("--data", a->data, "dataset folder")->required();
    sub->add_option("--split", a->split, "train, val, test or all")
        ->check(CLI::IsMember({"train", "val", "test", "all"}));
    sub->add_option("--index", a->index, "sample indices within the split")->expected(1, 64);
    sub->add_option("--out", a->out, "output PNG");
    cmds.add(sub, [a] {
      const data::Dataset ds(a->data, a->split);
      std::vector<data::Sample> samples;
      for (int64_t i : a->index) samples.push_back(ds.get(i));
      const auto img = data::preview_samples(samples, ds.crop_size(), labels::default_gripper());
      render::write_png(a->out, img);
      std::cout << "wrote " << a->out << " (" << samples.size() << " samples)\n";
      return 0;
    });
  }
  {
    auto* sub = app.add_subcommand(
        "objects",
        "a split's distinct objects: how many of them a model trained on (--model), or the "
        "record train's export writes (--out MODEL/training_objects.json, for an older model)");
    struct Args {
      std::string data, split = "train", out, model;
    };
    auto a = std::make_shared<Args>();
    sub->add_option("--data", a->data, "dataset folder")->required();
    sub->add_option("--split", a->split, "train, val, test or all")
        ->check(CLI::IsMember({"train", "val", "test", "all"}));
    sub->add_option("--out", a->out, "write the objects as a training_objects.json");
    sub->add_option("--model", a->model,
                    "model folder: count the split's objects in its training_objects.json");
    cmds.add(sub, [a] {
      if (!a->out.empty()) fs::check_output_target(a->out);
      const data::Dataset ds(a->data, a->split);
      const auto objects = data::distinct_objects(ds);
      std::map<int, int> per_family;
      for (const auto& o : objects) ++per_family[o.family];
      std::cout << objects.size() << " objects in " << ds.size() << " samples of split '"
                << a->split << "' (per family:";
      for (const auto& [f, n] : per_family) std::cout << " " << f << ": " << n;
      std::cout << ")\n";
      if (!a->model.empty()) {
        const auto path = (std::filesystem::path(a->model) / data::kTrainingObjectsFile).string();
        const auto t = data::read_training_objects(path);
        std::vector<int64_t> all(static_cast<size_t>(ds.size()));
        for (int64_t i = 0; i < ds.size(); ++i) all[static_cast<size_t>(i)] = i;
        const auto seen = data::object_overlap(ds, all, t.objects);
        std::cout << "in " << path << " (trained on " << t.dataset << ", split " << t.split
                  << "): " << seen.describe() << "\n";
        for (const auto& o : seen.seen)
          std::cout << "  family " << o.family << ", shape [" << o.shape[0] << ", " << o.shape[1]
                    << ", " << o.shape[2] << ", " << o.shape[3] << "]\n";
      }
      if (!a->out.empty()) {
        data::write_training_objects(a->out, {a->data, a->split, objects});
        std::cout << "wrote " << a->out << "\n";
      }
      return 0;
    });
  }
}

}  // namespace hgf::cli
