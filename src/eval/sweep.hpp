// Sampling-time guidance chosen by validation: classifier-free guidance w (cfg_weight) × approach
// guidance λ_gd (guidance.weight) evaluated on a split (the validation split by default), one
// evaluate() per grid point with the same seeds, and the point with the lowest finger-swap
// symmetric EMD chosen; with simulation, the lowest symmetric EMD among the points whose
// success@10 is within noise of the best one (choose_guidance).
// Writes sweep.md (the grid as a table, the choice), sweep.jsonl (one line per point) and
// sweep.png (symmetric EMD against w, one line per λ_gd).
#pragma once

#include <string>
#include <vector>

#include "eval/evaluate.hpp"

namespace hgf::eval {

struct GuidanceSweepOptions {
  std::vector<double> cfg_weights{1.0, 1.5, 2.0, 3.0};
  std::vector<double> guidance_weights{0.0, 1e-3, 1e-2, 3e-2, 1e-1};
  EvalOptions eval = [] {
    EvalOptions e;
    e.split = "val";
    e.max_samples = 40;
    e.baselines = false;       // the prior and the template do not depend on the sampler
    e.sim_max_labels = 1;      // neither do the labels
    e.sim_ranked_only = true;  // success@10 is the criterion: the 10 best-ranked grasps
    return e;
  }();
};

struct SweepPoint {
  double cfg_weight = 1, guidance_weight = 0;
  nlohmann::json summary;  // EvalResult::summary() of the point
  double emd_symmetric() const;
  double success_at_10() const;  // NaN without simulation
  double trials_at_10() const;   // the trials behind success_at_10 (0 without simulation)
};

// Twice the standard error of the difference of two independent binomial rates near
// `success_pct` (%) over `trials` each: sqrt(2 p (1 − p) / n), with Laplace's (s + 1) / (n + 2)
// for p so that a rate of 0 or 100 % is not noise-free. In points of %.
double success_noise(double success_pct, double trials);

// The guidance sweep's choice among `points` (at least one): without simulation the lowest
// symmetric EMD; with it, the lowest symmetric EMD among the points whose success@10 is at most
// success_noise(best, its trials) below the best success@10 (a higher rate within noise does not
// outrank a better spread). `noise` receives that margin (0 without simulation).
size_t choose_guidance(const std::vector<SweepPoint>& points, bool simulated, double& noise);

struct GuidanceSweep {
  std::vector<SweepPoint> points;  // cfg-major: points[i * |λ| + j] = (w_i, λ_j)
  size_t best = 0;
  double noise = 0;       // choose_guidance's success@10 margin (points of %; 0 without sim)
  std::string criterion;  // the rule, with the margin, for the report
};

// Throws when a list is empty or holds a value the sampler refuses (w not finite, λ < 0).
GuidanceSweep sweep_guidance(model::GraspModel& m, const data::Dataset& ds,
                             const GuidanceSweepOptions& o, bool quiet = false);

void write_guidance_sweep(const GuidanceSweep& s, const GuidanceSweepOptions& o,
                          const std::string& out_dir, const std::string& title);

// The number of solver steps chosen by quality, not habit (issue #18): one evaluate() per
// (solver, steps) point with the same samples and sampler seed, simulated (the 10 best-ranked
// grasps of every sample: success@1 / @10) with the EMDs beside; the chosen point is the
// cheapest — fewest DiT passes per grasp, steps × (1 for Euler, 4 for RKMK4) — whose symmetric
// EMD is within 1 % of the reference's (40 Euler steps, the paper's) and, with simulation, whose
// success@10 is within noise of it: at most 2 standard errors of the difference of two binomial
// rates below. (Success@10 alone cannot choose: the best-ranked grasps hold with 2 steps while
// the set's spread over the modes is still unconverged.) Writes steps.md, steps.jsonl and steps.png
// / steps_emd.png (success@10 and symmetric EMD against DiT passes, one line per solver).
struct StepsSweepOptions {
  std::vector<std::string> solvers{"euler", "rk4"};
  std::vector<int64_t> steps{4, 6, 8, 10, 20, 40};
  std::string reference_solver = "euler";
  int64_t reference_steps = 40;
  EvalOptions eval = [] {
    EvalOptions e;
    e.split = "test";
    e.max_samples = 120;
    e.baselines = false;  // the prior and the template do not depend on the sampler
    e.simulate = true;
    e.sim_max_labels = 1;  // the labels do not depend on the sampler either
    e.sim_ranked_only = true;
    return e;
  }();
};

struct StepsPoint {
  std::string solver;
  int64_t steps = 0;
  int64_t passes() const;  // DiT passes per grasp
  nlohmann::json summary;  // EvalResult::summary() of the point
  double seconds = 0;      // wall-clock of the point's evaluation (sampling + simulation)
};

struct StepsSweep {
  std::vector<StepsPoint> points;  // solver-major, in the options' order
  size_t reference = 0, chosen = 0;
  double noise = 0;  // success@10 points (%): 2 standard errors of the difference at the reference
  std::string criterion;
};

// Throws for an empty list, an unknown solver or steps outside the sampler's limits.
StepsSweep sweep_steps(model::GraspModel& m, const data::Dataset& ds, const StepsSweepOptions& o,
                       bool quiet = false);

void write_steps_sweep(const StepsSweep& s, const StepsSweepOptions& o, const std::string& out_dir,
                       const std::string& title);

}  // namespace hgf::eval
