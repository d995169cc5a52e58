// safetensors, the networks, the two probability paths and the trainer. Paths are checked
// against finite differences and endpoint identities, scores against finite differences of the
// log densities, training by its effect (losses fall, overfitting one hand, exact resume).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/error.hpp"
#include "core/safetensors.hpp"
#include "data/synth.hpp"
#include "generative/paths.hpp"
#include "geometry/igso3.hpp"
#include "geometry/so3.hpp"
#include "model/grasp_model.hpp"
#include "support/helpers.hpp"
#include "support/scratch.hpp"
#include "train/trainer.hpp"

namespace hgf {
namespace {

namespace sfs = std::filesystem;

std::string tmpdir(const std::string& name) {
  return test::scratch_dir("model", name);
}

safetensors::File small_file() {
  safetensors::File f;
  f.tensors["a"] = model::to_safetensor(torch::arange(6, torch::kFloat).reshape({2, 3}));
  f.tensors["b.c"] = model::to_safetensor(torch::tensor({1.5, -2.0}, torch::kDouble));
  f.metadata["k"] = "v";
  return f;
}

// Builds a file from a raw header and buffer (for malformed cases).
std::string raw(const std::string& header, const std::string& buffer) {
  std::string out(8, '\0');
  for (int i = 0; i < 8; ++i)
    out[static_cast<size_t>(i)] = static_cast<char>((header.size() >> (8 * i)) & 0xff);
  return out + header + buffer;
}

void expect_error(const std::string& bytes, const std::string& fragment) {
  try {
    safetensors::parse_safetensors(bytes, "w.safetensors");
    ADD_FAILURE() << "accepted; expected an error containing '" << fragment << "'";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("w.safetensors"), std::string::npos) << e.what();
  }
}

TEST(Safetensors, RoundTripAndEveryMalformationIsNamed) {
  const auto f = small_file();
  const auto bytes = safetensors::to_bytes(f);
  const auto g = safetensors::parse_safetensors(bytes, "x");
  ASSERT_EQ(g.tensors.size(), 2u);
  EXPECT_EQ(g.metadata.at("k"), "v");
  EXPECT_TRUE(torch::equal(model::from_safetensor(g.tensors.at("a"), "x"),
                           torch::arange(6, torch::kFloat).reshape({2, 3})));
  EXPECT_EQ(g.tensors.at("b.c").bytes, f.tensors.at("b.c").bytes);
  EXPECT_EQ((8 + bytes.size()) % 8, 0u);  // header padded: the buffer is 8-byte aligned

  const std::string buf16(16, '\0');
  auto T = [](const std::string& name, const char* dt, const std::string& shape, int b, int e) {
    return "\"" + name + "\":{\"dtype\":\"" + dt + "\",\"shape\":" + shape + ",\"data_offsets\":[" +
           std::to_string(b) + "," + std::to_string(e) + "]}";
  };
  expect_error(bytes.substr(0, bytes.size() - 3), "tensor");  // truncated buffer
  expect_error(bytes.substr(0, 5), "shorter than the 8-byte");
  expect_error(bytes.substr(0, 40), "does not fit");
  expect_error(
      raw("{" + T("x", "F32", "[4]", 0, 16) + "," + T("x", "F32", "[4]", 0, 16) + "}", buf16),
      "duplicate tensor name 'x'");
  expect_error(
      raw("{" + T("x", "F32", "[2]", 0, 8) + "," + T("y", "F32", "[3]", 4, 16) + "}", buf16),
      "overlaps");
  expect_error(
      raw("{" + T("x", "F32", "[2]", 0, 8) + "," + T("y", "F32", "[1]", 12, 16) + "}", buf16),
      "hole");
  expect_error(raw("{" + T("x", "F32", "[3]", 0, 16) + "}", buf16),
               "tensor 'x'");  // shape x size != span
  expect_error(raw("{" + T("x", "Q8", "[16]", 0, 16) + "}", buf16), "unsupported dtype 'Q8'");
  expect_error(raw("{" + T("x", "F32", "[2]", 0, 8) + "}", buf16), "not covered");
  expect_error(raw("{" + T("x", "F32", "[-4]", 0, 16) + "}", buf16), "non-negative");
  expect_error(raw("{\"x\": 3", buf16), "not valid JSON");
  expect_error(raw("[1,2]   ", buf16), "not a JSON object");
  std::string huge(8, '\0');
  huge[6] = 0x40;  // 2^54 bytes of header
  expect_error(huge + "{}", "100 MB");
  // Bit flips anywhere in the header are caught (one by one).
  int caught = 0, total = 0;
  for (size_t i = 8; i < 8 + 40; ++i) {
    std::string b = bytes;
    b[i] = static_cast<char>(b[i] ^ 0x10);
    ++total;
    try {
      const auto h = safetensors::parse_safetensors(b, "x");
      caught += h.tensors.size() != 2 || h.metadata.size() != 1;
    } catch (const Error&) {
      ++caught;
    }
  }
  EXPECT_GE(caught, total * 3 / 4);
}

model::ModelConfig tiny_config(model::Variant v, model::Method m = model::Method::Flow) {
  model::ModelConfig c;
  c.method = m;
  c.perception.variant = v;
  c.perception.dim = 32;
  c.perception.heads = 4;
  c.perception.backbone.image_size = 32;
  c.perception.backbone.channels = {8, 16};
  c.dit.dim = 32;
  c.dit.depth = 2;
  c.dit.heads = 4;
  return model::ModelConfig::from_json(c.to_json(), "tiny");
}

TEST(Networks, ShapesForEveryVariantAndZeroInitialisedDiT) {
  torch::manual_seed(0);
  const int64_t B = 3;
  for (auto v : {model::Variant::HandOnly, model::Variant::Image, model::Variant::ImageCodebook,
                 model::Variant::ContactOracle}) {
    SCOPED_TRACE(model::variant_name(v));
    model::GraspModel m(tiny_config(v));
    const auto out = m->perception->forward(torch::randn({B, 55}), torch::randn({B, 3, 48, 48}),
                                            torch::rand({B, 778}));
    EXPECT_EQ(out.y.sizes(), (std::vector<int64_t>{B, 32}));
    EXPECT_EQ(out.contact_logits.sizes(), (std::vector<int64_t>{B, 778}));
    EXPECT_EQ(out.class_logits.sizes(), (std::vector<int64_t>{B, 33}));
    const bool cb = v == model::Variant::ImageCodebook || v == model::Variant::ContactOracle;
    EXPECT_EQ(out.gamma.defined(), cb);
    if (cb) {
      EXPECT_EQ(out.gamma.sizes(), out.y.sizes());
    }
    const auto R = so3::random({B}, torch::TensorOptions().dtype(torch::kFloat));
    const auto d = m->dit->forward(torch::randn({B, 3}), R, torch::rand({B}), out.y, out.gamma,
                                   torch::tensor({true, false, true}));
    EXPECT_EQ(d.trans.sizes(), (std::vector<int64_t>{B, 3}));
    EXPECT_EQ(d.rot.sizes(), (std::vector<int64_t>{B, 3}));
    // adaLN-Zero: the output layer starts at exactly zero.
    EXPECT_EQ(d.trans.abs().max().item<float>(), 0.f);
    EXPECT_EQ(d.rot.abs().max().item<float>(), 0.f);
  }
  model::GraspModel m(tiny_config(model::Variant::ContactOracle));
  EXPECT_THROW(m->perception->forward(torch::randn({2, 55}), torch::randn({2, 3, 32, 32})),
               Error);  // no contacts
  EXPECT_THROW(m->perception->forward(torch::randn({2, 54}), torch::randn({2, 3, 32, 32}),
                                      torch::rand({2, 778})),
               Error);
}

TEST(Networks, PerceptionGradientsAreSaneBehindTransposes) {
  // Regression: the fused GELU backward of LibTorch 1.13 produced ~1e30 gradients here.
  torch::manual_seed(0);
  model::GraspModel m(tiny_config(model::Variant::ImageCodebook));
  const auto out = m->perception->forward(torch::randn({8, 55}), torch::randn({8, 3, 32, 32}));
  torch::nn::functional::cross_entropy(out.class_logits, torch::zeros({8}, torch::kLong))
      .backward();
  for (const auto& kv : m->perception->named_parameters())
    if (kv.value().grad().defined()) {
      EXPECT_LT(kv.value().grad().abs().max().item<double>(), 100.0) << kv.key();
    }
  // Gelu matches the exact definition x Φ(x), by value and by finite-difference gradient.
  auto x = torch::linspace(-4, 4, 41, torch::kDouble).requires_grad_(true);
  model::Gelu g;
  const auto y = g->forward(x);
  EXPECT_LT((y - x * 0.5 * (1 + torch::erf(x / std::sqrt(2.0)))).abs().max().item<double>(), 1e-12);
  y.sum().backward();
  const auto h = 1e-6;
  const auto fd = (g->forward(x.detach() + h) - g->forward(x.detach() - h)) / (2 * h);
  EXPECT_LT((x.grad() - fd).abs().max().item<double>(), 1e-6);
}

TEST(Paths, FlowPathHitsItsEndpointsWithTheBodyVelocityOmega) {
  const auto opts = torch::TensorOptions().dtype(torch::kDouble);
  auto gen = at::detail::createCPUGenerator(3);
  const int64_t B = 64;
  const auto x0 = generative::sample_prior(B, {}, opts, gen);
  const auto p1 = torch::randn({B, 3}, gen, opts);
  const auto R1 = so3::random({B}, opts, gen);
  const auto s0 = generative::flow_path(x0, p1, R1, torch::zeros({B}, opts));
  const auto s1 = generative::flow_path(x0, p1, R1, torch::ones({B}, opts));
  EXPECT_LT((s0.R_t - x0.R0).abs().max().item<double>(), 1e-12);
  EXPECT_LT((s1.R_t - R1).abs().max().item<double>(), 1e-9);
  EXPECT_LT((s0.p_t - x0.p0).abs().max().item<double>(), 1e-12);
  EXPECT_LT((s1.p_t - p1).abs().max().item<double>(), 1e-12);
  // Body velocity by central differences: Log(R_{t-h}ᵀ R_{t+h}) / 2h.
  const auto t = torch::rand({B}, gen, opts) * 0.8 + 0.1;
  const double h = 1e-6;
  const auto a = generative::flow_path(x0, p1, R1, t - h),
             b = generative::flow_path(x0, p1, R1, t + h);
  const auto w_fd = so3::rminus(b.R_t, a.R_t) / (2 * h);
  const auto s = generative::flow_path(x0, p1, R1, t);
  EXPECT_LT((w_fd - s.omega).abs().max().item<double>(), 1e-6);
  EXPECT_LT(((b.p_t - a.p_t) / (2 * h) - s.dp).abs().max().item<double>(), 1e-6);
}

TEST(Paths, ScoreTargetsAreFiniteDifferencesOfTheLogDensities) {
  const auto opts = torch::TensorOptions().dtype(torch::kDouble);
  auto gen = at::detail::createCPUGenerator(5);
  const int64_t B = 32;
  const auto p = torch::randn({B, 3}, gen, opts);
  const auto R = so3::random({B}, opts, gen);
  const auto t = torch::rand({B}, gen, opts) * 0.9 + 0.05;
  generative::ScoreOptions o;
  const auto s = generative::score_perturb(p, R, t, o, gen);
  // Translation: log N(p_t; p, σ² I) differentiated numerically.
  const double h = 1e-6;
  const auto sig2 = (o.alpha_p * t).unsqueeze(1);
  auto logn = [&](const torch::Tensor& x) { return -(x - p).pow(2).sum(1, true) / (2 * sig2); };
  for (int k = 0; k < 3; ++k) {
    auto e = torch::zeros({B, 3}, opts);
    e.select(1, k).fill_(h);
    const auto fd = (logn(s.p_t + e) - logn(s.p_t - e)) / (2 * h);
    EXPECT_LT((fd.squeeze(1) - s.score_p.select(1, k)).abs().max().item<double>(), 1e-5);
  }
  // Rotation: d/dδ log f(Log(Rᵀ R_t Exp(δ)); ε) by central differences in the body frame.
  const auto eps = 0.5 * o.alpha_q * t;
  auto logf = [&](const torch::Tensor& Rt) {
    return igso3::density(so3::angle(so3::compose(so3::inverse(R), Rt)), eps).log();
  };
  for (int k = 0; k < 3; ++k) {
    auto d = torch::zeros({B, 3}, opts);
    d.select(1, k).fill_(1e-5);
    const auto fd = (logf(so3::rplus(s.R_t, d)) - logf(so3::rplus(s.R_t, -d))) / 2e-5;
    EXPECT_LT((fd - s.score_r.select(1, k)).abs().max().item<double>(),
              2e-3 * (1 + s.score_r.abs().max().item<double>()));
  }
  EXPECT_LT((s.target_p - s.score_p * s.sigma_p.unsqueeze(1)).abs().max().item<double>(), 1e-9);
  EXPECT_LT((s.target_r - s.score_r * (2 * eps).sqrt().unsqueeze(1)).abs().max().item<double>(),
            1e-9);
}

// A small synthetic dataset shared by the training tests.
const std::string& tiny_data() {
  static const std::string dir = [] {
    const auto d = tmpdir("data");
    data::SynthOptions o;
    o.crop_size = 32;
    o.antipodal.num_points = 120;
    o.antipodal.approaches = 8;
    data::SynthRunOptions r;
    r.samples = 24;
    r.seed = 1;
    r.quiet = true;
    data::run_synth(d, o, r);
    return d;
  }();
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
  for (auto method : {model::Method::Flow, model::Method::Diffusion}) {
    SCOPED_TRACE(model::method_name(method));
    torch::manual_seed(1);
    const data::Dataset ds(tiny_data(), "train");
    auto cfg = tiny_train(method, 80);
    cfg.cond_drop = 0;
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

TEST(Training, ConfigErrorsNameTheField) {
  EXPECT_THROW(train::TrainConfig::from_json({{"stepz", 3}}, "cfg.json"), Error);
  try {
    train::TrainConfig::from_json({{"model", {{"dit", {{"heads", 5}}}}}}, "cfg.json");
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("dit"), std::string::npos) << e.what();
  }
  EXPECT_THROW(train::TrainConfig::from_json({{"lr", "fast"}}, "cfg.json"), Error);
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
