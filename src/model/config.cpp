#include "model/config.hpp"

#include "core/error.hpp"
#include "core/json_io.hpp"
#include "core/limits.hpp"
#include "core/names.hpp"

namespace hgf::model {

namespace {
constexpr NameTable<Variant, 4> kVariants = {{{"hand-only", Variant::HandOnly},
                                              {"image", Variant::Image},
                                              {"image+codebook", Variant::ImageCodebook},
                                              {"contact-oracle", Variant::ContactOracle}}};
// flow is HOGraspFlow, diffusion HOGraspDiff.
constexpr NameTable<Method, 2> kMethods = {
    {{"flow", Method::Flow}, {"diffusion", Method::Diffusion}}};
}  // namespace

Variant parse_variant(const std::string& s, const std::string& where) {
  return parse_name(s, kVariants, where, "variant");
}
std::string variant_name(Variant v) {
  return name_of(v, kVariants);
}

DiTOptions DiTOptions::small() {
  return {};
}
DiTOptions DiTOptions::base() {
  DiTOptions o;
  o.dim = 384;
  o.depth = 8;
  o.heads = 6;
  return o;
}

Method parse_method(const std::string& s, const std::string& where) {
  return parse_name(s, kMethods, where, "method");
}
std::string method_name(Method m) {
  return name_of(m, kMethods);
}

nlohmann::json ModelConfig::to_json() const {
  const auto& p = perception;
  return {{"method", method_name(method)},
          {"variant", variant_name(p.variant)},
          {"dim", p.dim},
          {"fusion_heads", p.heads},
          {"taxonomy_head", p.taxonomy_head},
          {"oracle_conditioning", p.oracle_conditioning},
          {"backbone",
           {{"kind", p.backbone.kind},
            {"image_size", p.backbone.image_size},
            {"channels", p.backbone.channels},
            {"norm", p.backbone.norm},
            {"path", p.backbone.path}}},
          {"dit",
           {{"dim", dit.dim},
            {"depth", dit.depth},
            {"heads", dit.heads},
            {"mlp_ratio", dit.mlp_ratio}}},
          {"prior", {{"sigma_p", prior.sigma_p}, {"rot_eps", prior.rot_eps}}},
          {"t_schedule", t_schedule},
          {"flow", {{"coupling", generative::coupling_name(flow.coupling)}}},
          {"score",
           {{"alpha_p", score.alpha_p},
            {"alpha_q", score.alpha_q},
            {"t_min", score.t_min},
            {"target", generative::score_target_name(score.target)},
            {"coupling", generative::coupling_name(score.coupling)},
            {"t_schedule", generative::score_times_name(score.t_schedule)}}}};
}

ModelConfig ModelConfig::from_json(const nlohmann::json& j, const std::string& where) {
  JsonFields f(j, where, "model config");
  ModelConfig c;
  std::string method = "flow", variant = "image+codebook";
  f.get("method", method).get("variant", variant);
  c.method = parse_method(method, where + ": field 'method'");
  c.perception.variant = parse_variant(variant, where + ": field 'variant'");
  f.get("dim", c.perception.dim).get("fusion_heads", c.perception.heads);
  // Absent in model folders written before these switches existed: their networks are the
  // linear head and the image-keeping oracle, which are the struct's defaults (docs/training.md).
  f.get("taxonomy_head", c.perception.taxonomy_head)
      .get("oracle_conditioning", c.perception.oracle_conditioning);
  check(c.perception.taxonomy_head == "mlp" || c.perception.taxonomy_head == "linear", where,
        "field 'taxonomy_head' must be mlp or linear");
  check(c.perception.oracle_conditioning == "paper" || c.perception.oracle_conditioning == "image",
        where, "field 'oracle_conditioning' must be paper or image");
  f.get("t_schedule", c.t_schedule);
  check(c.t_schedule == "uniform" || c.t_schedule == "logit-normal", where,
        "field 't_schedule' must be uniform or logit-normal");
  if (f.has("backbone")) {
    auto b = f.child("backbone");
    auto& bb = c.perception.backbone;
    b.get("kind", bb.kind).get("image_size", bb.image_size).get("channels", bb.channels);
    b.get("path", bb.path).get("norm", bb.norm).finish();
  }
  if (f.has("dit")) {
    auto b = f.child("dit");
    std::string preset;
    b.get("preset", preset);
    if (preset == "base")
      c.dit = DiTOptions::base();
    else
      check(preset.empty() || preset == "small", where, "field 'dit.preset' must be small or base");
    b.get("dim", c.dit.dim).get("depth", c.dit.depth).get("heads", c.dit.heads);
    b.get("mlp_ratio", c.dit.mlp_ratio).finish();
  }
  if (f.has("prior"))
    f.child("prior").get("sigma_p", c.prior.sigma_p).get("rot_eps", c.prior.rot_eps).finish();
  // "target", "coupling" and "t_schedule" are absent in model folders written before those
  // HOGraspDiff switches existed; those models were trained scaled, decoupled and on uniform
  // times, the defaults.
  if (f.has("score")) {
    std::string target = "scaled", coupling = "decoupled", times = "uniform";
    f.child("score")
        .get("alpha_p", c.score.alpha_p)
        .get("alpha_q", c.score.alpha_q)
        .get("t_min", c.score.t_min)
        .get("target", target)
        .get("coupling", coupling)
        .get("t_schedule", times)
        .finish();
    c.score.target = generative::parse_score_target(target, where + ": field 'score.target'");
    c.score.coupling = generative::parse_coupling(coupling, where + ": field 'score.coupling'");
    c.score.t_schedule = generative::parse_score_times(times, where + ": field 'score.t_schedule'");
  }
  if (f.has("flow")) {
    std::string coupling = "decoupled";
    f.child("flow").get("coupling", coupling).finish();
    c.flow.coupling = generative::parse_coupling(coupling, where + ": field 'flow.coupling'");
  }
  f.finish();
  // Bounds keep a corrupt config from asking for absurd allocations when the model is built.
  check(c.perception.heads >= 1 && c.perception.heads <= 64, where,
        "field 'fusion_heads' must be in 1..64");
  check(c.perception.dim > 0 && c.perception.dim <= 4096 &&
            c.perception.dim % c.perception.heads == 0,
        where, "field 'dim' must be a positive multiple of 'fusion_heads', at most 4096");
  check(c.dit.heads >= 1 && c.dit.heads <= 64 && c.dit.dim > 0 && c.dit.dim <= 4096 &&
            c.dit.dim % c.dit.heads == 0 && c.dit.depth >= 1 && c.dit.depth <= 64 &&
            c.dit.mlp_ratio >= 1 && c.dit.mlp_ratio <= 16,
        where,
        "field 'dit': dim (<= 4096) must be a positive multiple of heads (1..64), depth in 1..64, "
        "mlp_ratio in 1..16");
  const auto& ch = c.perception.backbone.channels;
  check(!ch.empty() && ch.size() <= 8, where, "field 'backbone.channels' must list 1..8 stages");
  for (const auto w : ch)
    check(w >= 1 && w <= 4096, where, "field 'backbone.channels': each width must be in 1..4096");
  check(c.perception.backbone.kind == "small-cnn" || c.perception.backbone.kind == "dinov2", where,
        "field 'backbone.kind' must be small-cnn or dinov2");
  check(c.perception.backbone.norm == "none" || c.perception.backbone.norm == "group", where,
        "field 'backbone.norm' must be none or group");
  // DINOv2's tokens are its own LayerNorm's output: a "group" there would describe a layer that
  // does not exist.
  check(c.perception.backbone.norm == "none" || c.perception.backbone.kind == "small-cnn", where,
        "field 'backbone.norm' is the small CNN's: kind '" + c.perception.backbone.kind +
            "' takes none");
  check(c.perception.backbone.image_size >= 16 && c.perception.backbone.image_size <= 1024, where,
        "field 'backbone.image_size' must be in 16..1024");
  // Upper bounds: beyond them the prior or the noise leaves the range the networks' normalised
  // inputs and IGSO(3) (ε ≤ 50) are built for, and training fails later with a NaN loss or a
  // sampler error that names neither field.
  // rot_eps > 0 is an IGSO(3) concentration, so in igso3's range [1e-5, 50] (geometry/igso3.hpp;
  // not included: this file stays torch-free).
  check(c.prior.sigma_p > 0 && c.prior.sigma_p <= 100 &&
            (c.prior.rot_eps == 0 || (c.prior.rot_eps >= 1e-5 && c.prior.rot_eps <= 50)),
        where, "field 'prior': 0 < sigma_p <= 100, rot_eps 0 (uniform) or in [1e-5, 50]");
  check(c.score.alpha_p > 0 && c.score.alpha_p <= 100 && c.score.alpha_q > 0 &&
            c.score.alpha_q <= 100 && c.score.t_min > 0 && c.score.t_min < 1,
        where, "field 'score': 0 < alpha_p <= 100, 0 < alpha_q <= 100 and 0 < t_min < 1");
  c.dit.cond_dim = c.perception.dim;
  // Each size is bounded above; their product must be too. A lower bound on the parameter count
  // from the dominant terms: per DiT block QKV + projection (4 d²), the MLP (2 r d²) and the
  // adaLN modulation (6 d · cond); the fusion attention (4 dim²); the CNN's 3×3 convolutions.
  {
    const double d = static_cast<double>(c.dit.dim), depth = static_cast<double>(c.dit.depth),
                 r = static_cast<double>(c.dit.mlp_ratio),
                 pd = static_cast<double>(c.perception.dim);
    double params = depth * ((4 + 2 * r) * d * d + 6 * d * pd) + 4 * pd * pd;
    double cin = 3;
    if (c.perception.backbone.kind == "small-cnn")
      for (const auto w : ch) {
        params += 9 * cin * static_cast<double>(w);
        cin = static_cast<double>(w);
      }
    check(params <= static_cast<double>(limits::kMaxModelParameters), where,
          "fields 'dit' and 'dim' describe a model of at least " +
              std::to_string(static_cast<int64_t>(params)) + " parameters (" +
              limits::format_bytes(4 * params) + " of float32), above the limit of " +
              std::to_string(limits::kMaxModelParameters) + " (docs/robustness.md, \"Limits\")");
  }
  c.dit.use_gamma = c.perception.variant == Variant::ImageCodebook ||
                    c.perception.variant == Variant::ContactOracle;
  return c;
}

}  // namespace hgf::model
