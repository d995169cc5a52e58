#include "model/config.hpp"

#include <set>

#include "core/error.hpp"
#include "core/json_get.hpp"

namespace hgf::model {

Variant parse_variant(const std::string& s) {
  if (s == "hand-only") return Variant::HandOnly;
  if (s == "image") return Variant::Image;
  if (s == "image+codebook") return Variant::ImageCodebook;
  if (s == "contact-oracle") return Variant::ContactOracle;
  throw Error("variant '" + s + "': expected hand-only, image, image+codebook or contact-oracle");
}

std::string variant_name(Variant v) {
  switch (v) {
    case Variant::HandOnly:
      return "hand-only";
    case Variant::Image:
      return "image";
    case Variant::ImageCodebook:
      return "image+codebook";
    case Variant::ContactOracle:
      return "contact-oracle";
  }
  return "?";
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

Method parse_method(const std::string& s) {
  if (s == "flow") return Method::Flow;
  if (s == "diffusion") return Method::Diffusion;
  throw Error("method '" + s + "': expected flow (HOGraspFlow) or diffusion (HOGraspDiff)");
}
std::string method_name(Method m) {
  return m == Method::Flow ? "flow" : "diffusion";
}

nlohmann::json ModelConfig::to_json() const {
  const auto& p = perception;
  return {
      {"method", method_name(method)},
      {"variant", variant_name(p.variant)},
      {"dim", p.dim},
      {"fusion_heads", p.heads},
      {"backbone",
       {{"kind", p.backbone.kind},
        {"image_size", p.backbone.image_size},
        {"channels", p.backbone.channels},
        {"path", p.backbone.path}}},
      {"dit",
       {{"dim", dit.dim},
        {"depth", dit.depth},
        {"heads", dit.heads},
        {"mlp_ratio", dit.mlp_ratio}}},
      {"prior", {{"sigma_p", prior.sigma_p}, {"rot_eps", prior.rot_eps}}},
      {"t_schedule", t_schedule},
      {"score", {{"alpha_p", score.alpha_p}, {"alpha_q", score.alpha_q}, {"t_min", score.t_min}}}};
}

namespace {
// Reads j[key] into v if present, checking its type; records the key as known.
template <class T>
void get(const nlohmann::json& j, const std::string& key, T& v, const std::string& where,
         std::set<std::string>& known) {
  known.insert(key);
  json_get(j, key, v, where);
}
void no_unknown(const nlohmann::json& j, const std::set<std::string>& known,
                const std::string& where, const std::string& prefix) {
  for (const auto& [k, v] : j.items())
    if (!known.count(k)) throw Error(where + ": unknown field '" + prefix + k + "'");
}
}  // namespace

ModelConfig ModelConfig::from_json(const nlohmann::json& j, const std::string& where) {
  check(j.is_object(), where, "model config must be a JSON object");
  ModelConfig c;
  std::set<std::string> known;
  std::string method = "flow", variant = "image+codebook";
  get(j, "method", method, where, known);
  get(j, "variant", variant, where, known);
  c.method = parse_method(method);
  c.perception.variant = parse_variant(variant);
  get(j, "dim", c.perception.dim, where, known);
  get(j, "fusion_heads", c.perception.heads, where, known);
  get(j, "t_schedule", c.t_schedule, where, known);
  check(c.t_schedule == "uniform" || c.t_schedule == "logit-normal", where,
        "field 't_schedule' must be uniform or logit-normal");
  auto sub = [&](const std::string& key, auto&& fn) {
    known.insert(key);
    if (!j.contains(key)) return;
    check(j[key].is_object(), where, "field '" + key + "' must be an object");
    std::set<std::string> k2;
    fn(j[key], k2);
    no_unknown(j[key], k2, where, key + ".");
  };
  sub("backbone", [&](const nlohmann::json& b, std::set<std::string>& k) {
    get(b, "kind", c.perception.backbone.kind, where, k);
    get(b, "image_size", c.perception.backbone.image_size, where, k);
    get(b, "channels", c.perception.backbone.channels, where, k);
    get(b, "path", c.perception.backbone.path, where, k);
  });
  sub("dit", [&](const nlohmann::json& b, std::set<std::string>& k) {
    std::string preset;
    get(b, "preset", preset, where, k);
    if (preset == "base")
      c.dit = DiTOptions::base();
    else
      check(preset.empty() || preset == "small", where, "field 'dit.preset' must be small or base");
    get(b, "dim", c.dit.dim, where, k);
    get(b, "depth", c.dit.depth, where, k);
    get(b, "heads", c.dit.heads, where, k);
    get(b, "mlp_ratio", c.dit.mlp_ratio, where, k);
  });
  sub("prior", [&](const nlohmann::json& b, std::set<std::string>& k) {
    get(b, "sigma_p", c.prior.sigma_p, where, k);
    get(b, "rot_eps", c.prior.rot_eps, where, k);
  });
  sub("score", [&](const nlohmann::json& b, std::set<std::string>& k) {
    get(b, "alpha_p", c.score.alpha_p, where, k);
    get(b, "alpha_q", c.score.alpha_q, where, k);
    get(b, "t_min", c.score.t_min, where, k);
  });
  no_unknown(j, known, where, "");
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
  check(c.perception.backbone.image_size >= 16 && c.perception.backbone.image_size <= 1024, where,
        "field 'backbone.image_size' must be in 16..1024");
  check(c.prior.sigma_p > 0 && c.prior.rot_eps >= 0, where,
        "field 'prior': sigma_p > 0, rot_eps >= 0");
  check(c.score.alpha_p > 0 && c.score.alpha_q > 0 && c.score.t_min > 0 && c.score.t_min < 1, where,
        "field 'score': alpha_p, alpha_q > 0 and 0 < t_min < 1");
  c.dit.cond_dim = c.perception.dim;
  c.dit.use_gamma = c.perception.variant == Variant::ImageCodebook ||
                    c.perception.variant == Variant::ContactOracle;
  return c;
}

}  // namespace hgf::model
