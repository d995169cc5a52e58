// train/: end-to-end training of perception + denoiser (paper Eq. L = λ_cls L_cls + λ_cont L_cont
// + λ_gen L_gen), with a prefetching loader, AdamW + warm-up/cosine LR, clipping, optional EMA,
// atomic checkpoints with exact resume, JSONL logs, and the exported model folder.
#pragma once

#include <torch/torch.h>
#include <nlohmann/json.hpp>

#include <string>
#include <vector>

#include "core/launch.hpp"
#include "core/rng.hpp"
#include "data/shard.hpp"
#include "model/grasp_model.hpp"
#include "train/features.hpp"
#include "train/precision.hpp"

namespace hgf::train {

struct TrainConfig {
  model::ModelConfig model;
  int64_t steps = 2000;
  int64_t batch = 32;           // hands per step
  int64_t grasps_per_item = 4;  // k ground-truth grasps drawn per hand and step
  double lr = 3e-4, weight_decay = 1e-4, clip = 1.0;
  int64_t warmup = 100;  // linear warm-up steps, then cosine to lr_min
  double lr_min = 1e-5;
  double lambda_cls = 0.1, lambda_cont = 0.1, lambda_gen = 1.0;
  double contact_pos_weight = 5.0;  // w1 of the weighted BCE
  double cond_drop = 0.2;           // classifier-free guidance: P(condition -> null)
  // Modality dropout (Neverova et al. 2015, ModDrop): with this probability a training hand's
  // encoding h is left out of the fusion, so y, the taxonomy head, the contact decoder and the
  // denoiser must work from the image alone for it. The hand dominates otherwise (its pose
  // names the grasp type, docs/evaluation.md, "What the noise levels measure") and the image
  // branch learns little. Variants with an image only; 0: off (the paper, the committed runs).
  double hand_drop = 0.0;
  // Label balance: a training hand is drawn with probability proportional to n_c^-class_balance,
  // n_c the number of training hands of its grasp type in the block of samples its part of the
  // step draws from (world x accumulate parts, see class_balance_cdf), so 0 draws hands uniformly
  // (the paper, every run before) and 1 draws each grasp type equally often within each block
  // (over the run too where every block holds every type, as in synth's interleaved types).
  // synth's types are even (within about 10 % of each other in its training split), so it
  // matters for data whose types are not; validation batches always draw uniformly.
  double class_balance = 0.0;
  // Background augmentation (paper, "with ground-truth HOI masks"): with this probability a
  // training crop's background pixels (mask 0) are replaced by a random gradient with noise;
  // hand and object pixels are kept. 0: off (the committed runs); validation never augments.
  double background_augment = 0.0;
  // Photometric augmentation: with this probability a whole training crop (hand, object and
  // background) goes through a random global colour map, PhotometricJitter below. A small CNN
  // trained from scratch on a few dozen objects recognises its training objects far better than
  // unseen ones (docs/results/image-probe, "The image alone": 52.5 % against 31 %); taking the
  // exact colours away leaves it shapes to learn. 0: off (every run before it); validation never
  // augments; variants without an image have nothing to augment.
  double photometric_augment = 0.0;
  double ema = 0.0;  // EMA decay of the weights (0: off); exported if on
  int64_t log_every = 10, val_every = 200, ckpt_every = 200, val_batches = 4;
  int64_t stop_after = 0;  // > 0: checkpoint and return after this many steps (time-sliced runs)
  uint64_t seed = 0;
  int loader_threads = 2, prefetch = 4;
  // Micro-batches per rank and step: the step's `batch` hands are split into world × accumulate
  // equal parts, each part's gradient computed on its own and averaged (docs/training.md,
  // "Training on GPUs and clusters"). Runs with the same batch and the same number of parts
  // train the same weights (to float rounding) whatever the split between ranks and
  // accumulation; 1 part is the single-process run of before.
  int64_t accumulate = 1;
  nlohmann::json to_json() const;
  // Limits of a config (docs/robustness.md, "Limits"): far above the paper's runs (batch 256),
  // far below what exhausts a machine.
  static constexpr int64_t kMaxSteps = 1'000'000'000, kMaxBatch = 65536, kMaxGraspsPerItem = 4096,
                           kMaxRows = int64_t{1} << 20;
  static constexpr int kMaxPrefetch = 1024;
  static constexpr double kMaxWeight = 1e6;  // lr, loss weights, weight decay, clip
  static TrainConfig from_json(const nlohmann::json& j, const std::string& where);
  // The bounds above and the ranges of every field; from_json and train() call it, so a config
  // built in code (ablate, tests) is held to the same limits as a file.
  void validate(const std::string& where) const;
  static TrainConfig load(const std::string& path);
};

// One step's inputs, built from dataset samples (see make_batch).
struct Batch {
  torch::Tensor hand;     // [B, 55] θ, β
  torch::Tensor image;    // [B, 3, S, S] ImageNet-normalised (undefined for hand-only)
  torch::Tensor tokens;   // [B, P, C] cached backbone tokens, or undefined
  torch::Tensor contact;  // [B, 778] in [0, 1]
  torch::Tensor cls;      // [B] int64, GRASP id - 1
  torch::Tensor p1;       // [B*k, 3] grasp translations, wrist frame, metres
  torch::Tensor R1;       // [B*k, 3, 3]
  torch::Tensor item;     // [B*k] int64: which hand each grasp belongs to
};
// The probabilities per crop of the two image augmentations (TrainConfig's fields of the same
// names); each draws from its own random stream, so the grasps drawn do not change with them,
// nor one augmentation's draws with the other's. Background first, then photometric.
struct Augment {
  double background = 0.0;   // augment_background
  double photometric = 0.0;  // PhotometricJitter
};
// With `features`, cached tokens replace the image (and nothing is augmented).
Batch make_batch(const data::Dataset& ds, const std::vector<int64_t>& indices, uint64_t seed,
                 int64_t k, bool with_image, const FeatureStore* features = nullptr,
                 Augment augment = {});

// The v-th of cfg.val_batches fixed validation batches of a run: cfg.batch samples of `val_ds`
// drawn uniformly (class_balance acts on training draws only) and their grasps, from cfg.seed
// alone, so the same at every world size and in every run of that seed. Never augmented:
// background_augment and photometric_augment act on training batches only. With `features`,
// cached tokens replace the image, as in make_batch.
Batch validation_batch(const data::Dataset& val_ds, const TrainConfig& cfg, int64_t v,
                       bool with_image, const FeatureStore* features = nullptr);

// Replaces the background pixels (mask == 0) of an S×S RGB crop by a random two-colour
// gradient with per-pixel noise drawn from `rng`; hand (1) and object (2) pixels are untouched.
void augment_background(std::vector<uint8_t>& rgb, const std::vector<uint8_t>& mask, int S,
                        Rng& rng);

// A global colour map of an RGB crop, x' = clamp(b (m + c (s-map(g ⊙ x) - m))) per pixel x in
// 0..255: per-channel gains g, then saturation s about the pixel's luma (BT.601 weights w:
// s-map(x) = w·x + s (x - w·x)), then contrast c about the crop's mean luma m (taken after the
// gains; the saturation keeps each pixel's luma), then brightness b; rounded and clamped to
// 0..255. It is affine in x with no spatial part, so shapes and edges survive and exact colours
// do not. `draw` takes b, c in [0.6, 1.4], s in [0.5, 1.5], g in [0.85, 1.15]: close to
// torchvision's ColorJitter(0.4, 0.4, 0.4), with a mild hue-like shift through the gains.
struct PhotometricJitter {
  double brightness = 1.0, contrast = 1.0, saturation = 1.0;
  double gain[3] = {1.0, 1.0, 1.0};
  static PhotometricJitter draw(Rng& rng);
  // rgb: S×S×3, row-major, channels interleaved.
  void apply(std::vector<uint8_t>& rgb, int S) const;
};

// Cumulative sampling weights of hands whose grasp types are `class_ids` at balance `alpha`
// (TrainConfig::class_balance): hand i weighs n_{c_i}^-alpha, n_c the number of hands of type c;
// entry i is the sum of the weights of hands 0..i.
std::vector<double> class_balance_cdf(const std::vector<int>& class_ids, double alpha);
// The hand one draw of `rng` picks from a cumulative weight vector: the first i with
// u * cdf.back() < cdf[i], u uniform in [0, 1) (inverse-CDF sampling).
int64_t draw_weighted(const std::vector<double>& cdf, Rng& rng);

struct LossParts {
  torch::Tensor total, cls, contact, gen;
};
// Losses of one batch; `gen` seeds the prior / noise / t / condition drop draws. With BF16 the
// networks' forward passes run under autocast (train/precision.hpp); the probability path and
// the losses are float32 either way.
LossParts compute_loss(model::GraspModel& m, const Batch& b, const TrainConfig& cfg,
                       at::Generator gen, Precision precision = Precision::FP32);
// The batch's network inputs on `dev` (pinned, non-blocking); p1 and R1, the probability path's
// inputs, stay on the CPU (compute_loss draws the path there). On the CPU, the batch unchanged.
Batch to_device(Batch b, const torch::Device& dev);

// Where train() runs: one process (the default), or one rank of a data-parallel job launched
// by torchrun or Slurm (launch_from_env). Each rank trains on its parts of every step's batch,
// reading its own contiguous block of the training samples (so, apart from the shards at the
// blocks' edges, its own shards); gradients are averaged over ranks in buckets; rank 0 alone
// writes logs, checkpoints and the exported model, and every rank resumes from the same
// checkpoint (the run folder must be on a file system all ranks see).
struct DataParallelOptions {
  Launch launch;
  // Where the model and the batches live: "cpu" or "cuda:N" (core/device.hpp resolves
  // --device). On CUDA the loaders still build batches on the CPU; they cross to the device at
  // the loader boundary (pinned, non-blocking), and the random streams of the probability path
  // are drawn on the CPU as before, so a step's noise does not depend on the device.
  std::string device = "cpu";
  double timeout_s = 300;  // rendezvous and every collective
  // Gradient all-reduce bucket (train --bucket-mb). DDP's 25 MiB would hold the default model's
  // 8.8 MB of gradients in one bucket, which cannot start before the backward pass ends; 4 MiB
  // makes three, two of which start while it runs.
  int64_t bucket_bytes = int64_t{4} << 20;
  // When the gradient buckets are reduced: during the step's last backward pass, as each
  // bucket fills (GradientReducer, DDP's overlap; the default), or after it
  // (Communicator::average_gradients). With 2 ranks both give the same weights to the last bit;
  // with more, the reductions' summation order may differ (equal to rounding).
  bool overlap_allreduce = true;
  // What reduces the gradients (train --dist-backend): "gloo", "nccl" (CUDA devices, builds with
  // NCCL), or "auto" (the default: nccl on CUDA when the build has it, else gloo).
  std::string backend = "auto";
  // The forward passes' arithmetic: "fp32" (the default, bit-identical to before) or "bf16"
  // (autocast, train/precision.hpp: matrix products and convolutions in bfloat16, weights,
  // gradients, optimiser state and losses in float32).
  std::string precision = "fp32";
};

// Trains into `out_dir` (resuming from its latest checkpoint if any): train_log.jsonl, summary.md,
// ckpt-<step>/, latest, and the exported model/ (config.json + model.safetensors).
void train(const TrainConfig& cfg, const std::string& data_dir, const std::string& out_dir,
           bool quiet = false, const DataParallelOptions& parallel = {});

// Translation statistics of the training split (mean [3], scalar std), for the normaliser.
std::pair<torch::Tensor, torch::Tensor> translation_stats(const data::Dataset& ds,
                                                          int64_t max_samples = 2000);

// The learning-rate schedule: linear warm-up to lr, then cosine decay to lr_min at `steps`.
double learning_rate(const TrainConfig& cfg, int64_t step);

}  // namespace hgf::train
