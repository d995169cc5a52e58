// model/: the paper's networks ("Hand-object Perception and Feature Extraction", "SE(3) Pose
// Synthesis via Generative Denoising"), as LibTorch modules (FooImpl + TORCH_MODULE(Foo)):
//   Perception: f_enc (MLP on [θ, β] (+ c for the contact oracle)), an image backbone returning
//     patch tokens, the adapter f*, y = SelfAttn([h, ReLU(f*(Z))]) at the hand token (Eq. 1),
//     the contact decoder f_dec, the taxonomy head f_gr and the codebook: γ̂ = softmax(f_gr(y)) CB.
//   DiT: a Diffusion Transformer over two pose tokens (translation, rotation as 9D) with type
//     embeddings and adaLN-Zero blocks conditioned on c = TimeEmbed(t) + Proj(y) + Proj(γ̂);
//     it outputs the translation and rotation 3-vectors of a velocity (flow) or scaled score.
// Shapes: B batch, D condition width, Nv = 778 vertices, K = 33 GRASP types.
#pragma once

#include <torch/torch.h>

#include <string>

#include "geometry/r3so3.hpp"
#include "model/config.hpp"
#include "model/dinov2.hpp"

namespace hgf::model {

// A small trainable backbone: stride-2 3x3 conv stages (conv, GroupNorm with norm "group",
// ReLU; twice per stage);
// tokens are the last stage's cells. image [B, 3, H, W] normalised -> tokens [B, P, C_last].
class SmallCnnImpl : public torch::nn::Module {
 public:
  explicit SmallCnnImpl(const BackboneOptions& o);
  torch::Tensor forward(const torch::Tensor& image);
  int64_t token_dim() const { return dim_; }

 private:
  torch::nn::Sequential net_{nullptr};
  int64_t dim_ = 0;
};
TORCH_MODULE(SmallCnn);

// GELU and SiLU written with elementary ops. LibTorch 1.13's fused GELU backward returns
// garbage (1e20-1e35) when the incoming gradient is non-contiguous, e.g. behind a transpose
// (found by tests/train Training.*; the fused SiLU kernel is avoided for the same reason).
class GeluImpl : public torch::nn::Module {
 public:
  torch::Tensor forward(const torch::Tensor& x);
};
TORCH_MODULE(Gelu);
class SiluImpl : public torch::nn::Module {
 public:
  torch::Tensor forward(const torch::Tensor& x);
};
TORCH_MODULE(Silu);

// Multi-head self-attention over tokens x [B, T, d] -> [B, T, d] (batch first). Written out
// rather than torch::nn::MultiheadAttention, whose 1.13 CPU backward returned 1e30-sized
// gradients on transposed inputs here, and whose fast paths differ between LibTorch versions.
class SelfAttentionImpl : public torch::nn::Module {
 public:
  SelfAttentionImpl(int64_t dim, int64_t heads);
  torch::Tensor forward(const torch::Tensor& x);

 private:
  int64_t heads_;
  torch::nn::Linear qkv_{nullptr}, proj_{nullptr};
};
TORCH_MODULE(SelfAttention);

struct PerceptionOutput {
  torch::Tensor y;               // [B, D] hand-object descriptor
  torch::Tensor contact_logits;  // [B, Nv]
  torch::Tensor class_logits;    // [B, K]
  torch::Tensor gamma;           // [B, D] codebook mixture; undefined unless the variant has it
  // The same on `device` (undefined fields stay undefined).
  PerceptionOutput to(const torch::Device& device) const;
};

class PerceptionImpl : public torch::nn::Module {
 public:
  explicit PerceptionImpl(const PerceptionOptions& o);
  // hand [B, 55] = [θ (45), β (10)]; image [B, 3, S, S] ImageNet-normalised (ignored by
  // hand-only); contact [B, Nv] ground truth (contact-oracle only); tokens [B, P, C]: cached
  // backbone tokens (`hograspflow features`), used instead of running the backbone on image.
  // hand_keep [B] bool (training's modality dropout and eval::probe_image; variants with an image):
  // rows where it is false enter the fusion without the hand encoding h (the hand token is its type
  // embedding alone), so y and the heads see the image only (modality dropout,
  // TrainConfig::hand_drop).
  PerceptionOutput forward(const torch::Tensor& hand, const torch::Tensor& image,
                           const torch::Tensor& contact = {}, const torch::Tensor& tokens = {},
                           const torch::Tensor& hand_keep = {});
  // The backbone's patch tokens for image [B, 3, H, W] (resized to image_size first).
  torch::Tensor backbone_tokens(const torch::Tensor& image);
  const PerceptionOptions& options() const { return opts_; }

 private:
  PerceptionOptions opts_;
  torch::nn::Sequential enc_{nullptr}, dec_{nullptr};
  SmallCnn backbone_{nullptr};
  DinoV2 dino_{nullptr};
  torch::nn::Linear adapter_{nullptr}, cls_{nullptr};  // cls_: taxonomy_head "linear"
  torch::nn::Sequential cls_mlp_{nullptr};             // taxonomy_head "mlp" (both named "cls")
  SelfAttention attn_{nullptr};
  torch::nn::LayerNorm norm1_{nullptr}, norm2_{nullptr};
  torch::nn::Sequential ffn_{nullptr};
  torch::Tensor codebook_, type_hand_, type_image_;
};
TORCH_MODULE(Perception);

class DiTBlockImpl : public torch::nn::Module {
 public:
  DiTBlockImpl(int64_t dim, int64_t heads, int64_t mlp_ratio);
  // x [B, T, d], c [B / group, d]: consecutive groups of `group` rows share one condition row, so
  // the adaLN modulation is computed once per condition (once per hand when sampling).
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& c, int64_t group = 1);
  // The adaLN modulation (shift, scale, gate) x 2 for condition rows c [U, d] -> [U, 6d].
  torch::Tensor modulation(const torch::Tensor& c);
  // The weights the fused inference path reads (views of the parameters, [out, in] layout).
  struct Weights {
    torch::Tensor qkv_w, qkv_b, proj_w, proj_b, fc1_w, fc1_b, fc2_w, fc2_b;
  };
  Weights weights() const;

