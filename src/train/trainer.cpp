#include "train/trainer.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <sstream>
#include <thread>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/json_io.hpp"
#include "core/limits.hpp"
#include "core/progress.hpp"
#include "core/rng.hpp"
#include "core/safetensors.hpp"
#include "data/objects.hpp"
#include "generative/paths.hpp"
#include "hand/layout.hpp"
#include "model/state_dict.hpp"
#include "render/plot.hpp"
#include "train/distributed.hpp"
#include "train/precision.hpp"

namespace hgf::train {

namespace sfs = std::filesystem;

nlohmann::json TrainConfig::to_json() const {
  return {{"model", model.to_json()},
          {"steps", steps},
          {"batch", batch},
          {"grasps_per_item", grasps_per_item},
          {"lr", lr},
          {"lr_min", lr_min},
          {"weight_decay", weight_decay},
          {"clip", clip},
          {"warmup", warmup},
          {"lambda_cls", lambda_cls},
          {"lambda_cont", lambda_cont},
          {"lambda_gen", lambda_gen},
          {"contact_pos_weight", contact_pos_weight},
          {"cond_drop", cond_drop},
          {"hand_drop", hand_drop},
          {"class_balance", class_balance},
          {"background_augment", background_augment},
          {"photometric_augment", photometric_augment},
          {"ema", ema},
          {"log_every", log_every},
          {"val_every", val_every},
          {"ckpt_every", ckpt_every},
          {"val_batches", val_batches},
          {"stop_after", stop_after},
          {"seed", seed},
          {"loader_threads", loader_threads},
          {"prefetch", prefetch},
          {"accumulate", accumulate}};
}

TrainConfig TrainConfig::from_json(const nlohmann::json& j, const std::string& where) {
  JsonFields f(j, where, "training config");
  TrainConfig c;
  if (f.has("model")) c.model = model::ModelConfig::from_json(f.raw("model"), where + ": model");
  f.get("steps", c.steps).get("batch", c.batch).get("grasps_per_item", c.grasps_per_item);
  f.get("lr", c.lr).get("lr_min", c.lr_min).get("weight_decay", c.weight_decay);
  f.get("clip", c.clip).get("warmup", c.warmup);
  f.get("lambda_cls", c.lambda_cls).get("lambda_cont", c.lambda_cont);
  f.get("lambda_gen", c.lambda_gen).get("contact_pos_weight", c.contact_pos_weight);
  f.get("cond_drop", c.cond_drop).get("hand_drop", c.hand_drop).get("ema", c.ema);
  f.get("background_augment", c.background_augment).get("class_balance", c.class_balance);
  f.get("photometric_augment", c.photometric_augment);
  f.get("log_every", c.log_every).get("val_every", c.val_every).get("ckpt_every", c.ckpt_every);
  f.get("val_batches", c.val_batches).get("stop_after", c.stop_after).get("seed", c.seed);
  f.get("loader_threads", c.loader_threads).get("prefetch", c.prefetch);
  f.get("accumulate", c.accumulate);
  f.finish();
  c.validate(where);
  return c;
}

TrainConfig TrainConfig::load(const std::string& path) {
  return from_json(read_json_file(path, "the training config"), path);
}

void TrainConfig::validate(const std::string& where) const {
  check(steps >= 1 && batch >= 1 && grasps_per_item >= 1, where,
        "steps, batch and grasps_per_item must be >= 1");
  // Bounded before anything is allocated: batch × grasps_per_item rows go through the DiT at
  // once, and a batch holds its crops (train() checks their bytes against the memory budget).
  check(steps <= kMaxSteps, where,
        "steps must be at most " + std::to_string(kMaxSteps) + ", got " + std::to_string(steps));
  check(batch <= kMaxBatch && grasps_per_item <= kMaxGraspsPerItem, where,
        "batch must be at most " + std::to_string(kMaxBatch) + " and grasps_per_item at most " +
            std::to_string(kMaxGraspsPerItem) + ", got " + std::to_string(batch) + " and " +
            std::to_string(grasps_per_item));
  check(batch * grasps_per_item <= kMaxRows, where,
        "batch x grasps_per_item = " + std::to_string(batch * grasps_per_item) +
            " grasp rows per step, above the limit of " + std::to_string(kMaxRows));
  for (const auto& [name, v] :
       {std::pair{"lr", lr}, std::pair{"lr_min", lr_min}, std::pair{"weight_decay", weight_decay},
        std::pair{"clip", clip}, std::pair{"lambda_cls", lambda_cls},
        std::pair{"lambda_cont", lambda_cont}, std::pair{"lambda_gen", lambda_gen},
        std::pair{"contact_pos_weight", contact_pos_weight}})
    check(std::isfinite(v) && v >= 0 && v <= kMaxWeight, where,
          std::string("field '") + name + "' must be in [0, " + format_number(kMaxWeight) +
              "], got " + format_number(v));
  check(lr > 0 && lr_min >= 0 && lr_min <= lr, where, "need lr > 0 and 0 <= lr_min <= lr");
  check(cond_drop >= 0 && cond_drop < 1, where, "field 'cond_drop' must be in [0, 1)");
  check(hand_drop >= 0 && hand_drop < 1, where, "field 'hand_drop' must be in [0, 1)");
  check(hand_drop == 0 || model.perception.uses_image(), where,
        "field 'hand_drop' needs a variant with an image (image, image+codebook, or the "
        "contact oracle with oracle_conditioning 'image'): hand-only has nothing left without "
        "the hand");
  check(class_balance >= 0 && class_balance <= 1, where,
        "field 'class_balance' must be in [0, 1], got " + format_number(class_balance));
  check(ema >= 0 && ema < 1, where, "field 'ema' must be in [0, 1)");
  check(background_augment >= 0 && background_augment <= 1, where,
        "field 'background_augment' must be in [0, 1]");
  check(photometric_augment >= 0 && photometric_augment <= 1, where,
        "field 'photometric_augment' must be in [0, 1], got " + format_number(photometric_augment));
  check(clip >= 0 && warmup >= 0, where, "clip and warmup must be non-negative");
  check(log_every >= 1 && val_every >= 1 && ckpt_every >= 1 && val_batches >= 0, where,
        "log_every, val_every, ckpt_every must be >= 1");
  check(loader_threads >= 1 && prefetch >= 1, where, "loader_threads and prefetch must be >= 1");
  check(accumulate >= 1 && accumulate <= kMaxBatch && batch % accumulate == 0, where,
        "field 'accumulate' must be in [1, " + std::to_string(kMaxBatch) + "] and divide batch (" +
            std::to_string(batch) + "), got " + std::to_string(accumulate));
  check(loader_threads <= limits::kMaxThreads && prefetch <= kMaxPrefetch, where,
        "loader_threads must be at most " + std::to_string(limits::kMaxThreads) +
            " and prefetch at most " + std::to_string(kMaxPrefetch));
}

double learning_rate(const TrainConfig& c, int64_t step) {
  if (step < c.warmup) return c.lr * static_cast<double>(step + 1) / static_cast<double>(c.warmup);
  const double span = std::max<int64_t>(1, c.steps - c.warmup);
  const double a = std::min(1.0, static_cast<double>(step - c.warmup) / span);
  return c.lr_min + 0.5 * (c.lr - c.lr_min) * (1 + std::cos(M_PI * a));
}

std::vector<double> class_balance_cdf(const std::vector<int>& class_ids, double alpha) {
  std::map<int, int64_t> count;
  for (int c : class_ids) ++count[c];
  std::vector<double> cdf(class_ids.size());
  double sum = 0;
  for (size_t i = 0; i < class_ids.size(); ++i)
    cdf[i] = sum += std::pow(static_cast<double>(count[class_ids[i]]), -alpha);
  return cdf;
}

int64_t draw_weighted(const std::vector<double>& cdf, Rng& rng) {
  check(!cdf.empty() && cdf.back() > 0, "draw_weighted", "needs at least one positive weight");
  const double u = rng.uniform() * cdf.back();
  const auto it = std::upper_bound(cdf.begin(), cdf.end(), u);
  // u < cdf.back() always, so `it` is in range; the min guards the last ulp of rounding.
  return std::min<int64_t>(it - cdf.begin(), static_cast<int64_t>(cdf.size()) - 1);
}

void augment_background(std::vector<uint8_t>& rgb, const std::vector<uint8_t>& mask, int S,
                        Rng& rng) {
  const auto px = static_cast<size_t>(S) * static_cast<size_t>(S);
  check(rgb.size() == 3 * px && mask.size() == px, "augment_background",
        "rgb and mask must be S x S (x3)");
  double a[3], b[3];
  for (auto& c : a) c = 255.0 * rng.uniform();
  for (auto& c : b) c = 255.0 * rng.uniform();
  const double angle = 2.0 * M_PI * rng.uniform(), noise = 40.0 * rng.uniform();
  const double dx = std::cos(angle), dy = std::sin(angle);
  for (int y = 0; y < S; ++y)
    for (int x = 0; x < S; ++x) {
      const auto p = static_cast<size_t>(y) * static_cast<size_t>(S) + static_cast<size_t>(x);
      if (mask[p] != 0) continue;
      // Position along the gradient direction, in [0, 1].
      const double u =
          std::clamp(0.5 + ((x + 0.5) / S - 0.5) * dx + ((y + 0.5) / S - 0.5) * dy, 0.0, 1.0);
      for (int c = 0; c < 3; ++c) {
        const double v = a[c] + (b[c] - a[c]) * u + noise * (rng.uniform() - 0.5);
        rgb[3 * p + static_cast<size_t>(c)] =
            static_cast<uint8_t>(std::clamp(std::lround(v), 0L, 255L));
      }
    }
}

PhotometricJitter PhotometricJitter::draw(Rng& rng) {
  PhotometricJitter j;
  j.brightness = rng.uniform(0.6, 1.4);
  j.contrast = rng.uniform(0.6, 1.4);
  j.saturation = rng.uniform(0.5, 1.5);
  for (auto& g : j.gain) g = rng.uniform(0.85, 1.15);
  return j;
}

void PhotometricJitter::apply(std::vector<uint8_t>& rgb, int S) const {
  const auto px = static_cast<size_t>(S) * static_cast<size_t>(S);
  check(S >= 1 && rgb.size() == 3 * px, "PhotometricJitter", "rgb must be S x S x 3");
  constexpr double w[3] = {0.299, 0.587, 0.114};  // BT.601 luma
  // Two passes: the contrast's centre is the mean luma of the whole crop after the gains.
  double mean = 0;
  for (size_t p = 0; p < px; ++p)
    for (size_t c = 0; c < 3; ++c) mean += w[c] * gain[c] * rgb[3 * p + c];
  mean /= static_cast<double>(px);
  for (size_t p = 0; p < px; ++p) {
    double x[3], luma = 0;
    for (size_t c = 0; c < 3; ++c) {
      x[c] = gain[c] * rgb[3 * p + c];
      luma += w[c] * x[c];
    }
    for (size_t c = 0; c < 3; ++c) {
      const double sat = luma + saturation * (x[c] - luma);
      const double v = brightness * (mean + contrast * (sat - mean));
      rgb[3 * p + c] = static_cast<uint8_t>(std::clamp(std::lround(v), 0L, 255L));
    }
  }
}

Batch make_batch(const data::Dataset& ds, const std::vector<int64_t>& idx, uint64_t seed, int64_t k,
                 bool with_image, const FeatureStore* features, Augment augment) {
  if (features) with_image = false;
  const auto B = static_cast<int64_t>(idx.size());
  const int S = ds.crop_size();
  Batch b;
  b.hand = torch::empty({B, hand::kHandInputDim});
  b.contact = torch::empty({B, hand::kNumVerts});
  b.cls = torch::empty({B}, torch::kLong);
  b.p1 = torch::empty({B * k, 3});
  b.R1 = torch::empty({B * k, 3, 3});
  b.item = torch::empty({B * k}, torch::kLong);
  if (with_image) b.image = torch::empty({B, 3, S, S});
  std::vector<torch::Tensor> tokens;
  auto hand = b.hand.accessor<float, 2>();
  auto con = b.contact.accessor<float, 2>();
  auto p1 = b.p1.accessor<float, 2>();
  auto R1 = b.R1.accessor<float, 3>();
  Rng rng = Rng::of(seed, stream::kBatchGrasps, 0);
  // Their own streams: switching either on or off keeps the labels and the other's draws.
  Rng aug = Rng::of(seed, stream::kBatchBackground, 0);
  Rng photo = Rng::of(seed, stream::kBatchPhotometric, 0);
  for (int64_t i = 0; i < B; ++i) {
    const auto s = ds.get(idx[static_cast<size_t>(i)]);
    check(s.num_grasps() > 0, ds.dir(),
          "sample " + std::to_string(s.index) + " has no grasps to train on");
    // The networks read the estimated hand (data/hand_noise.hpp); labels stay the true hand's.
    for (int64_t c = 0; c < hand::kPoseDim; ++c)
      hand[i][c] = static_cast<float>(s.estimate.hand_pose[static_cast<size_t>(c)]);
    for (int64_t c = 0; c < hand::kShapeDim; ++c)
      hand[i][hand::kPoseDim + c] =
          static_cast<float>(s.estimate.hand_shape[static_cast<size_t>(c)]);
    for (int64_t v = 0; v < hand::kNumVerts; ++v) con[i][v] = s.contact[static_cast<size_t>(v)];
    b.cls[i] = s.class_id - 1;
    for (int64_t g = 0; g < k; ++g) {
      const auto& T = s.T_wrist_grasp[static_cast<size_t>(rng.integer(s.num_grasps()))];
      const int64_t r = i * k + g;
      for (int a = 0; a < 3; ++a) {
        p1[r][a] = static_cast<float>(T(a, 3));
        for (int c = 0; c < 3; ++c) R1[r][a][c] = static_cast<float>(T(a, c));
      }
      b.item[r] = i;
    }
    if (features) tokens.push_back(features->tokens(idx[static_cast<size_t>(i)]));
    if (with_image) {
      check(s.rgb.size() == static_cast<size_t>(3 * S * S), ds.dir(),
            "sample " + std::to_string(s.index) + ": the crop is not " + std::to_string(S) + "x" +
                std::to_string(S));
      // Without a hand-object mask (all zero: e.g. HOGraspNet frames without their masks) the
      // whole crop would count as background: such crops are never augmented.
      const bool has_mask =
          s.mask.size() == static_cast<size_t>(S) * static_cast<size_t>(S) &&
          std::any_of(s.mask.begin(), s.mask.end(), [](uint8_t v) { return v != 0; });
      const bool background =
          augment.background > 0 && has_mask && aug.uniform() < augment.background;
      const bool photometric = augment.photometric > 0 && photo.uniform() < augment.photometric;
      if (background || photometric) {
        auto rgb = s.rgb;
        if (background) augment_background(rgb, s.mask, static_cast<int>(S), aug);
        if (photometric) PhotometricJitter::draw(photo).apply(rgb, static_cast<int>(S));
        model::normalize_rgb_into(rgb.data(), static_cast<int>(S), b.image[i]);
      } else {
        model::normalize_rgb_into(s.rgb.data(), static_cast<int>(S), b.image[i]);
      }
    }
  }
  if (features) b.tokens = torch::stack(tokens);
  return b;
}

Batch validation_batch(const data::Dataset& val_ds, const TrainConfig& cfg, int64_t v,
                       bool with_image, const FeatureStore* features) {
  check(val_ds.size() > 0, val_ds.dir(), "the val split is empty");
  Rng rng = Rng::of(cfg.seed, stream::kValIndices, static_cast<uint64_t>(v));
  std::vector<int64_t> idx(static_cast<size_t>(cfg.batch));
  for (auto& i : idx) i = rng.integer(val_ds.size());
  // No Augment: a validation loss that moved with the augmentation could not compare runs.
  return make_batch(val_ds, idx, Rng::derive(cfg.seed, stream::kValBatch, static_cast<uint64_t>(v)),
                    cfg.grasps_per_item, with_image, features);
}

LossParts compute_loss(model::GraspModel& m, const Batch& b, const TrainConfig& cfg,
                       at::Generator gen, Precision precision) {
  const auto& mc = m->config();
  // The networks run where the batch's hand is (to_device); the probability path (prior, times,
  // noise, interpolation) stays on the CPU with `gen`, a CPU generator, and its results cross
  // over: a step draws the same numbers on every device, and on the CPU nothing moves.
  const auto dev = b.hand.device();
  const auto on = [&](const torch::Tensor& t) { return dev.is_cpu() ? t : t.to(dev); };
  // Only the networks run under autocast (bf16): the probability path's Lie-group maths and
  // the losses stay float32, and the networks' outputs are taken back to float32 for them.
  const auto f32 = [&](const torch::Tensor& t) {
    return t.defined() && t.scalar_type() != torch::kFloat ? t.to(torch::kFloat) : t;
  };
  const auto dit = [&](const r3so3::Pose& x, const torch::Tensor& t, const torch::Tensor& y,
                       const torch::Tensor& gamma, const torch::Tensor& drop) {
    r3so3::Tangent out;
    {
      const AutocastScope amp(precision, dev.is_cuda());
      out = m->dit->forward(on(x.p), on(x.R), on(t), y, gamma, drop);
    }
    return r3so3::Tangent{f32(out.v), f32(out.w)};
  };
  // Drawn only when on and training (the validation loss keeps every hand), so a run without it
  // draws the same numbers as before the option.
  const auto hand_keep = cfg.hand_drop > 0 && m->is_training()
                             ? on(torch::rand({b.hand.size(0)}, gen) >= cfg.hand_drop)
                             : torch::Tensor();
  auto perc = [&] {
    const AutocastScope amp(precision, dev.is_cuda());
    return m->perception->forward(b.hand, b.image, b.contact, b.tokens, hand_keep);
  }();
  perc.class_logits = f32(perc.class_logits), perc.contact_logits = f32(perc.contact_logits);
  perc.y = f32(perc.y), perc.gamma = f32(perc.gamma);
  LossParts L;
  L.cls = torch::nn::functional::cross_entropy(perc.class_logits, b.cls);
  L.contact = torch::nn::functional::binary_cross_entropy_with_logits(
      perc.contact_logits, b.contact,
      torch::nn::functional::BinaryCrossEntropyWithLogitsFuncOptions().pos_weight(
          torch::full({1}, cfg.contact_pos_weight, b.contact.options())));
  const auto y = perc.y.index_select(0, b.item);
  const auto gamma = perc.gamma.defined() ? perc.gamma.index_select(0, b.item) : torch::Tensor();
  const int64_t N = b.p1.size(0);
  const auto drop = on(torch::rand({N}, gen) < cfg.cond_drop);
  const auto p1 = dev.is_cpu() ? m->normalize(b.p1) : m->normalize(b.p1.to(dev)).cpu();
  if (mc.method == model::Method::Flow) {
    const auto x0 = generative::sample_prior(N, mc.prior, p1.options(), gen);
    // Logit-normal times (Esser et al. 2024) weight the middle of the path, where the field is
    // hardest; uniform is the paper's choice.
    const auto t = mc.t_schedule == "logit-normal" ? torch::sigmoid(torch::randn({N}, gen))
                                                   : torch::rand({N}, gen);
    const auto s = generative::flow_path(x0, {p1, b.R1}, t, mc.flow.coupling);
    const auto out = dit(s.x_t, t, y, gamma, drop);
    L.gen = torch::mse_loss(out.v, on(s.velocity.v)) + torch::mse_loss(out.w, on(s.velocity.w));
  } else {
    const auto t = generative::score_times(N, mc.score, gen);
    const auto s = generative::score_perturb({p1, b.R1}, t, mc.score, gen);
    const auto out = dit(s.x_t, t, y, gamma, drop);
    L.gen = torch::mse_loss(out.v, on(s.target.v)) + torch::mse_loss(out.w, on(s.target.w));
  }
  L.total = cfg.lambda_cls * L.cls + cfg.lambda_cont * L.contact + cfg.lambda_gen * L.gen;
  return L;
}

Batch to_device(Batch b, const torch::Device& dev) {
  if (dev.is_cpu()) return b;
  // Pinned host memory lets the copy run asynchronously with the step's other work.
  for (auto* t : {&b.hand, &b.image, &b.tokens, &b.contact, &b.cls, &b.item})
    if (t->defined()) *t = t->pin_memory().to(dev, /*non_blocking=*/true);
  return b;  // p1, R1 stay: the probability path is drawn on the CPU (compute_loss)
}

std::pair<torch::Tensor, torch::Tensor> translation_stats(const data::Dataset& ds,
                                                          int64_t max_samples) {
  check(ds.size() > 0, ds.dir(), "the training split is empty");
  std::vector<double> xs;
  const int64_t n = std::min(ds.size(), max_samples);
  for (int64_t i = 0; i < n; ++i) {
    const auto s = ds.get(i * ds.size() / n);
    for (const auto& T : s.T_wrist_grasp)
      for (int a = 0; a < 3; ++a) xs.push_back(T(a, 3));
  }
  check(!xs.empty(), ds.dir(), "the training split has no grasps");
  const auto t = torch::tensor(xs, torch::kDouble).reshape({-1, 3});
  const auto mean = t.mean(0);
  const auto stdv = (t - mean).pow(2).mean().sqrt().clamp_min(1e-4).reshape({1});
  return {mean.to(torch::kFloat), stdv.to(torch::kFloat)};
}

namespace {

std::atomic<bool> g_interrupted{false};
extern "C" void on_sigint(int) {  // SIGINT and SIGTERM
  g_interrupted = true;
}

// How a step's batch is split (TrainConfig::accumulate): `parts` = world × accumulate equal
// parts of batch / parts hands; this rank trains on parts [first, first + local). Part p of step
// s draws from its own random streams, counter s·parts + p, and from its own contiguous block
// [p·n/parts, (p+1)·n/parts) of the n training samples. With one part that is exactly the
// single-process run (counter s, all samples), so its results stay bit-identical.
struct Split {
  int64_t parts = 1, first = 0, local = 1, per_part = 1;
  uint64_t counter(int64_t step, int64_t a) const {
    return static_cast<uint64_t>(step) * static_cast<uint64_t>(parts) +
           static_cast<uint64_t>(first + a);
  }
};

// Batches of this rank's parts of steps [from, to), built by background threads in any order,
// handed out in order.
class Loader {
 public:
  Loader(const data::Dataset& ds, const TrainConfig& cfg, const Split& split, bool with_image,
         int64_t from, const FeatureStore* features)
      : ds_(ds),
        cfg_(cfg),
        split_(split),
        with_image_(with_image),
        features_(features),
        next_(from * split.local) {
    // Per local part, the cumulative weights of its block (class_balance > 0 only, so runs
    // without it draw exactly the indices they drew before).
    if (cfg.class_balance > 0)
      for (int64_t a = 0; a < split.local; ++a) {
        const auto [lo, hi] = block(a);
        std::vector<int> ids;
        ids.reserve(static_cast<size_t>(hi - lo));
        for (int64_t i = lo; i < hi; ++i) ids.push_back(ds.class_id(i));
        cdf_.push_back(class_balance_cdf(ids, cfg.class_balance));
      }
    const int64_t end = cfg.steps * split.local;
    for (int w = 0; w < cfg.loader_threads; ++w)
      pool_.emplace_back([this, w, from, end] {
        for (int64_t j = from * split_.local + w; j < end; j += cfg_.loader_threads) {
          {
            std::unique_lock<std::mutex> lock(mu_);
            cv_.wait(lock, [&] { return stop_ || j < next_ + cfg_.prefetch; });
            if (stop_) return;
          }
          const int64_t step = j / split_.local, a = j % split_.local;
          Batch b;
          std::exception_ptr err;
          try {
            b = make_batch(ds_, indices(step, a),
                           Rng::derive(cfg_.seed, stream::kTrainBatch, split_.counter(step, a)),
                           cfg_.grasps_per_item, with_image_, features_,
                           Augment{cfg_.background_augment, cfg_.photometric_augment});
          } catch (...) {
            err = std::current_exception();
          }
          std::lock_guard<std::mutex> lock(mu_);
          ready_[j] = {std::move(b), err};
          cv_.notify_all();
        }
      });
  }
  ~Loader() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      stop_ = true;
    }
    cv_.notify_all();
    for (auto& t : pool_) t.join();
  }
  // The samples [lo, hi) local part `a` draws from.
  std::pair<int64_t, int64_t> block(int64_t a) const {
    const int64_t n = ds_.size(), p = split_.first + a;
    return {p * n / split_.parts, (p + 1) * n / split_.parts};
  }
  std::vector<int64_t> indices(int64_t step, int64_t a) const {
    Rng rng = Rng::of(cfg_.seed, stream::kTrainIndices, split_.counter(step, a));
    const auto [lo, hi] = block(a);
    std::vector<int64_t> idx(static_cast<size_t>(split_.per_part));
    for (auto& i : idx)
      i = lo +
          (cdf_.empty() ? rng.integer(hi - lo) : draw_weighted(cdf_[static_cast<size_t>(a)], rng));
    return idx;
  }
  Batch get(int64_t step, int64_t a) {
    const int64_t j = step * split_.local + a;
    std::unique_lock<std::mutex> lock(mu_);
    cv_.wait(lock, [&] { return ready_.count(j) != 0; });
    auto [b, err] = std::move(ready_[j]);
    ready_.erase(j);
    next_ = j + 1;
    cv_.notify_all();
    if (err) std::rethrow_exception(err);
    return b;
  }

