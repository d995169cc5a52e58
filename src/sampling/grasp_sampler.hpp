// Grasp generation with a trained GraspModel: the condition (y, γ̂) is encoded once per hand,
// repeated for its M grasps, and the DiT field (with classifier-free and approach guidance) is
// integrated by the network-free solvers of generative/solvers.hpp: flow (Euler / RK4) for
// HOGraspFlow, the reverse SDE (Euler–Maruyama or probability flow) for HOGraspDiff. Output poses
// are T_wrist_grasp: gripper frame G -> wrist frame W, metres, float64.
#pragma once

#include <torch/torch.h>
#include <nlohmann/json.hpp>

#include "core/limits.hpp"
#include "generative/guidance.hpp"
#include "generative/solvers.hpp"
#include "model/grasp_model.hpp"

namespace hgf::sampling {

// How the DiT is evaluated while sampling: `fused` (model::DiTImpl::forward_fused, the default:
// the same function in fewer passes over memory) or `modules` (the autograd modules training
// uses; the reference). They agree to float rounding.
enum class DiTKernels { Fused, Modules };
DiTKernels parse_dit_kernels(const std::string& s, const std::string& where = "dit_kernels");
std::string dit_kernels_name(DiTKernels k);

struct SamplerOptions {
  int64_t grasps = 100;        // M per hand (the paper's EMD protocol)
  generative::OdeOptions ode;  // flow: Euler, 40 steps (paper)
  generative::SdeOptions sde;  // diffusion: Euler–Maruyama, 100 steps (paper)
  double cfg_weight = 1.0;     // w of (1 - w) f_uncond + w f_cond; 1 = conditional only
  generative::ApproachGuidance guidance;
  bool keep_trajectory = false;
  uint64_t seed = 0;
  int64_t max_rows = 4096;  // hands are processed in chunks of at most this many poses
  DiTKernels dit_kernels = DiTKernels::Fused;
  // One set of limits whichever way the options arrive (CLI flags, sampler JSON, server).
  static constexpr int64_t kMaxGrasps = limits::kMaxGrasps, kMaxSteps = limits::kMaxSteps,
                           kMaxRows = 1 << 20;
  nlohmann::json to_json() const;
  // Throws an hgf::Error naming `where` and the offending option.
  void validate(const std::string& where) const;
  // Every key optional; unknown keys and out-of-range values are errors naming the key.
  static SamplerOptions from_json(const nlohmann::json& j, const std::string& where);
};

// The perception inputs of B hands (see model::PerceptionImpl::forward).
struct HandInputs {
  torch::Tensor hand;     // [B, 55]
  torch::Tensor image;    // [B, 3, S, S] or undefined (hand-only, cached tokens)
  torch::Tensor contact;  // [B, 778] (contact-oracle) or undefined
  torch::Tensor tokens;   // [B, P, C] cached backbone tokens or undefined
};

// On the CPU whatever the model's device (inputs are moved to it, results back).
struct GraspSet {
  torch::Tensor T_wrist_grasp;         // [B, M, 4, 4] float64, metres
  model::PerceptionOutput perception;  // per hand, [B, ...]
  // Rows b * M + m, translations in metres (wrist frame); empty unless keep_trajectory.
  generative::Trajectory trajectory;
};

GraspSet sample_grasps(model::GraspModel& m, const HandInputs& in, const SamplerOptions& o);
// The same from an already computed perception output (deployment times the stages apart).
GraspSet sample_grasps(model::GraspModel& m, const model::PerceptionOutput& perception,
                       const SamplerOptions& o);

// The sampling field of the model for fixed conditions y, gamma [N / group, D] (gamma may be
// undefined), each shared by `group` consecutive pose rows: a velocity (flow) or the unscaled
// score (diffusion) at normalised poses, with classifier-free guidance (one batched DiT pass over
// [cond; uncond] rows when w != 1) and approach guidance on the rotation component.
generative::Field model_field(model::GraspModel& m, const torch::Tensor& y,
                              const torch::Tensor& gamma, const SamplerOptions& o,
                              int64_t group = 1);

}  // namespace hgf::sampling