 private:
  torch::nn::LayerNorm n1_{nullptr}, n2_{nullptr};
  SelfAttention attn_{nullptr};
  torch::nn::Sequential mlp_{nullptr}, ada_{nullptr};
};
TORCH_MODULE(DiTBlock);

struct FusedCache;  // networks_fused.cpp
// Buffers of DiTImpl::forward_fused, grown on demand and reused from one call to the next (one
// per sampling loop; not shared between threads), and what it keeps between passes: the
// detached weights with the input biases and every adaLN projection merged (rebuilt when a
// parameter changes: its version counter), and the condition's part that does not depend on t
// (rebuilt when y, γ̂ or drop is another tensor or was changed in place).
struct DiTWorkspace {
  torch::Tensor x, h, qkv, att, out,
      hidden;  // [2B, d], [2B, d], [2B, 3d], [2B, d], [2B, d], [2B, F]
  std::shared_ptr<FusedCache> cache;
};

class DiTImpl : public torch::nn::Module {
 public:
  explicit DiTImpl(const DiTOptions& o);
  // p [B, 3] (normalised), R [B, 3, 3], t [B] in [0, 1], y [B, D], gamma [B, D] (or undefined),
  // drop [B] bool: rows whose condition is replaced by the learned null condition (CFG).
  // group > 1: t, y, gamma and drop have B / group rows, each shared by `group` consecutive rows
  // of p and R (one condition per hand, M grasps each).
  // Returns the R³ × SO(3) tangent: v [B, 3] translation component, w [B, 3] rotation component
  // (body frame) of a velocity (flow) or a σ-scaled score (diffusion).
  r3so3::Tangent forward(const torch::Tensor& p, const torch::Tensor& R, const torch::Tensor& t,
                         const torch::Tensor& y, const torch::Tensor& gamma,
                         const torch::Tensor& drop = {}, int64_t group = 1);
  // The same function for inference (no autograd; float32 on the CPU), in far fewer passes over
  // memory (networks_fused.cpp): the two tokens of every row stored token-major so each linear
  // layer is one matrix product over all 2B tokens; LayerNorm fused with the adaLN modulation,
  // the gated residuals with the next LayerNorm; GELU in place; the 2-token attention in closed
  // form (a softmax over two scores is the sigmoid of their difference); every buffer in `ws`.
  // Agrees with forward() to float rounding (tests/model/test_dit_fused.cpp: <= 1e-5 relative).
  // Other devices and dtypes take forward().
  r3so3::Tangent forward_fused(const torch::Tensor& p, const torch::Tensor& R,
                               const torch::Tensor& t, const torch::Tensor& y,
                               const torch::Tensor& gamma, const torch::Tensor& drop, int64_t group,
                               DiTWorkspace& ws);
  const DiTOptions& options() const { return opts_; }
  // The t-independent terms of the condition c: Proj(y) and Proj(γ̂) (undefined without γ̂ in
  // the config); forward_fused keeps them from one pass to the next.
  struct ConditionTerms {
    torch::Tensor y, gamma;
  };

 private:
  // c = (TimeEmbed(t) + Proj(y)) + Proj(γ̂), with dropped rows replaced by the null condition.
  torch::Tensor condition(const torch::Tensor& t, const torch::Tensor& y,
                          const torch::Tensor& gamma, const torch::Tensor& drop);
  ConditionTerms condition_terms(const torch::Tensor& y, const torch::Tensor& gamma,
                                 const torch::Tensor& drop);
  // (TimeEmbed(t) + terms.y) + terms.gamma: condition()'s order of additions.
  torch::Tensor condition_from(const torch::Tensor& t, const ConditionTerms& terms);
  void check_inputs(const torch::Tensor& p, const torch::Tensor& R, const torch::Tensor& t,
                    const torch::Tensor& y, int64_t group) const;
  DiTOptions opts_;
  torch::nn::Linear in_p_{nullptr}, in_r_{nullptr}, proj_y_{nullptr}, proj_g_{nullptr};
  torch::nn::Sequential time_mlp_{nullptr}, final_ada_{nullptr};
  torch::nn::ModuleList blocks_{nullptr};
  torch::nn::LayerNorm final_norm_{nullptr};
  torch::nn::Linear out_{nullptr};
  torch::Tensor type_emb_, null_y_, null_g_;
};
TORCH_MODULE(DiT);

// Sinusoidal embedding of t [B] -> [B, dim] (frequencies 1 .. 1000, t scaled by 1000).
torch::Tensor timestep_embedding(const torch::Tensor& t, int64_t dim);

// The image convention of every backbone (small CNN, DINOv2, the TorchScript reconstructors):
// an S×S 8-bit RGB crop (row-major, channels interleaved) becomes float (v / 255 - mean) / std
// per channel with ImageNet's statistics. Written into `out` ([3, S, S] float32, e.g. one image
// of a batch); `mirror` flips left-right (left hands enter the right-hand network mirrored).
void normalize_rgb_into(const uint8_t* rgb, int S, torch::Tensor out, bool mirror = false);
// The same into a new [3, S, S] tensor.
torch::Tensor normalize_rgb(const uint8_t* rgb, int S, bool mirror = false);

}  // namespace hgf::model