 private:
  const data::Dataset& ds_;
  const TrainConfig& cfg_;
  Split split_;
  bool with_image_;
  const FeatureStore* features_;
  std::vector<std::vector<double>> cdf_;
  int64_t next_;
  bool stop_ = false;
  std::mutex mu_;
  std::condition_variable cv_;
  std::map<int64_t, std::pair<Batch, std::exception_ptr>> ready_;
  std::vector<std::thread> pool_;
};

// Checkpoint tensors are keyed by parameter NAME (the module path, "dit.blocks.0.ada.1.weight"):
// a model whose parameter order or set changed then fails to resume with the name, instead of
// silently pairing moments with the wrong tensors. Checkpoints of earlier versions keyed by index
// ("p<i>", "ema.<i>") are still read, by index, as they were written.
std::string legacy_key(const char* prefix, size_t i) {
  std::ostringstream s;  // (not prefix + to_string: GCC 12 -Wstringop-overflow false positive)
  s << prefix << i;
  return s.str();
}

// Every checkpoint tensor key must belong to a parameter of the model being resumed.
void check_keys_known(const safetensors::File& f, const std::vector<std::string>& names,
                      const std::vector<std::string>& suffixes, const std::string& where) {
  const std::set<std::string> known(names.begin(), names.end());
  for (const auto& [key, t] : f.tensors) {
    bool ok = false;
    for (const auto& sfx : suffixes)
      if (key.size() > sfx.size() && key.compare(key.size() - sfx.size(), sfx.size(), sfx) == 0 &&
          known.count(key.substr(0, key.size() - sfx.size())))
        ok = true;
    check(ok, where,
          "tensor '" + key +
              "' belongs to no parameter of this model (the model changed since "
              "the checkpoint was written?)");
  }
}

