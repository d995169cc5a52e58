// train/: the trainer judged by its effect (every loss falls when overfitting one hand), exact
// resume from checkpoints (keyed by parameter name; earlier index-keyed ones still resume), the
// exported model, its logs, and config errors that name the field.
#include "train/trainer.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>

#include <Eigen/Dense>

#include "core/error.hpp"
#include "core/safetensors.hpp"
#include "data/objects.hpp"
#include "data/synth.hpp"
#include "model/grasp_model.hpp"
#include "support/errors.hpp"
#include "support/scratch.hpp"
#include "support/tiny_data.hpp"
#include "support/tiny_model.hpp"
#include "train/precision.hpp"

namespace hgf {
namespace {

namespace sfs = std::filesystem;
using test::tiny_config;

std::string tmpdir(const std::string& name) {
  return test::scratch_dir("train", name);
}

// A small synthetic dataset shared by the training tests.
const std::string& tiny_data() {
  static const std::string dir = test::write_tiny_dataset(tmpdir("data"));
  return dir;
}

train::TrainConfig tiny_train(model::Method m, int64_t steps) {
  train::TrainConfig c;
  c.model = tiny_config(model::Variant::ImageCodebook, m);
  c.steps = steps;
  c.batch = 8;
  c.grasps_per_item = 4;
  c.lr = 3e-3;
  c.warmup = 5;
  c.val_every = 1000;
  c.ckpt_every = 1000;
  c.loader_threads = 2;
  return c;
}

TEST(Training, OverfittingOneHandDrivesEveryLossDown) {
  // Both methods, decoupled and SE(3)-coupled (paper Eq. 4-5; generative/options.hpp).
  for (auto method : {model::Method::Flow, model::Method::Diffusion})
    for (auto coupling : {generative::Coupling::Decoupled, generative::Coupling::SE3}) {
      SCOPED_TRACE(model::method_name(method) + " " + generative::coupling_name(coupling));
      torch::manual_seed(1);
      const data::Dataset ds(tiny_data(), "train");
      auto cfg = tiny_train(method, 80);
      cfg.cond_drop = 0;
      cfg.model.flow.coupling = coupling;
      cfg.model.score.coupling = coupling;
      model::GraspModel m(cfg.model);
      auto [mean, stdv] = train::translation_stats(ds);
      m->p_mean.copy_(mean);
      m->p_std.copy_(stdv);
      // One hand and one of its grasps, every step: the conditional field is then deterministic,
      // so the generative loss can approach zero.
      auto b = train::make_batch(ds, {0, 0, 0, 0, 0, 0, 0, 0}, 7, 4, true);
      b.p1.copy_(b.p1[0].expand_as(b.p1));
      b.R1.copy_(b.R1[0].expand_as(b.R1));
      torch::optim::AdamW opt(m->parameters(), torch::optim::AdamWOptions(3e-3));
      std::array<double, 3> first{}, last{};
      for (int step = 0; step < 100; ++step) {
        const auto L = train::compute_loss(m, b, cfg, at::detail::createCPUGenerator(step));
        opt.zero_grad();
        L.total.backward();
        torch::nn::utils::clip_grad_norm_(m->parameters(), 1.0);
        opt.step();
        const std::array<double, 3> v = {L.cls.item<double>(), L.contact.item<double>(),
                                         L.gen.item<double>()};
        for (int k = 0; k < 3; ++k)
          (step < 10 ? first : last)[static_cast<size_t>(k)] +=
              step < 10 || step >= 90 ? v[static_cast<size_t>(k)] / 10 : 0;
      }
      EXPECT_LT(last[0], 0.1 * first[0]);  // classification of the one hand
      EXPECT_LT(last[1], 0.5 * first[1]);  // its contacts
      EXPECT_LT(last[2], 0.5 * first[2]);  // the generative loss
    }
}

// hand_drop's wiring in compute_loss, against the mask drawn here: in training the step's first
// draw is rand([B]) and a hand is kept where it is >= hand_drop, so the taxonomy loss is the
// cross-entropy of the forward with that mask; in eval mode (the validation loss) nothing is
// dropped and nothing is drawn, so the loss is the one without the option, bit for bit.
TEST(Training, HandDropActsInTrainingOnlyWithTheMaskItDraws) {
  torch::manual_seed(2);
  const data::Dataset ds(tiny_data(), "train");
  auto cfg = tiny_train(model::Method::Flow, 10);
  model::GraspModel m(cfg.model);
  const auto b = train::make_batch(ds, {0, 1, 2, 3, 4, 5, 6, 7}, 7, 4, true);
  const auto loss = [&](double hand_drop) {
    auto c = cfg;
    c.hand_drop = hand_drop;
    return train::compute_loss(m, b, c, at::detail::createCPUGenerator(3));
  };
  m->eval();
  {
    torch::NoGradGuard g;
    const auto off = loss(0), on = loss(0.5);
    EXPECT_TRUE(torch::equal(off.total, on.total));
    EXPECT_TRUE(torch::equal(off.cls, on.cls));
  }
  m->train();
  const auto keep = torch::rand({8}, at::detail::createCPUGenerator(3)) >= 0.5;
  ASSERT_GT(keep.sum().item<int64_t>(), 0);  // both kinds of row: the mask matters
  ASSERT_LT(keep.sum().item<int64_t>(), 8);
  torch::NoGradGuard g;
  const auto expected = torch::nn::functional::cross_entropy(
      m->perception->forward(b.hand, b.image, b.contact, b.tokens, keep).class_logits, b.cls);
  const auto dropped = loss(0.5);
  EXPECT_NEAR(dropped.cls.item<double>(), expected.item<double>(), 1e-6);
  EXPECT_GT(std::abs(dropped.cls.item<double>() - loss(0).cls.item<double>()), 1e-6);
}

// bf16 autocast on the CPU (the CUDA path is the same calls with the other device type): inside
// the scope a float product comes out in bfloat16, within bfloat16's rounding of the float64
// product; nesting and leaving restore the state; fp32 scopes change nothing.
TEST(Precision, AutocastScopeRunsProductsInBfloat16AndRestores) {
  const auto a = at::randn({32, 64}), b = at::randn({64, 16});
  const auto exact = at::matmul(a.to(at::kDouble), b.to(at::kDouble));
  {
    const train::AutocastScope outer(train::Precision::BF16, false);
    {
      const train::AutocastScope inner(train::Precision::BF16, false);
      EXPECT_EQ(at::matmul(a, b).scalar_type(), at::kBFloat16);
    }
    const auto c = at::matmul(a, b);
    ASSERT_EQ(c.scalar_type(), at::kBFloat16);  // still on after the inner scope
    // Inputs rounded to 8 significant bits (relative u = 2^-8 each: 2u per product), the output
    // rounded once more (u); when the kernel splits the 64-term sum over threads, the partial
    // sums can be rounded to bfloat16 before they are added (one more u: seen once in a loaded
    // ctest run at 3.06 u). So 4u of the sum of |a||b|.
    const double err = (c.to(at::kDouble) - exact).abs().max().item<double>();
    const double scale =
        at::matmul(a.abs().to(at::kDouble), b.abs().to(at::kDouble)).max().item<double>();
    EXPECT_LT(err, 4 * std::ldexp(1.0, -8) * scale);
    EXPECT_GT(err, 0.0);
  }
  EXPECT_EQ(at::matmul(a, b).scalar_type(), at::kFloat);
  {
    const train::AutocastScope none(train::Precision::FP32, false);
    EXPECT_EQ(at::matmul(a, b).scalar_type(), at::kFloat);
  }
  EXPECT_EQ(train::parse_precision("bf16", "x"), train::Precision::BF16);
  EXPECT_EQ(test::error_of([] { train::parse_precision("fp16", "train --precision"); }),
            "train --precision: precision 'fp16' is not one of fp32, bf16");
}

// A bf16 training step is the fp32 step to bfloat16's rounding: the same loss within a few
// per cent, float32 gradients pointing the same way; and overfitting one hand under bf16
// drives the losses down as in fp32.
TEST(Precision, Bf16TrainingStepsFollowTheFloat32Ones) {
  const data::Dataset ds(tiny_data(), "train");
  auto cfg = tiny_train(model::Method::Flow, 80);
  cfg.cond_drop = 0;
  torch::manual_seed(1);
  model::GraspModel m(cfg.model);
  auto [mean, stdv] = train::translation_stats(ds);
  m->p_mean.copy_(mean);
  m->p_std.copy_(stdv);
  auto b = train::make_batch(ds, {0, 1, 2, 3, 4, 5, 6, 7}, 7, 4, true);
  const auto grads = [&](train::Precision p, double* loss) {
    for (auto& q : m->parameters())
      if (q.grad().defined()) q.mutable_grad().zero_();
    const auto L = train::compute_loss(m, b, cfg, at::detail::createCPUGenerator(5), p);
    EXPECT_EQ(L.total.scalar_type(), at::kFloat);
    L.total.backward();
    *loss = L.total.item<double>();
    std::vector<torch::Tensor> g;
    for (auto& q : m->parameters())
      if (q.grad().defined()) {
        EXPECT_EQ(q.grad().scalar_type(), at::kFloat);
        g.push_back(q.grad().reshape({-1}).clone());
      }
    return torch::cat(g).to(at::kDouble);
  };
  double l32 = 0, l16 = 0;
  const auto g32 = grads(train::Precision::FP32, &l32), g16 = grads(train::Precision::BF16, &l16);
  EXPECT_NEAR(l16, l32, 0.05 * std::abs(l32));
  EXPECT_NE(l16, l32);  // bf16 really ran
  const double cosine =
      (g32 * g16).sum().item<double>() / (g32.norm().item<double>() * g16.norm().item<double>());
  EXPECT_GT(cosine, 0.98);
  std::cout << "bf16 loss " << l16 << " vs fp32 " << l32 << ", gradient cosine " << cosine << "\n";
  // Overfitting one hand and one grasp under bf16.
  b = train::make_batch(ds, {0, 0, 0, 0, 0, 0, 0, 0}, 7, 4, true);
  b.p1.copy_(b.p1[0].expand_as(b.p1));
  b.R1.copy_(b.R1[0].expand_as(b.R1));
  torch::optim::AdamW opt(m->parameters(), torch::optim::AdamWOptions(3e-3));
  double first = 0, last = 0;
  for (int step = 0; step < 100; ++step) {
    const auto L = train::compute_loss(m, b, cfg, at::detail::createCPUGenerator(step),
                                       train::Precision::BF16);
    opt.zero_grad();
    L.total.backward();
    torch::nn::utils::clip_grad_norm_(m->parameters(), 1.0);
    opt.step();
    for (auto& q : m->parameters()) ASSERT_EQ(q.scalar_type(), at::kFloat);
    if (step < 10) first += L.total.item<double>() / 10;
    if (step >= 90) last += L.total.item<double>() / 10;
  }
  EXPECT_LT(last, 0.5 * first);
}

TEST(Training, RunExportsAModelAndResumesExactly) {
  auto cfg = tiny_train(model::Method::Flow, 20);
  cfg.ckpt_every = 5;
  cfg.val_every = 10;
  cfg.val_batches = 1;
  const auto a = tmpdir("run_a"), b = tmpdir("run_b");
  train::train(cfg, tiny_data(), a, true);
  auto part = cfg;
  part.stop_after = 12;  // pauses after 12 steps (checkpoint), then the same command resumes
  train::train(part, tiny_data(), b, true);
  EXPECT_FALSE(sfs::exists(b + "/model"));
  EXPECT_TRUE(sfs::exists(a + "/loss.png"));
  EXPECT_TRUE(sfs::exists(a + "/summary.md"));
  EXPECT_TRUE(sfs::exists(b + "/ckpt-12/model.safetensors"));
  part.stop_after = 0;
  train::train(part, tiny_data(), b, true);
  auto ma = model::load_model(a + "/model"), mb = model::load_model(b + "/model");
  const auto pa = ma->named_parameters(), pb = mb->named_parameters();
  for (const auto& kv : pa) EXPECT_TRUE(torch::equal(kv.value(), pb[kv.key()])) << kv.key();
  // Logs: one JSON object per line, with validation entries.
  std::ifstream log(a + "/train_log.jsonl");
  int steps = 0, vals = 0;
  for (std::string line; std::getline(log, line);) {
    const auto j = nlohmann::json::parse(line);
    steps += j["event"] == "step";
    vals += j["event"] == "val";
  }
  EXPECT_GE(steps, 2);
  EXPECT_EQ(vals, 2);
  // Save -> load gives identical outputs.
  const auto ds = data::Dataset(tiny_data(), "train");
  const auto batch = train::make_batch(ds, {0, 1, 2}, 3, 1, true);
  torch::NoGradGuard g;
  const auto o1 = ma->perception->forward(batch.hand, batch.image, batch.contact);
  const auto o2 =
      model::load_model(a + "/model")->perception->forward(batch.hand, batch.image, batch.contact);
  EXPECT_TRUE(torch::equal(o1.class_logits, o2.class_logits));
  // The export records the training split's objects, read here from the whole samples.
  std::set<data::ObjectId> want;
  for (int64_t i = 0; i < ds.size(); ++i) want.insert(ds.get(i).object_id());
  const auto rec = data::read_training_objects(a + "/model/" + data::kTrainingObjectsFile);
  EXPECT_EQ(rec.objects, std::vector<data::ObjectId>(want.begin(), want.end()));
  EXPECT_EQ(rec.dataset, tiny_data());
  EXPECT_EQ(rec.split, "train");
  // A flipped bit in the weights, or a truncated file, is refused with the file named.
  const auto w = a + "/model/model.safetensors";
  std::string bytes;
  {
    std::ifstream in(w, std::ios::binary);
    bytes.assign((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  }
  for (const auto& bad : {bytes.substr(0, bytes.size() / 2), [&] {
                            std::string x = bytes;
                            x[x.size() - 100] = static_cast<char>(x[x.size() - 100] ^ 0x01);
                            return x;
                          }()}) {
    std::ofstream(w, std::ios::binary) << bad;
    try {
      model::load_model(a + "/model");
      ADD_FAILURE() << "corrupt weights accepted";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("model.safetensors"), std::string::npos) << e.what();
    }
  }
}

// With estimated hands the networks' input is the estimate (θ, β as stored beside the truth)
// while the supervision stays the true hand's: its contacts and its grasps in its wrist frame.
TEST(Training, BatchesReadTheEstimatedHandAndTheTrueLabels) {
  data::SynthOptions o;
  o.crop_size = 32;
  o.antipodal.num_points = 120;
  o.antipodal.approaches = 8;
  o.hand_noise = data::hand_noise("wilor");
  data::SynthRunOptions r;
  r.samples = 4;
  r.seed = 1;
  r.quiet = true;
  const auto dir = tmpdir("estimated");
  data::run_synth(dir, o, r);
  const data::Dataset ds(dir, "all");
  const int64_t k = 3;
  const auto b = train::make_batch(ds, {0, 1}, 5, k, false);
  for (int64_t i = 0; i < 2; ++i) {
    const auto s = ds.get(i);
    double moved = 0;
    for (int64_t c = 0; c < 45; ++c) {
      const auto u = static_cast<size_t>(c);
      EXPECT_FLOAT_EQ(b.hand[i][c].item<float>(), static_cast<float>(s.estimate.hand_pose[u]));
      moved = std::max(moved, std::abs(s.estimate.hand_pose[u] - s.hand_pose[u]));
    }
    EXPECT_GT(moved, 1e-3) << "the estimate equals the truth: the test would not see a swap";
    for (int64_t c = 0; c < 10; ++c)
      EXPECT_FLOAT_EQ(b.hand[i][45 + c].item<float>(),
                      static_cast<float>(s.estimate.hand_shape[static_cast<size_t>(c)]));
    for (int64_t v = 0; v < 778; ++v)
      ASSERT_FLOAT_EQ(b.contact[i][v].item<float>(), s.contact[static_cast<size_t>(v)]);
    // Every grasp drawn for hand i is one of its true labels (translation in the true wrist
    // frame).
    for (int64_t g = 0; g < b.item.size(0); ++g) {
      if (b.item[g].item<int64_t>() != i) continue;
      double best = 1e9;
      for (const auto& T : s.T_wrist_grasp)
        best = std::min(best, (Eigen::Vector3d(b.p1[g][0].item<float>(), b.p1[g][1].item<float>(),
                                               b.p1[g][2].item<float>()) -
                               T.block<3, 1>(0, 3))
                                  .norm());
      EXPECT_LT(best, 1e-6);
    }
  }
}

TEST(Training, BackgroundAugmentationKeepsHandAndObjectPixels) {
  const int S = 16;
  std::vector<uint8_t> rgb(3 * S * S), mask(S * S);
  for (size_t p = 0; p < mask.size(); ++p) {
    mask[p] = static_cast<uint8_t>(p % 5 == 0 ? 1 : p % 7 == 0 ? 2 : 0);
    for (int c = 0; c < 3; ++c) rgb[3 * p + static_cast<size_t>(c)] = static_cast<uint8_t>(p + c);
  }
  auto a = rgb, b = rgb;
  Rng r1(3, 4), r2(3, 4);
  train::augment_background(a, mask, S, r1);
  train::augment_background(b, mask, S, r2);
  EXPECT_EQ(a, b);  // deterministic for a seed
  int changed = 0, background = 0;
  for (size_t p = 0; p < mask.size(); ++p)
    for (size_t c = 0; c < 3; ++c) {
      if (mask[p] != 0) {
        EXPECT_EQ(a[3 * p + c], rgb[3 * p + c]) << p;
      } else {
        ++background;
        changed += a[3 * p + c] != rgb[3 * p + c];
      }
    }
  EXPECT_GT(changed, background * 9 / 10);
  EXPECT_THROW(train::augment_background(a, std::vector<uint8_t>(3), S, r1), Error);
  // In a batch: the same grasps are drawn with and without it; hand and object pixels agree.
  const auto ds = data::Dataset(tiny_data(), "train");
  const auto plain = train::make_batch(ds, {0, 1}, 5, 2, true, nullptr, {0.0, 0.0});
  const auto aug = train::make_batch(ds, {0, 1}, 5, 2, true, nullptr, {1.0, 0.0});
  EXPECT_TRUE(torch::equal(plain.p1, aug.p1));
  EXPECT_FALSE(torch::equal(plain.image, aug.image));
  const auto s0 = ds.get(0);
  const int C = ds.crop_size();
  const auto keep = torch::from_blob(const_cast<uint8_t*>(s0.mask.data()), {C, C}, torch::kUInt8)
                        .ne(0)
                        .unsqueeze(0)
                        .expand({3, C, C});
  EXPECT_TRUE(torch::equal(plain.image[0].masked_select(keep), aug.image[0].masked_select(keep)));
}

// The crop of one batch image as 0..255 values (normalize_rgb_into inverted, not rounded).
Eigen::MatrixX3d crop_values(const torch::Tensor& image) {
  const auto S = image.size(1);
  const double mean[3] = {0.485, 0.456, 0.406}, stdv[3] = {0.229, 0.224, 0.225};
  Eigen::MatrixX3d v(S * S, 3);
  auto a = image.accessor<float, 3>();
  for (int64_t y = 0; y < S; ++y)
    for (int64_t x = 0; x < S; ++x)
      for (int c = 0; c < 3; ++c) v(y * S + x, c) = (a[c][y][x] * stdv[c] + mean[c]) * 255.0;
  return v;
}

// The largest residual of the least-squares affine colour map from `from` to `to` (one 3x3
// matrix and offset for every pixel), over the pixels `to` has away from the clamp at 0 and
// 255; with fewer than 50 such pixels, infinity.
double affine_map_residual(const Eigen::MatrixX3d& from, const Eigen::MatrixX3d& to) {
  std::vector<Eigen::Index> rows;
  for (Eigen::Index p = 0; p < to.rows(); ++p)
    if (to.row(p).minCoeff() > 1.5 && to.row(p).maxCoeff() < 253.5) rows.push_back(p);
  if (rows.size() < 50) return INFINITY;
  Eigen::MatrixXd X(static_cast<Eigen::Index>(rows.size()), 4);
  Eigen::MatrixX3d Y(static_cast<Eigen::Index>(rows.size()), 3);
  for (size_t i = 0; i < rows.size(); ++i) {
    const auto r = static_cast<Eigen::Index>(i);
    X.row(r) << from.row(rows[i]), 1.0;
    Y.row(r) = to.row(rows[i]);
  }
  const Eigen::MatrixXd A = X.colPivHouseholderQr().solve(Y);
  return (X * A - Y).cwiseAbs().maxCoeff();
}

TEST(Training, PhotometricJitterIsTheStatedGlobalColourMap) {
  const int S = 24;
  std::vector<uint8_t> rgb(3 * S * S);
  Rng r(11, 2);
  for (auto& v : rgb) v = static_cast<uint8_t>(20 + r.integer(216));
  train::PhotometricJitter j;
  auto same = rgb;
  j.apply(same, S);
  EXPECT_EQ(same, rgb);  // the identity map
  j.brightness = 1.1;
  j.contrast = 0.7;
  j.saturation = 1.4;
  j.gain[0] = 0.9;
  j.gain[1] = 1.05;
  j.gain[2] = 1.12;
  auto out = rgb;
  j.apply(out, S);
  // The closed form in matrix form: x' = b c (s I + (1 - s) 1 w^T) G x + b (1 - c) m, with
  // G = diag(g) and m the crop's mean of w^T G x.
  const Eigen::RowVector3d w(0.299, 0.587, 0.114);
  const Eigen::Matrix3d G = Eigen::Vector3d(j.gain[0], j.gain[1], j.gain[2]).asDiagonal();
  const Eigen::Matrix3d M = j.brightness * j.contrast *
                            (j.saturation * Eigen::Matrix3d::Identity() +
                             (1 - j.saturation) * Eigen::Vector3d::Ones() * w) *
                            G;
  double m = 0;
  for (int p = 0; p < S * S; ++p)
    m += (w * G *
          Eigen::Vector3d(static_cast<double>(rgb[3 * p]), static_cast<double>(rgb[3 * p + 1]),
                          static_cast<double>(rgb[3 * p + 2])))
             .value();
  m /= S * S;
  int exact = 0, clamped = 0;
  for (int p = 0; p < S * S; ++p) {
    const Eigen::Vector3d x(static_cast<double>(rgb[3 * p]), static_cast<double>(rgb[3 * p + 1]),
                            static_cast<double>(rgb[3 * p + 2]));
    const Eigen::Vector3d want =
        M * x + Eigen::Vector3d::Constant(j.brightness * (1 - j.contrast) * m);
    for (int c = 0; c < 3; ++c) {
      const double e = std::clamp(std::round(want(c)), 0.0, 255.0);
      clamped += want(c) < 0 || want(c) > 255;
      EXPECT_LE(std::abs(out[3 * p + c] - e), 1.0) << p << " " << c;  // a tie may round apart
      exact += out[3 * p + c] == e;
    }
  }
  EXPECT_GE(exact, 3 * S * S * 99 / 100);
  EXPECT_GT(clamped, 0);  // the clamp was exercised
  // draw() stays in its stated ranges and covers them.
  double lo[6], hi[6];
  std::fill(lo, lo + 6, INFINITY);
  std::fill(hi, hi + 6, -INFINITY);
  Rng d(5, 6);
  for (int i = 0; i < 2000; ++i) {
    const auto q = train::PhotometricJitter::draw(d);
    const double v[6] = {q.brightness, q.contrast, q.saturation, q.gain[0], q.gain[1], q.gain[2]};
    for (int k = 0; k < 6; ++k) {
      lo[k] = std::min(lo[k], v[k]);
      hi[k] = std::max(hi[k], v[k]);
    }
  }
  const double want_lo[6] = {0.6, 0.6, 0.5, 0.85, 0.85, 0.85},
               want_hi[6] = {1.4, 1.4, 1.5, 1.15, 1.15, 1.15};
  for (int k = 0; k < 6; ++k) {
    EXPECT_GE(lo[k], want_lo[k]);
    EXPECT_LT(lo[k], want_lo[k] + 0.01);
    EXPECT_LE(hi[k], want_hi[k]);
    EXPECT_GT(hi[k], want_hi[k] - 0.01);
  }
  EXPECT_THROW(j.apply(out, S + 1), Error);
}

TEST(Training, PhotometricAugmentationInABatchMapsWholeCropsAndKeepsTheOtherDraws) {
  const auto ds = data::Dataset(tiny_data(), "train");
  const std::vector<int64_t> idx = {0, 1, 2};
  const auto plain = train::make_batch(ds, idx, 5, 2, true, nullptr, {0.0, 0.0});
  const auto photo = train::make_batch(ds, idx, 5, 2, true, nullptr, {0.0, 1.0});
  const auto back = train::make_batch(ds, idx, 5, 2, true, nullptr, {1.0, 0.0});
  const auto both = train::make_batch(ds, idx, 5, 2, true, nullptr, {1.0, 1.0});
  // The grasps drawn are the same whatever is augmented.
  EXPECT_TRUE(torch::equal(plain.p1, photo.p1));
  EXPECT_TRUE(torch::equal(plain.R1, both.R1));
  for (int64_t i = 0; i < 3; ++i) {
    const auto P = crop_values(plain.image[i]), Q = crop_values(photo.image[i]);
    const auto B = crop_values(back.image[i]), Z = crop_values(both.image[i]);
    // Unlike the background augmentation it changes hand and object pixels too ...
    const auto s = ds.get(idx[static_cast<size_t>(i)]);
    double fg_change = 0;
    int fg = 0;
    for (size_t p = 0; p < s.mask.size(); ++p)
      if (s.mask[p] != 0) {
        fg_change += (Q.row(static_cast<Eigen::Index>(p)) - P.row(static_cast<Eigen::Index>(p)))
                         .cwiseAbs()
                         .sum();
        ++fg;
      }
    ASSERT_GT(fg, 0);
    EXPECT_GT(fg_change / fg, 3.0) << i;
    // ... by one colour map for the whole crop (rounding: 0.5, plus the fit's own error) ...
    EXPECT_LT(affine_map_residual(P, Q), 0.8) << i;
    // ... applied after the background's, whose draws it leaves alone: with both on, the crop is
    // a colour map of the background-augmented one (a different background would not be).
    EXPECT_LT(affine_map_residual(B, Z), 0.8) << i;
    EXPECT_GT(affine_map_residual(P, Z), 5.0) << i;
  }
  // The field: its range, its round trip, and off by default (every run before it).
  EXPECT_EQ(test::error_of([] {
              train::TrainConfig::from_json({{"photometric_augment", 1.5}}, "cfg.json");
            }),
            "cfg.json: field 'photometric_augment' must be in [0, 1], got 1.5");
  EXPECT_EQ(train::TrainConfig::from_json({{"photometric_augment", 0.8}}, "c")
                .to_json()["photometric_augment"],
            0.8);
  EXPECT_EQ(train::TrainConfig{}.photometric_augment, 0.0);
}

// A run's validation batches are its own fixed draws of unaugmented crops: switching either
// augmentation (or class balancing) on leaves them as they were, so validation losses compare
// across such runs.
TEST(Training, ValidationBatchesAreNeverAugmented) {
  const auto val = data::Dataset(tiny_data(), "val");
  ASSERT_GT(val.size(), 1);
  train::TrainConfig plain;
  plain.batch = 4;
  plain.grasps_per_item = 2;
  auto augmented = plain;
  augmented.background_augment = 1.0;
  augmented.photometric_augment = 1.0;
  augmented.class_balance = 1.0;  // and the draws stay uniform
  const int S = val.crop_size();
  for (int64_t v = 0; v < 2; ++v) {
    const auto a = train::validation_batch(val, plain, v, true);
    const auto b = train::validation_batch(val, augmented, v, true);
    ASSERT_EQ(a.image.size(0), 4);
    EXPECT_TRUE(torch::equal(a.image, b.image)) << v;
    EXPECT_TRUE(torch::equal(a.p1, b.p1)) << v;
    // Each crop is one validation sample's stored RGB as it is (only normalised), and the same
    // sample augmented would look different: the two augmentations would be visible here.
    for (int64_t i = 0; i < 4; ++i) {
      const auto got = crop_values(a.image[i]);
      int64_t match = -1;
      for (int64_t j = 0; j < val.size() && match < 0; ++j) {
        const auto s = val.get(j);
        double err = 0;
        for (int64_t p = 0; p < int64_t{S} * S; ++p)
          for (int c = 0; c < 3; ++c)
            err = std::max(err, std::abs(got(p, c) - s.rgb[static_cast<size_t>(3 * p + c)]));
        if (err < 0.01) match = j;
      }
      ASSERT_GE(match, 0) << "batch " << v << " item " << i << " is no stored crop";
      const auto aug = train::make_batch(val, {match}, 9, 1, true, nullptr, {1.0, 1.0});
      EXPECT_GT((crop_values(aug.image[0]) - got).cwiseAbs().maxCoeff(), 10.0) << match;
    }
  }
  // Another seed draws other batches (the draws are the run's, not fixed constants).
  auto reseeded = plain;
  reseeded.seed = plain.seed + 1;
  const auto a = train::validation_batch(val, plain, 0, true);
  const auto r = train::validation_batch(val, reseeded, 0, true);
  EXPECT_FALSE(torch::equal(a.image, r.image) && torch::equal(a.p1, r.p1));
}

TEST(Training, ResumingWithAnotherModelConfigIsRefused) {
  auto cfg = tiny_train(model::Method::Flow, 10);
  cfg.ckpt_every = 3;
  cfg.stop_after = 4;
  const auto dir = tmpdir("run_switch");
  train::train(cfg, tiny_data(), dir, true);
  auto other = cfg;
  other.stop_after = 0;
  other.model.perception.taxonomy_head =
      cfg.model.perception.taxonomy_head == "mlp" ? "linear" : "mlp";
  try {
    train::train(other, tiny_data(), dir, true);
    ADD_FAILURE() << "a run resumed with a different architecture";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("different model config"), std::string::npos) << e.what();
  }
  cfg.stop_after = 0;
  train::train(cfg, tiny_data(), dir, true);  // the same config still resumes
  EXPECT_TRUE(sfs::exists(dir + "/model/config.json"));
}

TEST(Training, CheckpointsAreKeyedByParameterNameAndLegacyIndexKeysStillResume) {
  auto cfg = tiny_train(model::Method::Flow, 10);
  cfg.ckpt_every = 3;
  cfg.ema = 0.9;
  auto part = cfg;
  part.stop_after = 6;
  const auto named = tmpdir("ckpt_named"), legacy = tmpdir("ckpt_legacy"), bad = tmpdir("ckpt_bad");
  train::train(part, tiny_data(), named, true);
  sfs::copy(named, legacy, sfs::copy_options::recursive | sfs::copy_options::overwrite_existing);
  sfs::copy(named, bad, sfs::copy_options::recursive | sfs::copy_options::overwrite_existing);
  // The keys are the module paths of a freshly built model (an independent list of names).
  const auto names = model::GraspModel(cfg.model)->named_parameters().keys();
  const auto opt_file = "/ckpt-6/optimizer.safetensors", ema_file = "/ckpt-6/ema.safetensors";
  const auto opt = safetensors::read_safetensors(named + opt_file);
  const auto ema = safetensors::read_safetensors(named + ema_file);
  EXPECT_EQ(ema.tensors.size(), names.size());
  for (const auto& n : names) {
    EXPECT_EQ(ema.tensors.count(n), 1u) << n;
    EXPECT_EQ(opt.tensors.count(n + ".exp_avg"), 1u) << n;
  }
  // The same state written the way earlier versions did (by parameter index) resumes to the same
  // weights.
  safetensors::File lo, le;
  for (size_t i = 0; i < names.size(); ++i) {
    for (const char* part_name : {".exp_avg", ".exp_avg_sq", ".step"})
      lo.tensors["p" + std::to_string(i) + part_name] = opt.tensors.at(names[i] + part_name);
    le.tensors["ema." + std::to_string(i)] = ema.tensors.at(names[i]);
  }
  safetensors::write_safetensors(legacy + opt_file, lo);
  safetensors::write_safetensors(legacy + ema_file, le);
  part.stop_after = 0;
  train::train(part, tiny_data(), named, true);
  train::train(part, tiny_data(), legacy, true);
  auto ma = model::load_model(named + "/model"), mb = model::load_model(legacy + "/model");
  const auto pb = mb->named_parameters();
  for (const auto& kv : ma->named_parameters())
    EXPECT_TRUE(torch::equal(kv.value(), pb[kv.key()])) << kv.key();
  // A checkpoint whose names do not match the model (a renamed parameter) is refused by name.
  auto renamed = opt;
  const auto moved = renamed.tensors.begin()->first;
  renamed.tensors["nope" + moved] = renamed.tensors.at(moved);
  renamed.tensors.erase(moved);
  safetensors::write_safetensors(bad + opt_file, renamed);
  const auto msg = test::error_of([&] { train::train(part, tiny_data(), bad, true); });
  EXPECT_NE(msg.find("tensor 'nope" + moved + "' belongs to no parameter of this model"),
            std::string::npos)
      << msg;
  // A checkpoint of the older random streams (its state.json has no 'streams', as before them)
  // would resume into a run that matches no uninterrupted one: refused, naming the file.
  safetensors::write_safetensors(bad + opt_file, opt);
  std::ofstream(bad + "/ckpt-6/state.json") << R"({"step": 6})";
  const auto old = test::error_of([&] { train::train(part, tiny_data(), bad, true); });
  EXPECT_NE(old.find("ckpt-6/state.json: was written by a build with other random streams"),
            std::string::npos)
      << old;
}

// Label balance against its closed form: at balance a, grasp type c is drawn with probability
// n_c^(1-a) / sum_d n_d^(1-a) (n_c hands, each weighing n_c^-a), counted over many draws.
TEST(Training, ClassBalanceDrawsEachGraspTypeAtItsClosedFormShare) {
  std::vector<int> ids;
  const std::map<int, int> n = {{3, 60}, {9, 30}, {22, 10}};
  for (int k = 0; k < 60; ++k)  // interleaved, so a share is not an accident of positions
    for (const auto& [c, m] : n)
      if (k < m) ids.push_back(c);
  for (const double a : {0.0, 0.5, 1.0}) {
    const auto cdf = train::class_balance_cdf(ids, a);
    ASSERT_EQ(cdf.size(), ids.size());
    double z = 0;
    for (const auto& [c, m] : n) z += std::pow(m, 1 - a);
    EXPECT_NEAR(cdf.back(), z, 1e-9 * z);
    Rng rng(5, 0);
    std::map<int, int> drawn;
    const int draws = 200000;
    for (int k = 0; k < draws; ++k) {
      const auto i = train::draw_weighted(cdf, rng);
      ASSERT_GE(i, 0);
      ASSERT_LT(i, static_cast<int64_t>(ids.size()));
      ++drawn[ids[static_cast<size_t>(i)]];
    }
    for (const auto& [c, m] : n) {
      const double p = std::pow(m, 1 - a) / z, sd = std::sqrt(p * (1 - p) / draws);
      EXPECT_NEAR(drawn[c] / static_cast<double>(draws), p, 5 * sd) << "type " << c << " a " << a;
    }
  }
  // Equal weights pick the hand Rng::integer picks from the same stream (at weight 1 the sums
  // are exact integers): on a dataset whose types are even, balancing draws the indices an
  // unbalanced run draws.
  const auto flat = train::class_balance_cdf(std::vector<int>(37, 4), 0.0);
  Rng r1(11, 2), r2(11, 2);
  for (int k = 0; k < 10000; ++k) ASSERT_EQ(train::draw_weighted(flat, r1), r2.integer(37));
  EXPECT_THROW(train::draw_weighted({}, r1), Error);
}

// The loader draws with it: on the tiny dataset (uneven types) a balanced run trains other
// weights than an unbalanced one, and repeats itself exactly; with one part per step and with
// two (accumulate 2: two blocks, each its own weights).
TEST(Training, ClassBalanceChangesTheHandsTheLoaderDraws) {
  const auto ds = data::Dataset(tiny_data(), "train");
  std::map<int, int> types;
  for (int64_t i = 0; i < ds.size(); ++i) ++types[ds.class_id(i)];
  ASSERT_GE(types.size(), 2u);
  int lo = static_cast<int>(ds.size()), hi = 0;
  for (const auto& [c, m] : types) lo = std::min(lo, m), hi = std::max(hi, m);
  ASSERT_LT(lo, hi) << "the tiny dataset's grasp types must be uneven for this test";
  for (const int64_t parts : {1, 2}) {
    auto weights = [&](double balance, const std::string& name) {
      auto cfg = tiny_train(model::Method::Flow, 3);
      cfg.class_balance = balance;
      cfg.accumulate = parts;
      const auto dir = tmpdir(name);
      sfs::remove_all(dir);
      train::train(cfg, tiny_data(), dir, true);
      return model::load_model(dir + "/model")->perception->named_parameters();
    };
    const auto p = std::to_string(parts);
    const auto a = weights(1.0, "balance_a" + p), b = weights(1.0, "balance_b" + p),
               u = weights(0.0, "uniform" + p);
    bool differs = false;
    for (const auto& kv : a) {
      EXPECT_TRUE(torch::equal(kv.value(), b[kv.key()])) << kv.key() << ", parts " << parts;
      differs = differs || !torch::equal(kv.value(), u[kv.key()]);
    }
    EXPECT_TRUE(differs) << "parts " << parts;
  }
}

TEST(Training, ConfigErrorsNameTheField) {
  EXPECT_THROW(train::TrainConfig::from_json({{"stepz", 3}}, "cfg.json"), Error);
  try {
    train::TrainConfig::from_json({{"model", {{"dit", {{"heads", 5}}}}}}, "cfg.json");
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("dit"), std::string::npos) << e.what();
  }
  EXPECT_THROW(train::TrainConfig::from_json({{"lr", "fast"}}, "cfg.json"), Error);
  // Sizes and numbers a run could not survive are refused while parsing, naming the field and
  // the limit, before any folder or allocation exists.
  auto err = [](const nlohmann::json& j) {
    return test::error_of([&] { train::TrainConfig::from_json(j, "cfg.json"); });
  };
  EXPECT_EQ(err({{"batch", 1e9}}),
            "cfg.json: batch must be at most 65536 and grasps_per_item at most 4096, got "
            "1000000000 and 4");
  EXPECT_NE(err({{"grasps_per_item", 10000000}}).find("grasps_per_item at most 4096"),
            std::string::npos);
  EXPECT_EQ(err({{"batch", 4096}, {"grasps_per_item", 4096}}),
            "cfg.json: batch x grasps_per_item = 16777216 grasp rows per step, above the limit "
            "of 1048576");
  EXPECT_NE(err({{"lr", 1e300}}).find("cfg.json: field 'lr' must be in [0, 1e+06], got 1e+300"),
            std::string::npos);
  EXPECT_EQ(err({{"steps", 2.5}}), "cfg.json: field 'steps' must be an integer, got 2.5");
  // The parts of a step must split the batch evenly (train() checks world x accumulate).
  EXPECT_EQ(err({{"batch", 32}, {"accumulate", 3}}),
            "cfg.json: field 'accumulate' must be in [1, 65536] and divide batch (32), got 3");
  EXPECT_NE(err({{"accumulate", 0}}).find("field 'accumulate'"), std::string::npos);
  EXPECT_EQ(err({{"seed", -1}}), "cfg.json: field 'seed' must be a non-negative integer, got -1");
  EXPECT_EQ(err({{"hand_drop", 1.0}}), "cfg.json: field 'hand_drop' must be in [0, 1)");
  EXPECT_NE(err({{"hand_drop", 0.3}, {"model", {{"variant", "hand-only"}}}})
                .find("field 'hand_drop' needs a variant with an image"),
            std::string::npos);
  EXPECT_NE(err({{"hand_drop", 0.3},
                 {"model", {{"variant", "contact-oracle"}, {"oracle_conditioning", "paper"}}}})
                .find("field 'hand_drop' needs a variant with an image"),
            std::string::npos);
  EXPECT_EQ(train::TrainConfig::from_json({{"hand_drop", 0.3}}, "c").to_json()["hand_drop"], 0.3);
  EXPECT_EQ(err({{"class_balance", 1.5}}),
            "cfg.json: field 'class_balance' must be in [0, 1], got 1.5");
  EXPECT_EQ(train::TrainConfig::from_json({{"class_balance", 0.5}}, "c").to_json()["class_balance"],
            0.5);
  EXPECT_EQ(test::error_of([] {
              model::ModelConfig::from_json({{"method", "flwo"}}, "m.json");
            }),
            "m.json: field 'method': unknown method 'flwo' (expected flow or diffusion)");
  EXPECT_THROW(model::ModelConfig::from_json({{"variant", "image-only"}}, "cfg.json"), Error);
  EXPECT_THROW(model::ModelConfig::from_json({{"t_schedule", "cubic"}}, "cfg.json"), Error);
  EXPECT_EQ(
      model::ModelConfig::from_json({{"t_schedule", "logit-normal"}}, "c").to_json()["t_schedule"],
      "logit-normal");
  // Every model key survives a to_json -> from_json round trip (the artifact's config.json).
  model::ModelConfig mc;
  mc.method = model::Method::Diffusion;
  mc.perception.variant = model::Variant::ContactOracle;
  mc.perception.backbone = {"dinov2", 224, "/models/dinov2-small", {1, 2}};
  mc.t_schedule = "logit-normal";
  mc.dit = model::DiTOptions::base();
  mc.score.alpha_q = 3;
  const auto back = model::ModelConfig::from_json(mc.to_json(), "roundtrip");
  EXPECT_EQ(back.to_json(), model::ModelConfig::from_json(back.to_json(), "again").to_json());
  EXPECT_EQ(back.perception.backbone.path, "/models/dinov2-small");
  EXPECT_EQ(back.perception.backbone.kind, "dinov2");
  EXPECT_EQ(back.dit.dim, 384);
  EXPECT_EQ(back.t_schedule, "logit-normal");
  EXPECT_EQ(back.score.alpha_q, 3);
  EXPECT_EQ(back.method, model::Method::Diffusion);
  // Learning-rate schedule: warm-up then cosine to lr_min.
  train::TrainConfig c;
  c.steps = 100;
  c.warmup = 10;
  EXPECT_NEAR(train::learning_rate(c, 0), c.lr / 10, 1e-12);
  EXPECT_NEAR(train::learning_rate(c, 9), c.lr, 1e-12);
  EXPECT_NEAR(train::learning_rate(c, 100), c.lr_min, 1e-12);
  EXPECT_NEAR(train::learning_rate(c, 55), 0.5 * (c.lr + c.lr_min), 1e-12);
}

}  // namespace
}  // namespace hgf
