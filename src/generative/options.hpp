// Options of the probability paths (generative/paths.hpp), torch-free so model configs can be
// parsed (and fuzzed) without LibTorch.
#pragma once

#include <string>

#include "core/error.hpp"
#include "core/names.hpp"

namespace hgf::generative {

struct PriorOptions {
  double sigma_p = 1.0;  // std of the translation prior in normalised units
  double rot_eps = 0.0;  // 0: Haar-uniform rotations; > 0: IGSO(3)(rot_eps) around identity
};

// How a path moves translation and rotation together.
//   Decoupled: R³ × SO(3), p and R each on their own geodesic (paper Eq. 6-7 for the flow; ours
//     for the diffusion too): p_t = p_0 + Δp in the wrist frame.
//   SE3: the group product of paper Eq. (4), g_t = g_0 ∘ Exp(ξ), ξ = (Δp, φ) a body twist, so
//     the translation moves by R_0 J_l(φ) Δp and depends on the rotation (se3::rplus). The
//     paper's HOGraspDiff; for the flow, the coupled form the paper argues against (Eq. 5).
enum class Coupling { Decoupled, SE3 };
inline constexpr NameTable<Coupling, 2> kCouplings = {
    {{"decoupled", Coupling::Decoupled}, {"se3", Coupling::SE3}}};
inline Coupling parse_coupling(const std::string& s, const std::string& where) {
  return parse_name(s, kCouplings, where, "coupling");
}
inline std::string coupling_name(Coupling c) {
  return name_of(c, kCouplings);
}

struct FlowOptions {
  Coupling coupling = Coupling::Decoupled;
};

// What HOGraspDiff's network regresses.
//   Scaled (ours): σ-scaled scores σ_p s_p, σ_R s_R, so every t contributes O(1) (the
//     σ²-weighted score-matching loss); the sampler divides by σ.
//   Raw (the paper's L_score): the scores themselves, unweighted; they grow as 1/σ(t) near the
//     data, which the paper names as the cause of the flow-vs-diffusion gap.
enum class ScoreTarget { Scaled, Raw };
inline constexpr NameTable<ScoreTarget, 2> kScoreTargets = {
    {{"scaled", ScoreTarget::Scaled}, {"raw", ScoreTarget::Raw}}};
inline ScoreTarget parse_score_target(const std::string& s, const std::string& where) {
  return parse_name(s, kScoreTargets, where, "score target");
}
inline std::string score_target_name(ScoreTarget t) {
  return name_of(t, kScoreTargets);
}

// How HOGraspDiff's training draws its noise levels t ∈ [t_min, 1] (generative::score_times).
//   Uniform (the paper's t ~ U(0, 1]): uniform in t, i.e. in σ²; a quarter of the draws have
//     σ < σ(1)/2.
//   UniformSigma: uniform in σ ∝ √t (density ∝ 1/√t). The sampler's drift is α h s = α h net/σ,
//     so an error of the network at t moves the sample by ∝ 1/√t per unit time: this puts the
//     draws where the errors cost.
//   LogUniform: uniform in log σ (density ∝ 1/t), the geometric noise levels of Song & Ermon
//     (2019, NCSN).
enum class ScoreTimes { Uniform, UniformSigma, LogUniform };
inline constexpr NameTable<ScoreTimes, 3> kScoreTimes = {
    {{"uniform", ScoreTimes::Uniform},
     {"uniform-sigma", ScoreTimes::UniformSigma},
     {"log-uniform", ScoreTimes::LogUniform}}};
inline ScoreTimes parse_score_times(const std::string& s, const std::string& where) {
  return parse_name(s, kScoreTimes, where, "score time schedule");
}
inline std::string score_times_name(ScoreTimes t) {
  return name_of(t, kScoreTimes);
}

struct ScoreOptions {
  double alpha_p = 1.0;  // σ_t² = α_p t (normalised units)
  double alpha_q = 2.0;  // ε_t = α_q t / 2
  double t_min = 1e-3;
  ScoreTarget target = ScoreTarget::Scaled;
  Coupling coupling = Coupling::Decoupled;
  ScoreTimes t_schedule = ScoreTimes::Uniform;  // training only; the sampler's grid is uniform
};

}  // namespace hgf::generative