// AdamW moments as named tensors (our own format: LibTorch's optimizer archive keys its state by
// tensor addresses, which does not survive a process restart reliably).
safetensors::File optimizer_state(torch::optim::AdamW& opt, const std::vector<std::string>& names) {
  safetensors::File f;
  const auto& params = opt.param_groups().at(0).params();
  for (size_t i = 0; i < params.size(); ++i) {
    const auto it = opt.state().find(c10::guts::to_string(params[i].unsafeGetTensorImpl()));
    if (it == opt.state().end()) continue;
    const auto& st = static_cast<const torch::optim::AdamWParamState&>(*it->second);
    const auto& k = names[i];
    f.tensors[k + ".exp_avg"] = model::to_safetensor(st.exp_avg());
    f.tensors[k + ".exp_avg_sq"] = model::to_safetensor(st.exp_avg_sq());
    f.tensors[k + ".step"] = model::to_safetensor(torch::full({1}, st.step(), torch::kLong));
  }
  return f;
}

void load_optimizer_state(torch::optim::AdamW& opt, const std::vector<std::string>& names,
                          const safetensors::File& f, const std::string& where) {
  const auto& params = opt.param_groups().at(0).params();
  const bool legacy = f.tensors.count("p0.exp_avg") != 0;
  if (!legacy) check_keys_known(f, names, {".exp_avg", ".exp_avg_sq", ".step"}, where);
  for (size_t i = 0; i < params.size(); ++i) {
    const auto k = legacy ? legacy_key("p", i) : names[i];
    if (!f.tensors.count(k + ".exp_avg")) continue;
    for (const char* part : {".exp_avg_sq", ".step"})
      check(f.tensors.count(k + part) != 0, where, "tensor '" + k + part + "' is missing");
    auto st = std::make_unique<torch::optim::AdamWParamState>();
    const auto dev = params[i].device();
    st->exp_avg(model::from_safetensor(f.tensors.at(k + ".exp_avg"), where).to(dev));
    st->exp_avg_sq(model::from_safetensor(f.tensors.at(k + ".exp_avg_sq"), where).to(dev));
    st->step(model::from_safetensor(f.tensors.at(k + ".step"), where).item<int64_t>());
    check(
        st->exp_avg().sizes() == params[i].sizes() && st->exp_avg_sq().sizes() == params[i].sizes(),
        where, "optimizer state of parameter '" + names[i] + "' does not match the model");
    opt.state()[c10::guts::to_string(params[i].unsafeGetTensorImpl())] = std::move(st);
  }
}

