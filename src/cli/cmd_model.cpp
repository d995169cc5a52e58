// Model sub-commands: `train` (perception + denoiser, flow or diffusion) and `features` (cache a
// frozen DINOv2's patch tokens next to a dataset).
#include <cmath>
#include <iostream>

#include "cli/commands.hpp"
#include "cli/common.hpp"
#include "core/device.hpp"
#include "core/error.hpp"
#include "core/launch.hpp"
#include "train/trainer.hpp"

namespace hgf::cli {

void add_model_commands(CLI::App& app, Commands& cmds) {
  {
    auto* sub = app.add_subcommand("features",
                                   "cache frozen DINOv2 patch tokens per sample (DATA/features/)");
    struct Args {
      std::string data;
      model::BackboneOptions backbone;
      int batch = 16;
      std::string device = "cpu";
    };
    auto a = std::make_shared<Args>();
    a->backbone.kind = "dinov2";
    a->backbone.image_size = 224;
    sub->add_option("--data", a->data, "dataset folder")->required();
    sub->add_option("--dinov2", a->backbone.path,
                    "Hugging Face DINOv2 folder (config.json + model.safetensors)")
        ->required();
    sub->add_option("--image-size", a->backbone.image_size,
                    "crop side fed to DINOv2 (multiple of 14)")
        ->check(CLI::Range(14, 1022));
    sub->add_option("--batch", a->batch, "images per forward pass")->check(CLI::Range(1, 4096));
    add_device_option(sub, a->device);
    cmds.add(sub, [a] {
      const auto n = train::compute_features(a->data, a->backbone, a->batch, false,
                                             command_device(a->device, "features"));
      std::cout << "cached features of " << n << " samples in " << a->data << "/features (key "
                << train::feature_key(a->backbone) << ")\n";
      return 0;
    });
  }
  auto* sub = app.add_subcommand(
      "train", "train perception + denoiser on a dataset folder; exports RUN/model/");
  struct Args {
    std::string config, data, out = "build/run";
    int64_t steps = 0, accumulate = 0;
    std::string method, variant;
    double dist_timeout = 300, bucket_mb = 0;
    std::string device = "cpu", allreduce = "overlap", precision = "fp32", backend = "auto";
  };
  auto a = std::make_shared<Args>();
  sub->add_option("--config", a->config,
                  "training config JSON (docs/training.md); defaults otherwise");
  sub->add_option("--data", a->data, "dataset folder (synth or label-hograspnet output)")
      ->required();
  sub->add_option("--out", a->out, "run folder: checkpoints, logs, summary, exported model/");
  sub->add_option("--steps", a->steps, "override the number of steps")
      ->check(CLI::Range(int64_t{1}, int64_t{100000000}));
  sub->add_option("--method", a->method, "override: flow (HOGraspFlow) or diffusion (HOGraspDiff)")
      ->check(CLI::IsMember({"flow", "diffusion"}));
  sub->add_option("--variant", a->variant,
                  "override: hand-only, image, image+codebook, contact-oracle")
      ->check(CLI::IsMember({"hand-only", "image", "image+codebook", "contact-oracle"}));
  sub->add_option("--accumulate", a->accumulate,
                  "override: micro-batches per rank and step (the batch is split into world size "
                  "x accumulate equal parts)")
      ->check(CLI::Range(int64_t{1}, train::TrainConfig::kMaxBatch));
  sub->add_option("--dist-timeout", a->dist_timeout,
                  "seconds a data-parallel rank waits for the others (rendezvous and each "
                  "all-reduce) before failing; ranks come from torchrun's or Slurm's environment")
      ->check(CLI::Range(1.0, 86400.0));
  sub->add_option("--device", a->device,
                  "cpu (default), cuda (the rank's own GPU: cuda:LOCAL_RANK), cuda:N, or auto "
                  "(CUDA when this LibTorch has it and a GPU is visible, else cpu)");
  sub->add_option("--allreduce", a->allreduce,
                  "when a data-parallel run averages its gradient buckets: overlap (default: "
                  "during the backward pass, as each bucket fills) or after (once it ends); the "
                  "same weights either way (to the bit with 2 ranks, to rounding with more)")
      ->check(CLI::IsMember({"overlap", "after"}));
  sub->add_option("--bucket-mb", a->bucket_mb,
                  "size limit of a gradient all-reduce bucket in MB of 2^20 bytes, as DDP's "
                  "bucket_cap_mb (default " +
                      format_number(static_cast<double>(train::DataParallelOptions{}.bucket_bytes) /
                                    (1 << 20)) +
                      "; smaller buckets start earlier in the backward pass)")
      ->check(CLI::Range(0.01, 1024.0));
  sub->add_option("--dist-backend", a->backend,
                  "what reduces a data-parallel run's gradients: gloo, nccl (CUDA devices, builds "
                  "with NCCL) or auto (default: nccl on CUDA when built with it, else gloo)")
      ->check(CLI::IsMember({"auto", "gloo", "nccl"}));
  sub->add_option("--precision", a->precision,
                  "fp32 (default) or bf16: the forward passes under autocast (products in "
                  "bfloat16; weights, gradients, optimiser and losses in float32)")
      ->check(CLI::IsMember({"fp32", "bf16"}));
  cmds.add(sub, [a] {
    train::TrainConfig cfg;
    if (!a->config.empty()) cfg = train::TrainConfig::load(a->config);
    if (a->steps > 0) cfg.steps = a->steps;
    if (a->accumulate > 0) {
      cfg.accumulate = a->accumulate;
      cfg.validate("--accumulate");
    }
    if (!a->method.empty()) cfg.model.method = model::parse_method(a->method);
    if (!a->variant.empty()) {
      cfg.model.perception.variant = model::parse_variant(a->variant);
      cfg.model = model::ModelConfig::from_json(cfg.model.to_json(),
                                                "--variant");  // re-derive dependent fields
    }
    train::DataParallelOptions parallel;
    parallel.launch = launch_from_env();
    parallel.timeout_s = a->dist_timeout;
    parallel.overlap_allreduce = a->allreduce == "overlap";
    if (a->bucket_mb > 0)
      parallel.bucket_bytes = static_cast<int64_t>(std::llround(a->bucket_mb * (1 << 20)));
    parallel.precision = a->precision;
    parallel.backend = a->backend;
    parallel.device = resolve_device(a->device, parallel.launch.local_rank, "train");
    train::train(cfg, a->data, a->out, false, parallel);
    if (parallel.launch.rank != 0) return 0;  // rank 0 reports for the job
    std::cout << "trained " << cfg.steps << " steps; model in " << a->out << "/model (see "
              << a->out << "/summary.md)\n";
    return 0;
  });
}

}  // namespace hgf::cli
