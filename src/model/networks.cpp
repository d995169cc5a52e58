#include "model/networks.hpp"

#include <array>

#include <cmath>
#include <numeric>

#include "core/error.hpp"

namespace hgf::model {

namespace nn = torch::nn;

SmallCnnImpl::SmallCnnImpl(const BackboneOptions& o) {
  check(o.kind == "small-cnn", "backbone", "kind '" + o.kind + "' is not available (small-cnn)");
  check(!o.channels.empty(), "backbone", "channels must not be empty");
  check(o.norm == "none" || o.norm == "group", "backbone", "norm must be none or group");
  net_ = nn::Sequential();
  // "none" keeps the layer indices (net.0, net.2, ...) of the models written before the switch.
  const auto conv = [&](nn::Conv2dOptions c) {
    const int64_t out = c.out_channels();
    net_->push_back(nn::Conv2d(c));
    if (o.norm == "group")
      net_->push_back(nn::GroupNorm(nn::GroupNormOptions(std::gcd(out, int64_t{8}), out)));
    net_->push_back(nn::ReLU());
  };
  int64_t in = 3;
  for (int64_t c : o.channels) {
    conv(nn::Conv2dOptions(in, c, 3).stride(2).padding(1));
    conv(nn::Conv2dOptions(c, c, 3).padding(1));
    in = c;
  }
  dim_ = in;
  register_module("net", net_);
}

torch::Tensor SmallCnnImpl::forward(const torch::Tensor& image) {
  const auto f = net_->forward(image);               // [B, C, h, w]
  return f.flatten(2).transpose(1, 2).contiguous();  // [B, h*w, C]
}

torch::Tensor GeluImpl::forward(const torch::Tensor& x) {
  return 0.5 * x * (1 + torch::erf(x * M_SQRT1_2));
}
torch::Tensor SiluImpl::forward(const torch::Tensor& x) {
  return x * torch::sigmoid(x);
}

SelfAttentionImpl::SelfAttentionImpl(int64_t dim, int64_t heads) : heads_(heads) {
  check(heads > 0 && dim % heads == 0, "SelfAttention", "dim must be a multiple of heads");
  qkv_ = register_module("qkv", nn::Linear(dim, 3 * dim));
  proj_ = register_module("proj", nn::Linear(dim, dim));
}

torch::Tensor SelfAttentionImpl::forward(const torch::Tensor& x) {
  const int64_t B = x.size(0), T = x.size(1), d = x.size(2), hd = d / heads_;
  const auto qkv =
      qkv_->forward(x).reshape({B, T, 3, heads_, hd}).permute({2, 0, 3, 1, 4});  // [3, B, H, T, hd]
  const auto q = qkv[0], k = qkv[1], v = qkv[2];
  const auto a =
      torch::softmax(q.matmul(k.transpose(-2, -1)) / std::sqrt(static_cast<double>(hd)), -1);
  return proj_->forward(a.matmul(v).transpose(1, 2).reshape({B, T, d}));
}

PerceptionOutput PerceptionOutput::to(const torch::Device& device) const {
  auto move = [&](const torch::Tensor& t) { return t.defined() ? t.to(device) : t; };
  PerceptionOutput o;
  o.y = move(y);
  o.contact_logits = move(contact_logits);
  o.class_logits = move(class_logits);
  o.gamma = move(gamma);
  return o;
}

PerceptionImpl::PerceptionImpl(const PerceptionOptions& o) : opts_(o) {
  const int64_t D = o.dim;
  const int64_t in =
      hand::kHandInputDim + (o.variant == Variant::ContactOracle ? o.num_vertices : 0);
  enc_ =
      register_module("enc", nn::Sequential(nn::Linear(in, 2 * D), Gelu(), nn::Linear(2 * D, D)));
  if (o.uses_image()) {
    int64_t token_dim = 0;
    if (o.backbone.kind == "dinov2") {
      check(!o.backbone.path.empty(), "backbone",
            "kind 'dinov2' needs 'path' (a Hugging Face model folder)");
      dino_ = register_module("dino", load_dinov2(o.backbone.path));
      check(o.backbone.image_size % dino_->config().patch == 0, "backbone",
            "dinov2 needs image_size divisible by its patch size " +
                std::to_string(dino_->config().patch) + " (e.g. 224 for ViT-S/14)");
      token_dim = dino_->config().hidden;
    } else {
      backbone_ = register_module("backbone", SmallCnn(o.backbone));
      token_dim = backbone_->token_dim();
    }
    adapter_ = register_module("adapter", nn::Linear(token_dim, D));
    attn_ = register_module("attn", SelfAttention(D, o.heads));
    norm1_ = register_module("norm1", nn::LayerNorm(nn::LayerNormOptions({D})));
    norm2_ = register_module("norm2", nn::LayerNorm(nn::LayerNormOptions({D})));
    ffn_ =
        register_module("ffn", nn::Sequential(nn::Linear(D, 2 * D), Gelu(), nn::Linear(2 * D, D)));
    type_hand_ = register_parameter("type_hand", torch::zeros({1, 1, D}));
    type_image_ = register_parameter("type_image", torch::zeros({1, 1, D}));
  }
  dec_ = register_module(
      "dec", nn::Sequential(nn::Linear(D, 2 * D), Gelu(), nn::Linear(2 * D, o.num_vertices)));
  if (o.taxonomy_head == "mlp")
    cls_mlp_ = register_module(
        "cls", nn::Sequential(nn::Linear(D, 2 * D), Gelu(), nn::Linear(2 * D, o.num_classes)));
  else
    cls_ = register_module("cls", nn::Linear(D, o.num_classes));
  if (o.variant == Variant::ImageCodebook || o.variant == Variant::ContactOracle)
    codebook_ = register_parameter("codebook", torch::randn({o.num_classes, D}) * 0.02);
}

torch::Tensor PerceptionImpl::backbone_tokens(const torch::Tensor& image) {
  check(image.defined() && image.dim() == 4 && image.size(1) == 3, "Perception",
        "image must be [B, 3, H, W]");
  auto img = image;
  const int64_t S = opts_.backbone.image_size;
  if (img.size(2) != S || img.size(3) != S)
    img = torch::nn::functional::interpolate(img, torch::nn::functional::InterpolateFuncOptions()
                                                      .size(std::vector<int64_t>{S, S})
                                                      .mode(torch::kBilinear)
                                                      .align_corners(false));
  if (dino_) {
    torch::NoGradGuard frozen;
    return dino_->forward(img);
  }
  check(!backbone_.is_empty(), "Perception", "the hand-only variant has no backbone");
  return backbone_->forward(img);
}

PerceptionOutput PerceptionImpl::forward(const torch::Tensor& hand, const torch::Tensor& image,
                                         const torch::Tensor& contact, const torch::Tensor& cached,
                                         const torch::Tensor& hand_keep) {
  check(hand.dim() == 2 && hand.size(1) == hand::kHandInputDim, "Perception",
        "hand must be [B, 55] = [theta, beta]");
  const int64_t B = hand.size(0);
  torch::Tensor in = hand;
  if (opts_.variant == Variant::ContactOracle) {
    check(contact.defined() && contact.dim() == 2 && contact.size(0) == B &&
              contact.size(1) == opts_.num_vertices,
          "Perception", "the contact-oracle variant needs contact [B, 778]");
    in = torch::cat({hand, contact}, 1);
  }
  auto h = enc_->forward(in);  // [B, D]
  if (hand_keep.defined()) {
    check(opts_.uses_image(), "Perception",
          "hand_keep needs a variant with an image: without one, a dropped hand leaves nothing");
    check(hand_keep.dim() == 1 && hand_keep.size(0) == B, "Perception", "hand_keep must be [B]");
    h = h * hand_keep.to(h.device(), h.scalar_type()).unsqueeze(1);
  }
  PerceptionOutput out;
  if (!opts_.uses_image()) {
    out.y = h;  // hand only, or the paper's contact oracle y = f_enc(θ, β, c)
  } else {
    const auto tokens = cached.defined() ? cached : backbone_tokens(image);  // [B, P, C]
    check(tokens.dim() == 3 && tokens.size(0) == B, "Perception",
          "backbone tokens must be [B, P, C]");
    const int64_t P = tokens.size(1);
    const auto Z =
        torch::relu(adapter_->forward(tokens.reshape({B * P, tokens.size(2)}))).reshape({B, P, -1});
    // Eq. (1): self-attention over [h, ReLU(f*(Z))], read out at the hand token.
    auto x = torch::cat({(h.unsqueeze(1) + type_hand_), Z + type_image_}, 1);  // [B, 1+P, D]
    x = x + attn_->forward(norm1_->forward(x));
    x = x + ffn_->forward(norm2_->forward(x));
    out.y = x.select(1, 0);
  }
  out.contact_logits = dec_->forward(out.y);
  out.class_logits = cls_mlp_ ? cls_mlp_->forward(out.y) : cls_->forward(out.y);
  if (codebook_.defined()) out.gamma = torch::softmax(out.class_logits, 1).matmul(codebook_);
  return out;
}

torch::Tensor timestep_embedding(const torch::Tensor& t, int64_t dim) {
  const int64_t half = dim / 2;
  const auto freqs = torch::exp(-std::log(1000.0) * torch::arange(half, t.options()) / half);
  const auto a = (1000.0 * t).unsqueeze(1) * freqs.unsqueeze(0);
  auto e = torch::cat({torch::cos(a), torch::sin(a)}, 1);
  if (dim % 2) e = torch::cat({e, torch::zeros({t.size(0), 1}, t.options())}, 1);
  return e;
}

namespace {
nn::Linear zero_linear(int64_t in, int64_t out) {
  nn::Linear l(in, out);
  torch::NoGradGuard g;
  l->weight.zero_();
  l->bias.zero_();
  return l;
}
// adaLN modulation: x * (1 + scale) + shift, broadcast over tokens.
torch::Tensor modulate(const torch::Tensor& x, const torch::Tensor& shift,
                       const torch::Tensor& scale) {
  return x * (1 + scale.unsqueeze(1)) + shift.unsqueeze(1);
}
}  // namespace

DiTBlockImpl::DiTBlockImpl(int64_t dim, int64_t heads, int64_t mlp_ratio) {
  n1_ = register_module(
      "n1", nn::LayerNorm(nn::LayerNormOptions({dim}).elementwise_affine(false).eps(1e-6)));
  n2_ = register_module(
      "n2", nn::LayerNorm(nn::LayerNormOptions({dim}).elementwise_affine(false).eps(1e-6)));
  attn_ = register_module("attn", SelfAttention(dim, heads));
  mlp_ = register_module("mlp", nn::Sequential(nn::Linear(dim, mlp_ratio * dim), Gelu(),
                                               nn::Linear(mlp_ratio * dim, dim)));
  // adaLN-Zero: the modulation regresses (shift, scale, gate) x 2 and starts at zero, so every
  // block starts as the identity.
  ada_ = register_module("ada", nn::Sequential(Silu(), zero_linear(dim, 6 * dim)));
}

torch::Tensor DiTBlockImpl::modulation(const torch::Tensor& c) {
  return ada_->forward(c);
}

DiTBlockImpl::Weights DiTBlockImpl::weights() const {
  const auto p = named_parameters(true);
  return {p["attn.qkv.weight"], p["attn.qkv.bias"], p["attn.proj.weight"], p["attn.proj.bias"],
          p["mlp.0.weight"],    p["mlp.0.bias"],    p["mlp.2.weight"],     p["mlp.2.bias"]};
}

torch::Tensor DiTBlockImpl::forward(const torch::Tensor& x, const torch::Tensor& c, int64_t group) {
  auto mod = modulation(c);
  if (group > 1) mod = mod.repeat_interleave(group, 0);
  const auto m = mod.chunk(6, 1);
  auto out = x + m[2].unsqueeze(1) * attn_->forward(modulate(n1_->forward(x), m[0], m[1]));
  return out + m[5].unsqueeze(1) * mlp_->forward(modulate(n2_->forward(out), m[3], m[4]));
}

DiTImpl::DiTImpl(const DiTOptions& o) : opts_(o) {
  const int64_t d = o.dim;
  in_p_ = register_module("in_p", nn::Linear(3, d));
  in_r_ = register_module("in_r", nn::Linear(9, d));
  type_emb_ = register_parameter("type_emb", torch::randn({1, 2, d}) * 0.02);
  time_mlp_ =
      register_module("time_mlp", nn::Sequential(nn::Linear(d, d), Silu(), nn::Linear(d, d)));
  proj_y_ = register_module("proj_y", nn::Linear(o.cond_dim, d));
  null_y_ = register_parameter("null_y", torch::zeros({1, o.cond_dim}));
  if (o.use_gamma) {
    proj_g_ = register_module("proj_g", nn::Linear(o.cond_dim, d));
    null_g_ = register_parameter("null_g", torch::zeros({1, o.cond_dim}));
  }
  blocks_ = register_module("blocks", nn::ModuleList());
  for (int64_t i = 0; i < o.depth; ++i) blocks_->push_back(DiTBlock(d, o.heads, o.mlp_ratio));
  final_norm_ = register_module(
      "final_norm", nn::LayerNorm(nn::LayerNormOptions({d}).elementwise_affine(false).eps(1e-6)));
  final_ada_ = register_module("final_ada", nn::Sequential(Silu(), zero_linear(d, 2 * d)));
  out_ = register_module("out", zero_linear(d, 3));
}

void DiTImpl::check_inputs(const torch::Tensor& p, const torch::Tensor& R, const torch::Tensor& t,
                           const torch::Tensor& y, int64_t group) const {
  check(p.dim() == 2 && p.size(1) == 3, "DiT", "p must be [B, 3]");
  const int64_t B = p.size(0);
  check(group >= 1 && B % group == 0, "DiT", "the rows of p must be a multiple of group");
  const int64_t U = B / group;  // condition rows
  check(R.dim() == 3 && R.size(0) == B && R.size(1) == 3 && R.size(2) == 3, "DiT",
        "R must be [B, 3, 3]");
  check(t.dim() == 1 && t.size(0) == U, "DiT", "t must be [B / group]");
  check(y.dim() == 2 && y.size(0) == U && y.size(1) == opts_.cond_dim, "DiT",
        "y must be [B / group, cond_dim]");
}

DiTImpl::ConditionTerms DiTImpl::condition_terms(const torch::Tensor& y, const torch::Tensor& gamma,
                                                 const torch::Tensor& drop) {
  auto yy = y;
  auto gg = gamma;
  if (drop.defined()) {
    const auto m = drop.to(y.dtype()).unsqueeze(1);
    yy = y * (1 - m) + null_y_ * m;
    if (opts_.use_gamma) gg = gamma * (1 - m) + null_g_ * m;
  }
  ConditionTerms terms{proj_y_->forward(yy), {}};
  if (opts_.use_gamma) {
    check(gg.defined() && gg.sizes() == y.sizes(), "DiT",
          "gamma must be [B, cond_dim] for this config");
    terms.gamma = proj_g_->forward(gg);
  }
  return terms;
}

torch::Tensor DiTImpl::condition_from(const torch::Tensor& t, const ConditionTerms& terms) {
  auto c = time_mlp_->forward(timestep_embedding(t, opts_.dim)) + terms.y;
  if (terms.gamma.defined()) c = c + terms.gamma;
  return c;
}

torch::Tensor DiTImpl::condition(const torch::Tensor& t, const torch::Tensor& y,
                                 const torch::Tensor& gamma, const torch::Tensor& drop) {
  return condition_from(t, condition_terms(y, gamma, drop));
}

r3so3::Tangent DiTImpl::forward(const torch::Tensor& p, const torch::Tensor& R,
                                const torch::Tensor& t, const torch::Tensor& y,
                                const torch::Tensor& gamma, const torch::Tensor& drop,
                                int64_t group) {
  check_inputs(p, R, t, y, group);
  const int64_t B = p.size(0);
  const auto c = condition(t, y, gamma, drop);
  auto x = torch::stack({in_p_->forward(p), in_r_->forward(R.reshape({B, 9}))}, 1) +
           type_emb_;  // [B, 2, d]
  for (const auto& blk : *blocks_) x = blk->as<DiTBlock>()->forward(x, c, group);
  auto fm = final_ada_->forward(c);
  if (group > 1) fm = fm.repeat_interleave(group, 0);
  const auto m = fm.chunk(2, 1);
  const auto o = out_->forward(modulate(final_norm_->forward(x), m[0], m[1]));  // [B, 2, 3]
  return {o.select(1, 0), o.select(1, 1)};
}

void normalize_rgb_into(const uint8_t* rgb, int S, torch::Tensor out, bool mirror) {
  check(out.dim() == 3 && out.size(0) == 3 && out.size(1) == S && out.size(2) == S &&
            out.scalar_type() == torch::kFloat,
        "normalize_rgb", "the output must be a [3, S, S] float tensor");
  constexpr std::array<float, 3> mean = {0.485f, 0.456f, 0.406f}, stdv = {0.229f, 0.224f, 0.225f};
  auto a = out.accessor<float, 3>();
  for (int y = 0; y < S; ++y)
    for (int x = 0; x < S; ++x) {
      const int sx = mirror ? S - 1 - x : x;
      for (int c = 0; c < 3; ++c)
        a[c][y][x] = (rgb[static_cast<size_t>((y * S + sx) * 3 + c)] / 255.f -
                      mean[static_cast<size_t>(c)]) /
                     stdv[static_cast<size_t>(c)];
    }
}

torch::Tensor normalize_rgb(const uint8_t* rgb, int S, bool mirror) {
  auto t = torch::empty({3, S, S});
  normalize_rgb_into(rgb, S, t, mirror);
  return t;
}

}  // namespace hgf::model