safetensors::File ema_state(const std::vector<torch::Tensor>& ema,
                            const std::vector<std::string>& names) {
  safetensors::File f;
  for (size_t i = 0; i < ema.size(); ++i) f.tensors[names[i]] = model::to_safetensor(ema[i]);
  return f;
}

void load_ema_state(std::vector<torch::Tensor>& ema, const std::vector<std::string>& names,
                    const safetensors::File& f, const std::string& where) {
  const bool legacy = f.tensors.count("ema.0") != 0;
  if (!legacy) check_keys_known(f, names, {""}, where);
  for (size_t i = 0; i < ema.size(); ++i) {
    const auto k = legacy ? legacy_key("ema.", i) : names[i];
    const auto it = f.tensors.find(k);
    check(it != f.tensors.end(), where, "the EMA of parameter '" + names[i] + "' is missing");
    const auto t = model::from_safetensor(it->second, where);
    check(t.sizes() == ema[i].sizes(), where,
          "the EMA of parameter '" + names[i] + "' does not match the model");
    ema[i].copy_(t);
  }
}

// The random streams of training (core/rng.hpp): 2 since the one derivation Rng::of / derive
// (2026-12-17); 1, the older ad-hoc seeds, is what a checkpoint without the field was made with.
constexpr int kStreamsVersion = 2;

