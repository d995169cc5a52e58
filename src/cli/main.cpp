// hograspflow: the command-line entry point. Each pipeline stage adds its sub-command here;
// every failure surfaces as "error: <where>: <what>" and exit code 1 (2 for usage errors).
#include <ATen/ATen.h>

#include <CLI/CLI.hpp>
#include <cmath>
#include <iostream>
#include <nlohmann/json.hpp>

#include "core/error.hpp"
#include "core/runtime.hpp"
#include "geometry/igso3.hpp"
#include "geometry/so3.hpp"

namespace {

void print_version(const hgf::RuntimeInfo& info) {
  std::cout << "hograspflow " << HGF_VERSION << "\n"
            << "libtorch    " << info.torch << "\n"
            << "threads     " << info.threads << " (" << info.threads_src << ")\n"
            << "blas        " << info.blas << "\n";
}

// `hograspflow igso3`: draws IGSO(3)(ε) samples and compares their angle distribution with the
// analytic density (a live check of the geometry core, printed as JSON).
int run_igso3(double eps, int64_t n, uint64_t seed) {
  hgf::check(n >= 100 && n <= 10'000'000, "igso3 --samples",
             "expected 100..1e7, got " + std::to_string(n));
  auto gen = at::make_generator<at::CPUGeneratorImpl>(seed);
  const auto e = at::full({n}, eps, at::kDouble);
  const auto phi = hgf::igso3::sample(e, gen);
  const auto w = std::get<0>(at::sort(phi.norm(2, -1)));
  // Analytic CDF at the sorted samples by trapezoid quadrature of the angle density.
  const int64_t G = 20000;
  const double wmax = w[-1].item<double>();
  const auto grid = at::linspace(0, wmax, G + 1, at::kDouble);
  const auto pdf = hgf::igso3::angle_density(grid, at::full({1}, eps, at::kDouble));
  const auto cdf =
      at::cat({at::zeros({1}, at::kDouble),
               at::cumsum((pdf.narrow(0, 0, G) + pdf.narrow(0, 1, G)) / 2, 0) * (wmax / G)});
  const auto idx = at::clamp(at::searchsorted(grid, w), 0, G);
  const auto F = cdf.index_select(0, idx);
  const auto emp_hi = at::arange(1, n + 1, at::kDouble) / n;
  const double ks = at::max(at::abs(emp_hi - F)).item<double>();
  // Mean rotation angle vs the density's.
  const double mean_emp = w.mean().item<double>();
  const double mean_ana = ((grid * pdf).narrow(0, 0, G).sum() * (wmax / G)).item<double>();
  nlohmann::json out = {
      {"eps", eps},
      {"samples", n},
      {"seed", seed},
      {"mean_angle_sampled", mean_emp},
      {"mean_angle_analytic", mean_ana},
      {"ks_statistic", ks},
      {"ks_critical_1pct", 1.628 / std::sqrt(static_cast<double>(n))},
      {"score_at_median",
       hgf::igso3::score(phi.narrow(0, n / 2, 1), e.narrow(0, 0, 1)).norm().item<double>()}};
  std::cout << out.dump(2) << "\n";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "hograspflow: one RGB(-D) frame of a hand holding an object -> 6-DoF parallel-jaw grasps"};
  app.require_subcommand(0, 1);
  bool version = false;
  app.add_flag("--version", version, "print version, LibTorch, thread count and BLAS");

  auto* igso3 =
      app.add_subcommand("igso3", "sample IGSO(3)(eps) and compare with its analytic density");
  double eps = 0.1;
  int64_t samples = 20000;
  uint64_t seed = 0;
  igso3->add_option("--eps", eps, "concentration ε (= half the Brownian time)")
      ->check(CLI::Range(1e-5, 50.0));
  igso3->add_option("--samples", samples, "number of samples");
  igso3->add_option("--seed", seed, "random seed");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  try {
    const auto info = hgf::init_runtime();
    if (version || app.get_subcommands().empty()) {
      print_version(info);
      return 0;
    }
    if (igso3->parsed()) return run_igso3(eps, samples, seed);
  } catch (const hgf::Error& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
