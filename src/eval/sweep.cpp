#include "eval/sweep.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <limits>
#include <sstream>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "eval/metrics.hpp"
#include "generative/solvers.hpp"
#include "render/plot.hpp"

namespace hgf::eval {

namespace sfs = std::filesystem;

double SweepPoint::emd_symmetric() const {
  return summary.at("emd_symmetric").at("mean").get<double>();
}

double SweepPoint::success_at_10() const {
  const auto& s = summary.at("sim");
  return s.contains("success_at_10") && s.at("success_at_10").is_number()
             ? s.at("success_at_10").get<double>()
             : std::numeric_limits<double>::quiet_NaN();
}

double SweepPoint::trials_at_10() const {
  const auto& s = summary.at("sim");
  return std::isfinite(success_at_10()) ? 10.0 * s.at("samples").get<double>() : 0.0;
}

double success_noise(double success_pct, double trials) {
  const double p = (success_pct / 100.0 * trials + 1.0) / (trials + 2.0);
  return 100.0 * 2.0 * std::sqrt(2.0 * p * (1.0 - p) / std::max(trials, 1.0));
}

size_t choose_guidance(const std::vector<SweepPoint>& points, bool simulated, double& noise) {
  check(!points.empty(), "sweep-guidance", "no grid points to choose from");
  noise = 0;
  size_t top = 0;  // the highest success@10
  if (simulated) {
    for (size_t k = 0; k < points.size(); ++k)
      check(std::isfinite(points[k].success_at_10()), "sweep-guidance",
            "grid point " + std::to_string(k) + " was not simulated");
    for (size_t k = 1; k < points.size(); ++k)
      if (points[k].success_at_10() > points[top].success_at_10()) top = k;
    noise = success_noise(points[top].success_at_10(), points[top].trials_at_10());
  }
  // A point with no finite EMD (its mean over no values would read 0) cannot be the best
  // spread. On equal EMDs the point found first wins: the most successful one, then grid order.
  auto spread = [&](size_t k) {
    const auto& e = points[k].summary.at("emd_symmetric");
    const double m = points[k].emd_symmetric();
    return (e.contains("n") && e.at("n").get<int64_t>() == 0) || !std::isfinite(m)
               ? std::numeric_limits<double>::infinity()
               : m;
  };
  size_t best = top;
  for (size_t k = 0; k < points.size(); ++k) {
    const bool within =
        !simulated || points[k].success_at_10() >= points[top].success_at_10() - noise;
    if (within && spread(k) < spread(best)) best = k;
  }
  return best;
}

GuidanceSweep sweep_guidance(model::GraspModel& m, const data::Dataset& ds,
                             const GuidanceSweepOptions& o, bool quiet) {
  check(!o.cfg_weights.empty() && !o.guidance_weights.empty(), "sweep-guidance",
        "need at least one CFG weight and one guidance weight");
  GuidanceSweep out;
  const bool sim = o.eval.simulate;
  for (double w : o.cfg_weights)
    for (double lambda : o.guidance_weights) {
      auto e = o.eval;
      e.sampler.cfg_weight = w;
      e.sampler.guidance.weight = lambda;
      e.sampler.guidance.enabled = lambda > 0;
      e.sampler.validate("sweep-guidance (w = " + format_fixed(w, 3) +
                         ", λ_gd = " + format_number(lambda) + ")");
      // The same sampler seed at every point: the grid differs only in the guidance.
      const auto r =
          evaluate(m, ds, e, "w " + format_fixed(w, 2) + ", λ_gd " + format_number(lambda), quiet);
      out.points.push_back({w, lambda, r.summary()});
    }
  out.best = choose_guidance(out.points, sim, out.noise);
  out.criterion = sim ? "the lowest symmetric EMD among the points whose success@10 is at most " +
                            format_fixed(out.noise, 1) +
                            " points (2 standard errors) below the best one"
                      : "the lowest symmetric EMD";
  return out;
}

void write_guidance_sweep(const GuidanceSweep& s, const GuidanceSweepOptions& o,
                          const std::string& out_dir, const std::string& title) {
  std::error_code ec;
  sfs::create_directories(out_dir, ec);
  check(!ec, out_dir, "cannot create the sweep folder: " + ec.message());
  std::ostringstream jl, md;
  for (size_t k = 0; k < s.points.size(); ++k) {
    const auto& p = s.points[k];
    jl << nlohmann::json({{"cfg_weight", p.cfg_weight},
                          {"guidance_weight", p.guidance_weight},
                          {"best", k == s.best},
                          {"summary", p.summary}})
              .dump()
       << "\n";
  }
  fs::write_file_atomic((sfs::path(out_dir) / "sweep.jsonl").string(), jl.str());
  const bool sim = o.eval.simulate;
  md << "# " << title << "\n\nSplit `" << o.eval.split << "`, "
     << (s.points.empty() ? 0 : s.points[0].summary.at("samples").get<int64_t>()) << " samples, "
     << o.eval.sampler.grasps << " grasps each, the same sampler seed at every point. CFG w: "
     << "(1 − w) f_uncond + w f_cond (w = 1: the conditional field alone, no unconditional "
        "pass); λ_gd: the approach guidance step (0: off). Chosen by "
     << s.criterion
     << ".\n\n| w | λ_gd | symmetric EMD ↓ | EMD ↓ | coverage / precision (%) near ↑ |"
     << (sim ? " success@10 (%) ↑ |" : "") << "\n| --- | --- | --- | --- | --- |"
     << (sim ? " --- |" : "") << "\n";
  for (size_t k = 0; k < s.points.size(); ++k) {
    const auto& p = s.points[k];
    const auto& j = p.summary;
    const std::string b = k == s.best ? "**" : "";
    md << "| " << b << format_fixed(p.cfg_weight, 2) << b << " | " << b
       << format_number(p.guidance_weight) << b << " | " << b << format_fixed(p.emd_symmetric(), 4)
       << b << " | " << format_fixed(j.at("emd").at("mean").get<double>(), 4) << " | "
       << format_fixed(j.at("coverage_near").get<double>(), 1) << " / "
       << format_fixed(j.at("precision_near").get<double>(), 1) << " |";
    if (sim) md << " " << format_fixed(p.success_at_10(), 1) << " |";
    md << "\n";
  }
  if (!s.points.empty()) {
    const auto& b = s.points[s.best];
    md << "\nChosen: w = " << format_fixed(b.cfg_weight, 2)
       << ", λ_gd = " << format_number(b.guidance_weight) << " (symmetric EMD "
       << format_fixed(b.emd_symmetric(), 4) << ").\n";
  }
  md << "\n![symmetric EMD against w](sweep.png)\n";
  fs::write_file_atomic((sfs::path(out_dir) / "sweep.md").string(), md.str());
  std::vector<render::Series> series;
  for (double lambda : o.guidance_weights) {
    render::Series se{"λ_gd = " + format_number(lambda), {}, {}};
    for (const auto& p : s.points)
      if (p.guidance_weight == lambda) {
        se.x.push_back(p.cfg_weight);
        se.y.push_back(p.emd_symmetric());
      }
    series.push_back(std::move(se));
  }
  render::line_plot((sfs::path(out_dir) / "sweep.png").string(), series,
                    {title, "CFG weight w", "symmetric EMD (m + rad)", false, 800, 480});
}

int64_t StepsPoint::passes() const {
  return steps * (generative::parse_ode_solver(solver) == generative::OdeSolver::RK4 ? 4 : 1);
}

namespace {

double summary_number(const nlohmann::json& summary, const char* block, const char* key) {
  const auto& b = summary.at(block);
  return b.contains(key) && b.at(key).is_number() ? b.at(key).get<double>()
                                                  : std::numeric_limits<double>::quiet_NaN();
}

double success10(const StepsPoint& p) {
  return summary_number(p.summary, "sim", "success_at_10");
}
double emd_sym(const StepsPoint& p) {
  return summary_number(p.summary, "emd_symmetric", "mean");
}

// Trials behind a point's success@10: 10 per simulated sample (fewer only when fewer were kept).
double trials10(const StepsPoint& p) {
  return 10.0 * summary_number(p.summary, "sim", "samples");
}

}  // namespace

StepsSweep sweep_steps(model::GraspModel& m, const data::Dataset& ds, const StepsSweepOptions& o,
                       bool quiet) {
  check(!o.solvers.empty() && !o.steps.empty(), "sweep-steps",
        "need at least one solver and one step count");
  check(m->config().method == model::Method::Flow, "sweep-steps",
        "the model is a diffusion model: its SDE steps are not an ODE solver's (flow models only)");
  StepsSweep out;
  const bool sim = o.eval.simulate;
  auto run = [&](const std::string& solver, int64_t steps) {
    auto e = o.eval;
    e.sampler.ode.solver = generative::parse_ode_solver(solver, "sweep-steps: solver");
    e.sampler.ode.steps = steps;
    e.sampler.ode.grid.clear();
    e.sampler.validate("sweep-steps (" + solver + ", " + std::to_string(steps) + " steps)");
    const auto t0 = std::chrono::steady_clock::now();
    const auto r = evaluate(m, ds, e, solver + " " + std::to_string(steps), quiet);
    StepsPoint p{solver, steps, r.summary(),
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()};
    return p;
  };
  bool have_reference = false;
  for (const auto& solver : o.solvers)
    for (int64_t steps : o.steps) {
      out.points.push_back(run(solver, steps));
      if (solver == o.reference_solver && steps == o.reference_steps) {
        out.reference = out.points.size() - 1;
        have_reference = true;
      }
    }
  if (!have_reference) {
    out.points.push_back(run(o.reference_solver, o.reference_steps));
    out.reference = out.points.size() - 1;
  }
  const auto& ref = out.points[out.reference];
  if (sim) {
    out.noise = success_noise(success10(ref), trials10(ref));
    out.criterion = "the fewest DiT passes whose success@10 is at most " +
                    format_fixed(out.noise, 1) + " points (2 standard errors) below " + ref.solver +
                    " " + std::to_string(ref.steps) +
                    "'s and whose symmetric EMD is within 1 % of it";
  } else {
    out.criterion = "the fewest DiT passes whose symmetric EMD is within 1 % of " + ref.solver +
                    " " + std::to_string(ref.steps) + "'s";
  }
  // The EMD always counts: the top-ranked grasps that success@10 tries sit in the densest modes
  // and hold with very few steps, while the set as a whole (its spread over the modes) is
  // still far from the converged one.
  auto acceptable = [&](const StepsPoint& q) {
    return emd_sym(q) <= 1.01 * emd_sym(ref) &&
           (!sim || success10(q) >= success10(ref) - out.noise);
  };
  out.chosen = out.reference;
  for (size_t k = 0; k < out.points.size(); ++k) {
    const auto& q = out.points[k];
    const auto& c = out.points[out.chosen];
    if (acceptable(q) &&
        (q.passes() < c.passes() || (q.passes() == c.passes() && emd_sym(q) < emd_sym(c))))
      out.chosen = k;
  }
  return out;
}

void write_steps_sweep(const StepsSweep& s, const StepsSweepOptions& o, const std::string& out_dir,
                       const std::string& title) {
  std::error_code ec;
  sfs::create_directories(out_dir, ec);
  check(!ec, out_dir, "cannot create the sweep folder: " + ec.message());
  const bool sim = o.eval.simulate;
  std::ostringstream jl, md;
  for (size_t k = 0; k < s.points.size(); ++k) {
    const auto& p = s.points[k];
    jl << nlohmann::json({{"solver", p.solver},
                          {"steps", p.steps},
                          {"dit_passes", p.passes()},
                          {"seconds", p.seconds},
                          {"reference", k == s.reference},
                          {"chosen", k == s.chosen},
                          {"summary", p.summary}})
              .dump()
       << "\n";
  }
  fs::write_file_atomic((sfs::path(out_dir) / "steps.jsonl").string(), jl.str());
  const auto& ref = s.points[s.reference];
  md << "# " << title << "\n\nSplit `" << o.eval.split << "`, "
     << ref.summary.at("samples").get<int64_t>() << " samples, " << o.eval.sampler.grasps
     << " grasps each, the same samples and sampler seed at every point (cfg_weight "
     << o.eval.sampler.cfg_weight << ", approach guidance "
     << (o.eval.sampler.guidance.enabled ? "on" : "off")
     << "). DiT passes per grasp: steps for Euler, 4 × steps for RKMK4."
     << (sim ? " Simulated: the 10 best-ranked grasps of every sample (ranked as `infer` ranks "
               "them), in MuJoCo (docs/simulation.md)."
             : "")
     << " TA depends on the perception only, not on the sampler; it is listed to show that.\n\n"
     << "Chosen: " << s.criterion << ".\n\n"
     << "| solver | steps | DiT passes | " << (sim ? "success@1 ↑ | success@10 ↑ | " : "")
     << "symmetric EMD ↓ | EMD ↓ | coverage / precision near (%) ↑ | TA top-1 (%) | seconds |\n"
     << "| --- | --- | --- | " << (sim ? "--- | --- | " : "") << "--- | --- | --- | --- | --- |\n";
  for (size_t k = 0; k < s.points.size(); ++k) {
    const auto& p = s.points[k];
    const auto& j = p.summary;
    const std::string b = k == s.chosen ? "**" : "";
    md << "| " << b << p.solver << b << (k == s.reference ? " (reference)" : "") << " | " << b
       << p.steps << b << " | " << p.passes() << " | ";
    if (sim)
      md << format_fixed(summary_number(j, "sim", "success_at_1"), 1) << " | "
         << format_fixed(success10(p), 1) << " | ";
    md << format_fixed(emd_sym(p), 4) << " | "
       << format_fixed(j.at("emd").at("mean").get<double>(), 4) << " | "
       << format_fixed(j.at("coverage_near").get<double>(), 1) << " / "
       << format_fixed(j.at("precision_near").get<double>(), 1) << " | "
       << format_fixed(j.at("ta_top1").get<double>(), 1) << " | " << format_fixed(p.seconds, 0)
       << " |\n";
  }
  md << "\n"
     << (sim ? "![success@10 against DiT passes](steps.png)\n\n" : "")
     << "![symmetric EMD against DiT passes](steps_emd.png)\n";
  fs::write_file_atomic((sfs::path(out_dir) / "steps.md").string(), md.str());
  auto plot = [&](const std::string& file, const std::string& ylabel,
                  double (*value)(const StepsPoint&)) {
    std::vector<render::Series> series;
    for (const auto& solver : o.solvers) {
      render::Series se{solver, {}, {}};
      for (const auto& p : s.points)
        if (p.solver == solver) {
          se.x.push_back(static_cast<double>(p.passes()));
          se.y.push_back(value(p));
        }
      series.push_back(std::move(se));
    }
    render::line_plot((sfs::path(out_dir) / file).string(), series,
                      {title, "DiT passes per grasp", ylabel, false, 800, 480});
  };
  if (sim) plot("steps.png", "success@10 (%)", success10);
  plot("steps_emd.png", "symmetric EMD (m + rad)", emd_sym);
}

}  // namespace hgf::eval