at::Generator step_generator(uint64_t seed, uint64_t stream, int64_t step) {
  return at::detail::createCPUGenerator(Rng::derive(seed, stream, static_cast<uint64_t>(step)));
}

void write_checkpoint(const std::string& out, int64_t step, int64_t parts, model::GraspModel& m,
                      torch::optim::AdamW& opt, const std::vector<torch::Tensor>& ema) {
  const auto names = m->named_parameters().keys();
  const auto name = "ckpt-" + std::to_string(step);
  const auto tmp = sfs::path(out) / (".tmp-" + name), dst = sfs::path(out) / name;
  std::error_code ec;
  sfs::remove_all(tmp, ec);
  try {
    sfs::create_directories(tmp);
    safetensors::write_safetensors((tmp / "model.safetensors").string(), model::state_dict(*m));
    safetensors::write_safetensors((tmp / "optimizer.safetensors").string(),
                                   optimizer_state(opt, names));
    if (!ema.empty())
      safetensors::write_safetensors((tmp / "ema.safetensors").string(), ema_state(ema, names));
    fs::write_file_atomic(
        (tmp / "state.json").string(),
        nlohmann::json({{"step", step}, {"streams", kStreamsVersion}, {"parts", parts}}).dump() +
            "\n");
    sfs::remove_all(dst);
    sfs::rename(tmp, dst);  // the checkpoint appears whole or not at all
  } catch (const std::exception& e) {
    // A full disk or unwritable folder: no half-written checkpoint stays behind, and the
    // previous checkpoint (still named by `latest`) is untouched.
    sfs::remove_all(tmp, ec);
    throw Error(dst.string() +
                ": cannot write the checkpoint (the previous one is kept): " + e.what());
  }
  fs::write_file_atomic((sfs::path(out) / "latest").string(), name + "\n");
  for (const auto& e : sfs::directory_iterator(out)) {  // keep only the newest
    const auto n = e.path().filename().string();
    if (n.rfind("ckpt-", 0) == 0 && n != name) sfs::remove_all(e.path());
  }
}

// Loss curves from the JSONL log (all sessions of a resumed run): RUN/loss.png.
void plot_losses(const std::string& out_dir) {
  std::ifstream in((sfs::path(out_dir) / "train_log.jsonl").string());
  render::Series total{"train total", {}, {}}, gen{"train gen", {}, {}}, cls{"train cls", {}, {}},
      cont{"train contact", {}, {}}, val{"val total", {}, {}};
  for (std::string line; std::getline(in, line);) {
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(line);
    } catch (const nlohmann::json::exception&) {
      continue;  // a line cut by a kill
    }
    const auto ev = j.value("event", "");
    if (ev == "step") {
      const double s = j["step"].get<double>();
      total.x.push_back(s), total.y.push_back(j["loss"].get<double>());
      gen.x.push_back(s), gen.y.push_back(j["gen"].get<double>());
      cls.x.push_back(s), cls.y.push_back(j["cls"].get<double>());
      cont.x.push_back(s), cont.y.push_back(j["contact"].get<double>());
    } else if (ev == "val") {
      val.x.push_back(j["step"].get<double>()), val.y.push_back(j["loss"].get<double>());
    }
  }
  render::line_plot((sfs::path(out_dir) / "loss.png").string(), {total, gen, cls, cont, val},
                    {"training losses", "step", "loss (log scale)", true, 800, 480});
}

// Restores model, optimiser and EMA from OUT/latest when a previous session left one; returns the
// step to continue from (0 for a fresh run).
int64_t resume_from_latest(const std::string& out_dir, int64_t parts, model::GraspModel& m,
                           torch::optim::AdamW& opt, std::vector<torch::Tensor>& ema, bool quiet) {
  int64_t start = 0;
  const auto latest = sfs::path(out_dir) / "latest";
  if (sfs::exists(latest)) {
    std::ifstream in(latest);
    std::string name;
    in >> name;
    const auto dir = sfs::path(out_dir) / name;
    check(sfs::exists(dir / "state.json"), dir.string(),
          "checkpoint is incomplete (no state.json)");
    const auto state_path = (dir / "state.json").string();
    const auto state = read_json_file(state_path, "the checkpoint state");
    check(state.is_object() && state.contains("step") && state["step"].is_number_integer() &&
              state["step"].get<int64_t>() >= 0,
          state_path, "field 'step' must be a non-negative integer");
    start = state["step"].get<int64_t>();
    // A resumed run is the uninterrupted run only with the same random streams.
    check(state.value("streams", 1) == kStreamsVersion, state_path,
          "was written by a build with other random streams (field 'streams' " +
              std::to_string(state.value("streams", 1)) + ", this build " +
              std::to_string(kStreamsVersion) +
              "): resumed here it would not match an uninterrupted run; resume it with that "
              "build or train into a new --out");
    // The parts of a step choose the random streams and sample blocks (Split): resumed with
    // another world × accumulate it would silently become another run.
    check(state.contains("parts") ? state["parts"].is_number_integer() : true, state_path,
          "field 'parts' must be an integer");
    const int64_t was = state.value("parts", int64_t{1});
    check(was == parts, state_path,
          "was written by a run whose steps had " + std::to_string(was) +
              " parts (world size x accumulate), this one has " + std::to_string(parts) +
              ": resume it with the same product, or train into a new --out");
    const auto names = m->named_parameters().keys();
    model::load_state_dict(*m, safetensors::read_safetensors((dir / "model.safetensors").string()),
                           (dir / "model.safetensors").string());
    const auto opt_path = (dir / "optimizer.safetensors").string();
    load_optimizer_state(opt, names, safetensors::read_safetensors(opt_path), opt_path);
    if (!ema.empty()) {
      const auto ema_path = (dir / "ema.safetensors").string();
      load_ema_state(ema, names, safetensors::read_safetensors(ema_path), ema_path);
    }
    if (!quiet)
      std::fprintf(stderr, "[train] resuming from %s (step %lld)\n", dir.string().c_str(),
                   static_cast<long long>(start));
  }
  return start;
}

// One step of the exponential moving average of the weights. The decay warms up (as in timm's
// ModelEmaV2 / TF's num_updates): with a constant 0.999, a 500-step run would export weights that
// are still 60 % the initialisation.
void update_ema(std::vector<torch::Tensor>& ema, const torch::nn::Module& m, double decay,
                int64_t step) {
  if (ema.empty()) return;
  torch::NoGradGuard g;
  const auto ps = m.parameters();
  const double d =
      std::min(decay, (1.0 + static_cast<double>(step)) / (10.0 + static_cast<double>(step)));
  for (size_t i = 0; i < ema.size(); ++i) ema[i].mul_(d).add_(ps[i].detach(), 1 - d);
}

