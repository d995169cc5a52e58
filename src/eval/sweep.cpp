#include "eval/sweep.hpp"

#include <cmath>
#include <filesystem>
#include <limits>
#include <sstream>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "eval/metrics.hpp"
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

GuidanceSweep sweep_guidance(model::GraspModel& m, const data::Dataset& ds,
                             const GuidanceSweepOptions& o, bool quiet) {
  check(!o.cfg_weights.empty() && !o.guidance_weights.empty(), "sweep-guidance",
        "need at least one CFG weight and one guidance weight");
  GuidanceSweep out;
  const bool sim = o.eval.simulate;
  out.criterion = sim ? "success@10, then symmetric EMD" : "symmetric EMD";
  for (double w : o.cfg_weights)
    for (double lambda : o.guidance_weights) {
      auto e = o.eval;
      e.sampler.cfg_weight = w;
      e.sampler.guidance.weight = lambda;
      e.sampler.guidance.enabled = lambda > 0;
      e.sampler.validate("sweep-guidance (w = " + format_fixed(w, 3) +
                         ", λ_gd = " + std::to_string(lambda) + ")");
      // The same sampler seed at every point: the grid differs only in the guidance.
      const auto r =
          evaluate(m, ds, e, "w " + format_fixed(w, 2) + ", λ_gd " + std::to_string(lambda), quiet);
      out.points.push_back({w, lambda, r.summary()});
    }
  auto better = [&](const SweepPoint& a, const SweepPoint& b) {
    if (sim) {
      const double sa = a.success_at_10(), sb = b.success_at_10();
      if (std::isfinite(sa) && std::isfinite(sb) && sa != sb) return sa > sb;
    }
    return a.emd_symmetric() < b.emd_symmetric();
  };
  for (size_t k = 1; k < out.points.size(); ++k)
    if (better(out.points[k], out.points[out.best])) out.best = k;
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
    md << "| " << b << format_fixed(p.cfg_weight, 2) << b << " | " << b << p.guidance_weight << b
       << " | " << b << format_fixed(p.emd_symmetric(), 4) << b << " | "
       << format_fixed(j.at("emd").at("mean").get<double>(), 4) << " | "
       << format_fixed(j.at("coverage_near").get<double>(), 1) << " / "
       << format_fixed(j.at("precision_near").get<double>(), 1) << " |";
    if (sim) md << " " << format_fixed(p.success_at_10(), 1) << " |";
    md << "\n";
  }
  if (!s.points.empty()) {
    const auto& b = s.points[s.best];
    md << "\nChosen: w = " << format_fixed(b.cfg_weight, 2) << ", λ_gd = " << b.guidance_weight
       << " (symmetric EMD " << format_fixed(b.emd_symmetric(), 4) << ").\n";
  }
  md << "\n![symmetric EMD against w](sweep.png)\n";
  fs::write_file_atomic((sfs::path(out_dir) / "sweep.md").string(), md.str());
  std::vector<render::Series> series;
  for (double lambda : o.guidance_weights) {
    render::Series se{"λ_gd = " + std::to_string(lambda), {}, {}};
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

}  // namespace hgf::eval
