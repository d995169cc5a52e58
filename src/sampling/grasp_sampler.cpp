#include "sampling/grasp_sampler.hpp"

#include <algorithm>
#include <cmath>

#include "core/error.hpp"
#include "core/json_io.hpp"
#include "core/names.hpp"
#include "core/rng.hpp"
#include "geometry/se3.hpp"
#include "geometry/so3.hpp"
#include "hand/layout.hpp"

namespace hgf::sampling {

using namespace generative;  // the network-free maths this file drives

namespace {
constexpr NameTable<DiTKernels, 2> kDiTKernels = {
    {{"fused", DiTKernels::Fused}, {"modules", DiTKernels::Modules}}};
}  // namespace

DiTKernels parse_dit_kernels(const std::string& s, const std::string& where) {
  return parse_name(s, kDiTKernels, where, "DiT kernels");
}
std::string dit_kernels_name(DiTKernels k) {
  return name_of(k, kDiTKernels);
}

nlohmann::json SamplerOptions::to_json() const {
  return {{"grasps", grasps},
          {"solver", ode_solver_name(ode.solver)},
          {"flow_steps", ode.steps},
          {"sde_steps", sde.steps},
          {"probability_flow", sde.probability_flow},
          {"cfg_weight", cfg_weight},
          {"guidance",
           {{"enabled", guidance.enabled},
            {"threshold", guidance.threshold},
            {"weight", guidance.weight},
            {"palm_axis", guidance.palm_axis},
            {"approach_axis", guidance.approach_axis}}},
          {"seed", seed},
          {"max_rows", max_rows},
          {"dit_kernels", dit_kernels_name(dit_kernels)},
          {"time_grid", ode.grid}};
}

SamplerOptions SamplerOptions::from_json(const nlohmann::json& j, const std::string& where) {
  JsonFields f(j, where, "sampler options");
  SamplerOptions o;
  std::string solver = ode_solver_name(o.ode.solver);
  f.get("grasps", o.grasps).get("solver", solver);
  o.ode.solver = parse_ode_solver(solver, where + ": field 'solver'");
  f.get("flow_steps", o.ode.steps).get("sde_steps", o.sde.steps);
  f.get("probability_flow", o.sde.probability_flow).get("cfg_weight", o.cfg_weight);
  f.get("seed", o.seed).get("max_rows", o.max_rows).get("time_grid", o.ode.grid);
  std::string kernels = dit_kernels_name(o.dit_kernels);
  f.get("dit_kernels", kernels);
  o.dit_kernels = parse_dit_kernels(kernels, where + ": field 'dit_kernels'");
  if (!o.ode.grid.empty()) {
    try {
      ode_time_grid(o.ode);
    } catch (const Error& e) {
      throw Error(where + ": time_grid: " + e.what());
    }
  }
  if (f.has("guidance"))
    f.child("guidance")
        .get("enabled", o.guidance.enabled)
        .get("threshold", o.guidance.threshold)
        .get("weight", o.guidance.weight)
        .get("palm_axis", o.guidance.palm_axis)
        .get("approach_axis", o.guidance.approach_axis)
        .finish();
  f.finish();
  o.validate(where);
  return o;
}

void SamplerOptions::validate(const std::string& where) const {
  const auto in = [](int64_t v, int64_t hi) { return v >= 1 && v <= hi; };
  check(in(grasps, kMaxGrasps), where,
        "grasps must be in [1, " + std::to_string(kMaxGrasps) + "], got " + std::to_string(grasps));
  check(in(ode.steps, kMaxSteps) && in(sde.steps, kMaxSteps), where,
        "flow_steps and sde_steps must be in [1, " + std::to_string(kMaxSteps) + "]");
  check(ode.grid.size() <= static_cast<size_t>(kMaxSteps) + 1, where,
        "time_grid has more than " + std::to_string(kMaxSteps) + " steps");
  check(std::isfinite(cfg_weight) && std::abs(cfg_weight) <= limits::kMaxCfgWeight, where,
        "cfg_weight must be finite and at most " + std::to_string(int(limits::kMaxCfgWeight)) +
            " in magnitude (1 = conditional only), got " + format_number(cfg_weight));
  check(std::isfinite(guidance.threshold) && guidance.threshold >= -1 && guidance.threshold <= 1,
        where, "guidance.threshold is a cosine and must be in [-1, 1]");
  check(std::isfinite(guidance.weight) && guidance.weight >= 0 &&
            guidance.weight <= limits::kMaxGuidanceWeight,
        where,
        "guidance.weight must be in [0, " + std::to_string(int(limits::kMaxGuidanceWeight)) +
            "], got " + format_number(guidance.weight));
  for (const auto& [name, a] : {std::pair{"palm_axis", guidance.palm_axis},
                                std::pair{"approach_axis", guidance.approach_axis}})
    check(std::abs(std::hypot(a[0], a[1], a[2]) - 1) < 1e-6, where,
          std::string("guidance.") + name + " must be a unit vector");
  check(in(max_rows, kMaxRows), where, "max_rows must be in [1, " + std::to_string(kMaxRows) + "]");
}

namespace {

// Every element finite: one pass over contiguous CPU float32 data (a sampling step checks its
// field; isfinite().all().item() is three operations and an allocation per tensor).
bool all_finite(const torch::Tensor& t) {
  if (!t.device().is_cpu() || t.scalar_type() != torch::kFloat || !t.is_contiguous())
    return torch::isfinite(t).all().item<bool>();
  const float* x = t.data_ptr<float>();
  bool ok = true;
  for (int64_t i = 0, n = t.numel(); i < n; ++i) ok &= std::isfinite(x[i]);
  return ok;
}

}  // namespace

Field model_field(model::GraspModel& m, const torch::Tensor& y, const torch::Tensor& gamma,
                  const SamplerOptions& o, int64_t group) {
  const auto& mc = m->config();
  // One workspace per field (one sampling loop), reused by every step.
  auto ws = std::make_shared<model::DiTWorkspace>();
  // CFG's doubled condition [cond; uncond], made once: the same tensors every step, so the fused
  // pass keeps its t-independent terms from one step to the next.
  torch::Tensor y2, gamma2, drop2;
  if (o.cfg_weight != 1.0) {
    const int64_t U = y.size(0);
    const auto flags = torch::TensorOptions().dtype(torch::kBool).device(y.device());
    drop2 = torch::cat({torch::zeros({U}, flags), torch::ones({U}, flags)});
    y2 = torch::cat({y, y});
    if (gamma.defined()) gamma2 = torch::cat({gamma, gamma});
  }
  return [&m, y, gamma, o, mc, group, ws, y2, gamma2, drop2](const r3so3::Pose& x, double t) {
    const auto& p = x.p;
    const auto& R = x.R;
    const int64_t N = p.size(0), U = y.size(0);
    const auto tt = torch::full({U}, t, p.options());
    // The fused kernels are CPU loops; on a GPU the modules compute the same velocities.
    const bool fused = o.dit_kernels == DiTKernels::Fused && p.is_cpu();
    auto dit = [&](const torch::Tensor& pp, const torch::Tensor& RR, const torch::Tensor& t_,
                   const torch::Tensor& y_, const torch::Tensor& g_, const torch::Tensor& drop) {
      return fused ? m->dit->forward_fused(pp, RR, t_, y_, g_, drop, group, *ws)
                   : m->dit->forward(pp, RR, t_, y_, g_, drop, group);
    };
    r3so3::Tangent f;
    if (o.cfg_weight == 1.0) {
      f = dit(p, R, tt, y, gamma, {});
    } else {
      // [cond; uncond] in one pass: the null condition replaces y (and γ̂) in the second half.
      const auto out =
          dit(torch::cat({p, p}), torch::cat({R, R}), torch::cat({tt, tt}), y2, gamma2, drop2);
      f = cfg_combine({out.v.slice(0, 0, N), out.w.slice(0, 0, N)},
                      {out.v.slice(0, N), out.w.slice(0, N)}, o.cfg_weight);
    }
    if (mc.method == model::Method::Diffusion) {
      // The network predicts σ-scaled (or raw) scores (generative/paths.hpp); the solver wants
      // scores.
      f = ScoreSchedule(mc.score).scores(f, t);
    }
    f.w = apply_approach_guidance(f.w, R, o.guidance);
    // A diverging solve would otherwise surface as LibTorch's SVD failure in the next step's
    // projection onto SO(3), naming nothing the user set.
    check(all_finite(f.v) && all_finite(f.w), "sample_grasps",
          "the velocity field is not finite at t = " + format_number(t) + " (cfg_weight " +
              format_number(o.cfg_weight) + ", guidance.weight " +
              format_number(o.guidance.weight) + "): lower the weights or use more solver steps");
    return f;
  };
}

GraspSet sample_grasps(model::GraspModel& m, const HandInputs& in, const SamplerOptions& o) {
  check(in.hand.defined() && in.hand.dim() == 2 && in.hand.size(1) == hand::kHandInputDim,
        "sample_grasps", "hand must be [B, 55]");
  torch::NoGradGuard no_grad;
  m->eval();
  // Inputs come from the host (loaders, frames): moved to the model's device here, once.
  const auto dev = m->device();
  auto move = [&](const torch::Tensor& t) { return t.defined() ? t.to(dev) : t; };
  return sample_grasps(
      m, m->perception->forward(move(in.hand), move(in.image), move(in.contact), move(in.tokens)),
      o);
}

GraspSet sample_grasps(model::GraspModel& m, const model::PerceptionOutput& perception,
                       const SamplerOptions& o) {
  check(perception.y.defined() && perception.y.dim() == 2, "sample_grasps",
        "the perception output has no condition y [B, D]");
  torch::NoGradGuard no_grad;
  m->eval();
  const int64_t B = perception.y.size(0), M = o.grasps;
  GraspSet out;
  const auto dev = m->device();
  out.perception = perception.to(dev);
  const auto& mc = m->config();
  auto gen = at::detail::createCPUGenerator(Rng::derive(o.seed, stream::kSampler, 0));
  std::vector<torch::Tensor> poses;
  std::vector<Trajectory> trajs;
  const int64_t hands_per_chunk = std::max<int64_t>(1, o.max_rows / M);
  for (int64_t b0 = 0; b0 < B; b0 += hands_per_chunk) {
    const int64_t b1 = std::min(B, b0 + hands_per_chunk), N = (b1 - b0) * M;
    // One condition per hand, shared by its M grasps: encoded once, and the DiT computes its
    // adaLN modulation once per hand and step (group = M).
    const auto y = out.perception.y.slice(0, b0, b1);
    const auto gamma =
        out.perception.gamma.defined() ? out.perception.gamma.slice(0, b0, b1) : torch::Tensor();
    const auto field = model_field(m, y, gamma, o, M);
    Trajectory traj;
    r3so3::Pose x;
    // The prior is drawn on the CPU (the generator is a CPU one) and moved: every device starts
    // from the same numbers, and on the CPU nothing moves.
    const auto host = y.options().device(torch::kCPU);
    auto on_device = [&](r3so3::Pose x0) { return r3so3::Pose{x0.p.to(dev), x0.R.to(dev)}; };
    if (mc.method == model::Method::Flow) {
      x = integrate_flow(on_device(sample_prior(N, mc.prior, host, gen)), field, o.ode,
                         o.keep_trajectory ? &traj : nullptr, mc.flow.coupling);
    } else {
      x = reverse_sde(on_device(sde_prior(N, mc.score, host, gen)), field, mc.score, o.sde, gen,
                      o.keep_trajectory ? &traj : nullptr);
    }
    // Results go back to the host, where every caller reads them.
    const auto R = so3::orthonormalize(x.R.to(torch::kCPU, torch::kDouble));
    const auto p = m->denormalize(x.p).to(torch::kCPU, torch::kDouble);
    check(torch::isfinite(p).all().item<bool>(), "sample_grasps",
          "the sampler produced non-finite poses (corrupt weights?)");
    poses.push_back(se3::from_rt(R, p).reshape({b1 - b0, M, 4, 4}));
    if (o.keep_trajectory) {
      for (auto& pk : traj.p) pk = m->denormalize(pk).to(torch::kCPU, torch::kDouble);
      for (auto& Rk : traj.R) Rk = Rk.to(torch::kCPU, torch::kDouble);
      trajs.push_back(std::move(traj));
    }
  }
  out.T_wrist_grasp = torch::cat(poses, 0);
  out.perception = out.perception.to(torch::kCPU);
  if (o.keep_trajectory && !trajs.empty()) {
    out.trajectory.t = trajs[0].t;
    for (size_t k = 0; k < trajs[0].t.size(); ++k) {
      std::vector<torch::Tensor> ps, Rs;
      for (const auto& tr : trajs) {
        ps.push_back(tr.p[k]);
        Rs.push_back(tr.R[k]);
      }
      out.trajectory.p.push_back(torch::cat(ps, 0));
      out.trajectory.R.push_back(torch::cat(Rs, 0));
    }
  }
  return out;
}

}  // namespace hgf::sampling