// Mean total and generative loss over cfg.val_batches fixed validation batches.
// With several ranks, rank r computes the batches v ≡ r (mod world) and the sums are reduced:
// the same batches, the same result (to summation order) as one process.
std::pair<double, double> validation_loss(model::GraspModel& m, const data::Dataset& val_ds,
                                          const TrainConfig& cfg, bool with_image,
                                          const FeatureStore* feats, Communicator& comm,
                                          int64_t step, Precision precision) {
  torch::NoGradGuard g;
  m->eval();
  const auto dev = m->parameters().front().device();
  double vt = 0, vg = 0;
  for (int64_t v = comm.rank(); v < cfg.val_batches; v += comm.world()) {
    // validation_batch, not make_batch: never augmented, uniform draws (its test pins both).
    const auto vb = to_device(validation_batch(val_ds, cfg, v, with_image, feats), dev);
    const auto vl =
        compute_loss(m, vb, cfg, step_generator(cfg.seed, stream::kValNoise, v), precision);
    vt += vl.total.item<double>();
    vg += vl.gen.item<double>();
  }
  if (comm.world() > 1) {
    std::vector<torch::Tensor> sums{torch::tensor({vt, vg}, torch::kDouble)};
    comm.all_reduce_sum(sums, "the validation loss reduce after step " + std::to_string(step));
    vt = sums[0][0].item<double>(), vg = sums[0][1].item<double>();
  }
  return {vt / static_cast<double>(cfg.val_batches), vg / static_cast<double>(cfg.val_batches)};
}

Communicator::Backend dist_backend(const std::string& name, const std::string& device);

void write_summary(const std::string& out_dir, const TrainConfig& cfg, const std::string& data_dir,
                   int64_t train_size, int64_t val_size, std::map<std::string, double> first,
                   std::map<std::string, double> last, double el, int64_t start, int world,
                   double allreduce_s, const DataParallelOptions& parallel) {
  std::ostringstream md;
  md << "# Training run\n\n- method " << model::method_name(cfg.model.method) << ", variant "
     << model::variant_name(cfg.model.perception.variant) << ", " << cfg.steps << " steps x "
     << cfg.batch << " hands x " << cfg.grasps_per_item << " grasps\n- data " << data_dir << " ("
     << train_size << " train, " << val_size << " val)\n- device " << parallel.device
     << (world > 1 ? " (rank 0's)" : "") << ", precision " << parallel.precision
     << (parallel.precision == "bf16" ? " (autocast)" : "") << "\n";
  if (world > 1 || cfg.accumulate > 1)
    md << "- data parallel: " << world << " rank(s) x " << cfg.accumulate << " micro-batch(es) of "
       << cfg.batch / (world * cfg.accumulate) << " hands per step; gradient all-reduce "
       << (cfg.steps > start ? 1000 * allreduce_s / static_cast<double>(cfg.steps - start) : 0.0)
       << " ms per step"
       << (world > 1 ? parallel.overlap_allreduce ? " not hidden by the backward pass (overlapped)"
                                                  : " (after the backward pass)"
                     : "")
       << (world > 1
               ? dist_backend(parallel.backend, parallel.device) == Communicator::Backend::Nccl
                     ? ", over NCCL"
                     : ", over Gloo"
               : "")
       << "\n";
  if (!first.empty())
    for (const char* k : {"total", "cls", "contact", "gen"})
      md << "- loss " << k << ": first step " << first[k] << ", last step " << last[k] << "\n";
  md << "- " << el << " s this session, " << (el > 0 ? (cfg.steps - start) * cfg.batch / el : 0.0)
     << " hands/s\n"
     << "- exported: model/ (config.json + model.safetensors + training_objects.json); curves: "
        "loss.png; log: "
        "train_log.jsonl\n";
  fs::write_file_atomic((sfs::path(out_dir) / "summary.md").string(), md.str());
}

// Every rank learns whether any failed (`local_error` non-empty): the failed one throws its own
// error, the others one naming how many failed. Alone, a no-op (nothing was caught).
void fail_together(Communicator& comm, const std::string& local_error, const std::string& what) {
  if (comm.world() == 1) return;
  std::vector<torch::Tensor> n{torch::tensor({local_error.empty() ? int64_t{0} : int64_t{1}})};
  comm.all_reduce_sum(n, what);
  if (!local_error.empty()) throw Error(local_error);
  const auto k = n[0][0].item<int64_t>();
  check(k == 0, comm.launch().describe(),
        std::to_string(k) + (k == 1 ? " other rank" : " other ranks") + " failed while " + what +
            " (its log has the error); stopping with it");
}

// A digest to tell two ranks' texts apart: std::hash suffices, every rank runs this binary
// (label-hograspnet's parts do the same).
int64_t digest(const std::string& text) {
  return static_cast<int64_t>(std::hash<std::string>{}(text) >> 1);
}

// The bytes of DIR/NAME ("" when it cannot be read: the digests then still compare).
std::string read_text(const std::string& dir, const std::string& name) {
  std::ifstream in(sfs::path(dir) / name, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// DataParallelOptions::backend resolved for `device` ("cpu" or "cuda:N").
Communicator::Backend dist_backend(const std::string& name, const std::string& device) {
  const bool cuda = device != "cpu";
  if (name == "gloo") return Communicator::Backend::Gloo;
  if (name == "nccl") {
    check(cuda, "train --dist-backend nccl",
          "NCCL reduces CUDA tensors: use it with --device cuda (this run is on the CPU; gloo "
          "or auto reduce CPU tensors)");
    return Communicator::Backend::Nccl;
  }
  check(name == "auto", "train --dist-backend", "'" + name + "' is not one of auto, gloo, nccl");
  return cuda && Communicator::has_nccl() ? Communicator::Backend::Nccl
                                          : Communicator::Backend::Gloo;
}

}  // namespace

void train(const TrainConfig& cfg, const std::string& data_dir, const std::string& out_dir,
           bool quiet, const DataParallelOptions& parallel) {
  cfg.validate("training config");
  const Launch& launch = parallel.launch;
  check(launch.world >= 1 && launch.rank >= 0 && launch.rank < launch.world, "train",
        "rank " + std::to_string(launch.rank) + " is not in a world of " +
            std::to_string(launch.world));
  Split split;
  split.parts = launch.world * cfg.accumulate;
  split.local = cfg.accumulate;
  split.first = launch.rank * cfg.accumulate;
  check(cfg.batch % split.parts == 0, "training config",
        "batch (" + std::to_string(cfg.batch) +
            ") must be a multiple of world size x accumulate (" + std::to_string(launch.world) +
            " x " + std::to_string(cfg.accumulate) +
            "): every part of a step has the same number of hands");
  split.per_part = cfg.batch / split.parts;
  check(parallel.bucket_bytes >= 1024, "train", "the all-reduce bucket must be >= 1 KiB");
  const Precision precision = parse_precision(parallel.precision, "train --precision");
  const auto backend = dist_backend(parallel.backend, parallel.device);
  check(parallel.device == "cpu" || parallel.device.rfind("cuda:", 0) == 0, "train",
        "device '" + parallel.device + "' is not resolved (core/device.hpp: cpu or cuda:N)");
  const data::Dataset train_ds(data_dir, "train");
  check(train_ds.size() > 0, data_dir, "the train split is empty");
  check(train_ds.size() >= split.parts, data_dir,
        "the train split has " + std::to_string(train_ds.size()) + " samples, fewer than the " +
            std::to_string(split.parts) + " parts (world size x accumulate) a step is split into");
  const data::Dataset val_ds(data_dir, "val");
  const bool with_image = cfg.model.perception.uses_image();
  const bool lead = launch.rank == 0;  // writes logs, checkpoints and the model
  quiet = quiet || !lead;
  {
    // The batches in flight (prefetched, being built, in use): float crops (and their uint8
    // source), the hand's per-vertex contacts, and the grasp rows with their network
    // activations (~64 floats each at the default widths, an underestimate for larger DiTs).
    const double S = train_ds.crop_size();
    const double item = (with_image ? 3 * S * S * 5 : 0) + 2.0 * hand::kNumVerts * 4 +
                        static_cast<double>(cfg.grasps_per_item) * 64 * 4 * cfg.model.dit.depth;
    limits::check_memory(
        item * static_cast<double>(split.per_part) *
            static_cast<double>(cfg.prefetch + cfg.loader_threads + 1),
        "train",
        "batch " +
            (split.parts == 1
                 ? std::to_string(cfg.batch)
                 : std::to_string(split.per_part) + " hands per part (" +
                       std::to_string(cfg.batch) + " / " + std::to_string(split.parts) + ")") +
            " x " + std::to_string(cfg.grasps_per_item) + " grasps of " +
            std::to_string(train_ds.crop_size()) + "-pixel crops");
  }
  // Created only once the inputs are known good, so a refused run leaves nothing behind.
  // The other ranks find it made by rank 0 (a shared file system) or wait for it below.
  std::error_code ec;
  if (lead) sfs::create_directories(out_dir, ec);
  check(!ec, out_dir, "cannot create the run folder: " + ec.message());
  // Joins the other ranks (no-op alone); the group's timeout bounds every collective below.
  Communicator comm(launch, parallel.timeout_s, backend);
  // A frozen DINOv2 reads cached tokens when `hograspflow features` has run for this backbone.
  const bool token_cache = with_image && cfg.model.perception.backbone.kind == "dinov2" &&
                           sfs::exists(sfs::path(data_dir) / "features");
  // The ranks must train one model on one dataset: a rank started with another config file or
  // data copy would otherwise join the reductions with other shapes (an opaque Gloo error) or,
  // worse, the same shapes (a silently wrong run). The loader's speed settings may differ per
  // host and are left out.
  auto shared_config = cfg.to_json();
  for (const char* k : {"loader_threads", "prefetch"}) shared_config.erase(k);
  comm.require_agreement(
      {{"the training config (digest of its JSON)", digest(shared_config.dump())},
       {"the parts of a step (world size x accumulate)", split.parts},
       {"the dataset manifest (digest)", digest(read_text(data_dir, "manifest.json"))},
       {"the train split size", train_ds.size()},
       {"the val split size", val_ds.size()},
       {"the use of cached DINOv2 tokens (DATA/features)", token_cache ? 1 : 0},
       {"the device kind (0 cpu, 1 cuda)", parallel.device == "cpu" ? 0 : 1},
       {"the precision (0 fp32, 1 bf16)", precision == Precision::BF16 ? 1 : 0},
       {"the all-reduce overlap (--allreduce: 0 after, 1 overlap)",
        parallel.overlap_allreduce ? 1 : 0},
       {"the all-reduce bucket size in bytes (--bucket-mb)", parallel.bucket_bytes},
       {"the gradient backend (0 gloo, 1 nccl)", backend == Communicator::Backend::Nccl ? 1 : 0}},
      "the check that all ranks were started alike");
  // What can fail on one rank alone from here to the resume-step check (its own copy of the
  // token cache, of the run folder) is reported on every rank together (fail_together), so no
  // rank waits out the collective timeout for one that already stopped.
  std::string local_error;
  const auto guarded = [&](const std::function<void()>& f) {
    if (comm.world() == 1) return f();  // alone, errors propagate as they always have
    if (!local_error.empty()) return;
    try {
      f();
    } catch (const std::exception& e) {
      local_error = e.what();
    }
  };
  std::unique_ptr<FeatureStore> train_feats, val_feats;
  if (token_cache)
    guarded([&] {
      const auto key = feature_key(cfg.model.perception.backbone);
      train_feats = std::make_unique<FeatureStore>(train_ds, key);
      if (val_ds.size() > 0) val_feats = std::make_unique<FeatureStore>(val_ds, key);
      for (const auto& [name, p] : {std::pair{"background_augment", cfg.background_augment},
                                    std::pair{"photometric_augment", cfg.photometric_augment}})
        check(p == 0, data_dir,
              std::string(name) + " needs the images, but this run reads cached DINOv2 tokens " +
                  "(DATA/features): set " + name + " to 0 or remove the cache");
    });
  torch::manual_seed(cfg.seed);
  model::GraspModel m(cfg.model);
  {
    auto [mean, stdv] = translation_stats(train_ds);
    torch::NoGradGuard g;
    m->p_mean.copy_(mean);
    m->p_std.copy_(stdv);
  }
  // Initialised on the CPU (the same weights on every device), then moved; the optimiser and
  // the EMA are made from the moved parameters.
  const torch::Device dev(parallel.device);
  if (!dev.is_cpu()) m->to(dev);
  torch::optim::AdamW opt(m->parameters(),
                          torch::optim::AdamWOptions(cfg.lr).weight_decay(cfg.weight_decay));
  std::vector<torch::Tensor> ema;
  if (cfg.ema > 0)
    for (const auto& p : m->parameters()) ema.push_back(p.detach().clone());
  // A run resumes only with the model it was started with: a changed architecture switch would
  // otherwise load (same shapes) or fail deep inside the checkpoint reader.
  int64_t start = 0;
  guarded([&] {
    const auto prev = sfs::path(out_dir) / "train_config.json";
    if (sfs::exists(sfs::path(out_dir) / "latest") && sfs::exists(prev)) {
      const auto j = read_json_file(prev.string(), "the run's training config");
      check(j.is_object() && j.contains("model"), prev.string(), "has no 'model' block");
      const auto was = model::ModelConfig::from_json(j["model"], prev.string()).to_json();
      check(was == cfg.model.to_json(), out_dir,
            "this run was started with a different model config (" + prev.string() +
                "); continue it with that config or train into a new --out");
    }
    start = resume_from_latest(out_dir, split.parts, m, opt, ema, quiet);
  });
  fail_together(comm, local_error, "preparing the run (token cache, resume)");
  // Every rank must continue from the same step: a rank that sees another run folder (no
  // shared file system, a stale copy) would silently train something else.
  comm.require_agreement({{"the step resumed from", start}}, "the resume-step check");
  if (comm.world() > 1) {
    // Rank 0's weights for all (identical already when seeded alike; this makes it certain).
    torch::NoGradGuard g;
    std::vector<torch::Tensor> ws;
    for (const auto& p : m->parameters()) ws.push_back(p.detach());
    for (const auto& b : m->buffers()) ws.push_back(b.detach());
    comm.broadcast(ws, 0, "the initial weight broadcast");
  }
  if (lead)
    fs::write_file_atomic((sfs::path(out_dir) / "train_config.json").string(),
                          cfg.to_json().dump(2) + "\n");
  std::unique_ptr<JsonlLog> log_file;
  if (lead)
    log_file = std::make_unique<JsonlLog>((sfs::path(out_dir) / "train_log.jsonl").string());
  const auto log_line = [&](const std::string& line) {
    if (log_file) log_file->write(line);
  };
  g_interrupted = false;
  // SIGTERM too: what Slurm sends before a preemption or the time limit (then SIGKILL after
  // KillWait) and torchrun's agent on shutdown; the step ends, is checkpointed, and the run
  // resumes with the same command.
  // Restored however the loop ends (a NaN loss or a failed collective throws).
  struct Handlers {
    void (*old_int)(int) = std::signal(SIGINT, on_sigint);
    void (*old_term)(int) = std::signal(SIGTERM, on_sigint);
    ~Handlers() {
      std::signal(SIGINT, old_int);
      std::signal(SIGTERM, old_term);
    }
  };
  std::optional<Handlers> handlers(std::in_place);
  Loader loader(train_ds, cfg, split, with_image, start, train_feats.get());
  const auto params = m->parameters();
  // Hooks on the parameters (before the loop's first backward pass); they act only while armed.
  std::unique_ptr<GradientReducer> reducer;
  if (comm.world() > 1 && parallel.overlap_allreduce)
    reducer = std::make_unique<GradientReducer>(comm, params, parallel.bucket_bytes);
  double allreduce_s = 0;
  bool stop_all = false;  // an interrupt seen by any rank, agreed through the step's reduce
  std::unique_ptr<Progress> bar;
  if (lead) bar = std::make_unique<Progress>("train", cfg.steps - start, "steps");
  const auto t0 = std::chrono::steady_clock::now();
  double last_total = 0;
  std::map<std::string, double> first, last;
  int64_t step = start;
  for (; step < cfg.steps; ++step) {
    if ((comm.world() == 1 ? g_interrupted.load() : stop_all) ||
        (cfg.stop_after > 0 && step - start >= cfg.stop_after))
      break;
    m->train();
    const double lr = learning_rate(cfg, step);
    for (auto& g : opt.param_groups()) static_cast<torch::optim::AdamWOptions&>(g.options()).lr(lr);
    opt.zero_grad();
    // This rank's parts: the mean over all parts of the per-part losses is the loss of the
    // whole batch (equal parts), so its gradient is the mean of the parts' gradients.
    double sums[4] = {0, 0, 0, 0};
    for (int64_t a = 0; a < split.local; ++a) {
      const Batch b = to_device(loader.get(step, a), dev);
      const auto L = compute_loss(
          m, b, cfg, step_generator(cfg.seed, stream::kTrainNoise, split.counter(step, a)),
          precision);
      if (reducer && a + 1 == split.local) reducer->arm();  // this pass ends the step's gradients
      (split.local == 1 ? L.total : L.total / static_cast<double>(split.local)).backward();
      sums[0] += L.total.item<double>(), sums[1] += L.cls.item<double>();
      sums[2] += L.contact.item<double>(), sums[3] += L.gen.item<double>();
    }
    if (comm.world() > 1) {
      // Each rank holds the mean of its parts' gradients; their mean over ranks is the mean
      // over all parts.
      const std::string what = "step " + std::to_string(step) + "'s gradient all-reduce";
      allreduce_s += reducer ? reducer->finish(what)
                             : comm.average_gradients(params, parallel.bucket_bytes, what);
      std::vector<torch::Tensor> v{torch::tensor(
          {sums[0], sums[1], sums[2], sums[3], g_interrupted ? 1.0 : 0.0}, torch::kDouble)};
      comm.all_reduce_sum(v, "step " + std::to_string(step) + "'s loss reduce");
      for (int i = 0; i < 4; ++i) sums[i] = v[0][i].item<double>();
      stop_all = v[0][4].item<double>() > 0;
    }
    const double inv = 1.0 / static_cast<double>(split.parts);
    for (auto& x : sums) x = split.parts == 1 ? x : x * inv;
    const double gnorm = cfg.clip > 0 ? torch::nn::utils::clip_grad_norm_(params, cfg.clip) : 0.0;
    opt.step();
    update_ema(ema, *m, cfg.ema, step);
    const double tot = sums[0];
    check(
        std::isfinite(tot), "train",
        "loss became " + std::to_string(tot) + " at step " + std::to_string(step) + " (lower lr?)");
    last = {{"total", tot}, {"cls", sums[1]}, {"contact", sums[2]}, {"gen", sums[3]}};
    if (first.empty()) first = last;
    last_total = tot;
    if (step % cfg.log_every == 0 || step + 1 == cfg.steps) {
      const double el =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      nlohmann::json j({{"event", "step"},
                        {"step", step},
                        {"loss", tot},
                        {"cls", last["cls"]},
                        {"contact", last["contact"]},
                        {"gen", last["gen"]},
                        {"lr", lr},
                        {"grad_norm", gnorm},
                        {"samples_per_s",
                         el > 0 ? static_cast<double>((step - start + 1) * cfg.batch) / el : 0.0}});
      if (comm.world() > 1) {
        j["allreduce_s_per_step"] = allreduce_s / static_cast<double>(step - start + 1);
        if (reducer) j["allreduce_started_in_backward"] = reducer->overlapped_share();
      }
      log_line(j.dump());
    }
    if (val_ds.size() > 0 && cfg.val_batches > 0 &&
        ((step + 1) % cfg.val_every == 0 || step + 1 == cfg.steps)) {
      const auto [vt, vg] =
          validation_loss(m, val_ds, cfg, with_image, val_feats.get(), comm, step, precision);
      log_line(
          nlohmann::json({{"event", "val"}, {"step", step}, {"loss", vt}, {"gen", vg}}).dump());
    }
    if (lead && (step + 1) % cfg.ckpt_every == 0 && step + 1 < cfg.steps)
      write_checkpoint(out_dir, step + 1, split.parts, m, opt, ema);
    char note[96];
    std::snprintf(note, sizeof note, "loss %.4f (gen %.4f) lr %.1e", tot, last["gen"], lr);
    if (bar) bar->advance(1, note);
  }
  if (lead) write_checkpoint(out_dir, step, split.parts, m, opt, ema);
  if (comm.world() > 1) {
    // No rank leaves before rank 0's checkpoint is written: an interrupted rank exits 1, and
    // a launcher that ends the job on a failed task (srun --kill-on-bad-exit, torchrun) would
    // otherwise kill rank 0 mid-write and lose the steps since the last periodic checkpoint.
    std::vector<torch::Tensor> b{torch::zeros({1})};
    comm.all_reduce_sum(b, "the barrier after the step-" + std::to_string(step) + " checkpoint");
  }
  handlers.reset();  // a second signal during that write is taken as the first was
  const bool interrupted = comm.world() == 1 ? g_interrupted.load() : stop_all;
  if (step < cfg.steps && !interrupted) {
    if (bar) bar->finish("paused");
    if (lead) plot_losses(out_dir);
    log_line(nlohmann::json({{"event", "paused"}, {"step", step}}).dump());
    return;
  }
  if (step < cfg.steps) {
    if (bar) bar->finish("interrupted");
    log_line(nlohmann::json({{"event", "interrupted"}, {"step", step}}).dump());
    throw Error("train: interrupted at step " + std::to_string(step) + "; checkpoint written to " +
                out_dir + " (run the same command again to resume)");
  }
  if (bar) bar->finish();
  if (!lead) return;  // rank 0 exports; the others hold the same weights
  if (!ema.empty()) {
    torch::NoGradGuard g;
    auto ps = m->parameters();
    for (size_t i = 0; i < ema.size(); ++i) ps[i].copy_(ema[i]);  // export the averaged weights
  }
  model::save_model(m, (sfs::path(out_dir) / "model").string());
  // What eval checks a test split against: it must not hold the objects trained on here.
  data::write_training_objects((sfs::path(out_dir) / "model" / data::kTrainingObjectsFile).string(),
                               {data_dir, "train", data::distinct_objects(train_ds)});
  plot_losses(out_dir);
  const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  write_summary(out_dir, cfg, data_dir, train_ds.size(), val_ds.size(), first, last, el, start,
                comm.world(), allreduce_s, parallel);
  log_line(
      nlohmann::json({{"event", "done"}, {"step", step}, {"loss", last_total}, {"elapsed_s", el}})
          .dump());
}

}  // namespace hgf::train
