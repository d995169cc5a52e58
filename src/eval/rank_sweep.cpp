#include "eval/rank_sweep.hpp"

#include <algorithm>
#include <filesystem>
#include <functional>
#include <limits>
#include <map>
#include <optional>
#include <sstream>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/progress.hpp"
#include "eval/metrics.hpp"
#include "labels/gripper.hpp"
#include "render/plot.hpp"

namespace hgf::eval {

namespace sfs = std::filesystem;

namespace {

constexpr size_t kTop = 10;  // success@10's grasps, as evaluate() tallies them

std::vector<Eigen::Vector3d> contact_vertices(const RankingCase& c, double threshold) {
  std::vector<Eigen::Vector3d> out;
  for (size_t v = 0; v < c.hand_vertices.size(); ++v)
    if (c.contact_prob[v] >= threshold) out.push_back(c.hand_vertices[v]);
  return out;
}

void check_case(const RankingCase& c) {
  check(c.outcomes.size() == c.generated.size(), "rank sweep",
        "sample " + std::to_string(c.index) + " has " + std::to_string(c.outcomes.size()) +
            " outcomes for " + std::to_string(c.generated.size()) + " grasps");
  check(c.contact_prob.size() == c.hand_vertices.size(), "rank sweep",
        "sample " + std::to_string(c.index) + " has " + std::to_string(c.contact_prob.size()) +
            " contact probabilities for " + std::to_string(c.hand_vertices.size()) + " vertices");
}

// Running totals of one ranking over the cases.
struct Tally {
  int64_t cases = 0, top1 = 0, trials = 0, success = 0;
  void add(const std::vector<int>& order, const std::vector<sim::Outcome>& outcomes) {
    ++cases;
    const size_t n = std::min(kTop, order.size());
    for (size_t k = 0; k < n; ++k) {
      const bool held = outcomes[static_cast<size_t>(order[k])] == sim::Outcome::Success;
      top1 += k == 0 && held;
      ++trials;
      success += held;
    }
  }
  RankRates rates() const {
    auto pct = [](double a, double b) {
      return b > 0 ? 100.0 * a / b : std::numeric_limits<double>::quiet_NaN();
    };
    const auto n = static_cast<double>(cases);
    return {pct(static_cast<double>(top1), n),
            pct(static_cast<double>(success), static_cast<double>(trials)),
            pct(static_cast<double>(success), static_cast<double>(kTop) * n),
            cases ? static_cast<double>(trials) / n : 0.0};
  }
};

std::string fixed(double x, int digits) {
  return std::isfinite(x) ? format_fixed(x, digits) : "—";
}

}  // namespace

RankPoint score_ranking(const std::vector<RankingCase>& cases, const RankOptions& o,
                        const std::vector<std::vector<double>>* density,
                        std::vector<double>* criteria) {
  o.validate("rank sweep");
  check(!density || density->size() == cases.size(), "rank sweep",
        "expected one density vector per case (" + std::to_string(cases.size()) + "), got " +
            std::to_string(density ? density->size() : 0));
  const auto& g = labels::default_gripper();
  Tally rgb, depth;
  if (criteria) criteria->clear();
  for (size_t i = 0; i < cases.size(); ++i) {
    const auto& c = cases[i];
    check_case(c);
    const auto d = density ? (*density)[i] : grasp_density(c.generated);
    const auto contacts = contact_vertices(c, o.contact_threshold);
    const auto held = rgb.success + depth.success;
    rgb.add(rank_grasps(c.generated, d, contacts, {}, false, g, o).order, c.outcomes);
    const auto observed = drop_hand_points(c.scene, c.hand_vertices, o.hand_clearance);
    depth.add(rank_grasps(c.generated, d, contacts, observed, true, g, o).order, c.outcomes);
    if (criteria)
      criteria->push_back(100.0 * static_cast<double>(rgb.success + depth.success - held) /
                          (2.0 * kTop));
  }
  return {o, rgb.rates(), depth.rates()};
}

RankSweep sweep_ranking_cases(const std::vector<RankingCase>& cases, const RankSweepOptions& o,
                              bool quiet) {
  for (const auto& [name, n] : std::vector<std::pair<const char*, size_t>>{
           {"contact_sigmas", o.contact_sigmas.size()},
           {"contact_thresholds", o.contact_thresholds.size()},
           {"density_powers", o.density_powers.size()},
           {"max_collision_points", o.max_collision_points.size()},
           {"box_inflations", o.box_inflations.size()},
           {"hand_clearances", o.hand_clearances.size()},
           {"collision_at_max_opening", o.collision_at_max_opening.size()},
           {"contact_obstacles", o.contact_obstacles.size()}})
    check(n > 0, std::string("rank sweep:") + name, "every option needs at least one value");
  check(!cases.empty(), "rank sweep",
        "no simulated samples (the split's objects are not analytic solids, or it is empty)");
  for (const auto& c : cases) check_case(c);
  // The shared options decide the scores, the check's options which grasps are feasible, each
  // independently of the other inside rank_grasps (the check reads the contact vertices only
  // with contact_obstacles, so only then through the threshold): each half is computed once per
  // case and value, and a point's order is ranked_order over the two combined — what
  // rank_grasps returns with the point's options (tests/eval/test_rank_sweep.cpp checks it).
  std::vector<RankOptions> shared, checks;
  for (double sigma : o.contact_sigmas)
    for (double thr : o.contact_thresholds)
      for (double p : o.density_powers) {
        RankOptions r = o.current;
        r.contact_sigma = sigma, r.contact_threshold = thr, r.density_power = p;
        r.validate("rank sweep");
        shared.push_back(r);
      }
  for (bool obstacles : o.contact_obstacles)
    for (int mcp : o.max_collision_points)
      for (double infl : o.box_inflations)
        for (double clear : o.hand_clearances)
          for (bool full : o.collision_at_max_opening) {
            RankOptions r = o.current;
            r.contact_obstacles = obstacles;
            r.max_collision_points = mcp, r.box_inflation = infl, r.hand_clearance = clear;
            r.collision_at_max_opening = full;
            r.validate("rank sweep");
            checks.push_back(r);
          }
  const std::vector<double>& thresholds = o.contact_thresholds;
  auto threshold_index = [&](double thr) {
    return static_cast<size_t>(std::find(thresholds.begin(), thresholds.end(), thr) -
                               thresholds.begin());
  };
  const auto& g = labels::default_gripper();
  const size_t C = cases.size(), T = thresholds.size();
  std::vector<std::vector<double>> density(C);
  // score[s][c]: case c's scores under shared option s. infeasible_depth[d][t][c] (t: the
  // contact threshold's index, 0 alone without contact_obstacles) and infeasible_rgb[d][t][c]
  // (contact_obstacles only): one byte per grasp, bit 0 colliding or too wide, bit 1 contact-
  // colliding.
  using Flags = std::vector<uint8_t>;
  std::vector<std::vector<std::vector<double>>> score(shared.size(),
                                                      std::vector<std::vector<double>>(C));
  std::vector<std::vector<std::vector<Flags>>> infeasible_depth(checks.size()),
      infeasible_rgb(checks.size());
  for (size_t d = 0; d < checks.size(); ++d) {
    const size_t n = checks[d].contact_obstacles ? T : 1;
    infeasible_depth[d].assign(n, std::vector<Flags>(C));
    if (checks[d].contact_obstacles) infeasible_rgb[d].assign(n, std::vector<Flags>(C));
  }
  auto flags = [](const Ranking& r) {
    Flags f(r.scores.size());
    for (size_t i = 0; i < f.size(); ++i)
      f[i] = static_cast<uint8_t>((r.scores[i].colliding || r.scores[i].too_wide ? 1 : 0) |
                                  (r.scores[i].contact_colliding ? 2 : 0));
    return f;
  };
  std::optional<Progress> bar;
  if (!quiet) bar.emplace("rank sweep", static_cast<int64_t>(C), "samples");
  for (size_t c = 0; c < C; ++c) {
    const auto& k = cases[c];
    density[c] = grasp_density(k.generated);
    std::vector<std::vector<Eigen::Vector3d>> contacts(T);
    for (size_t t = 0; t < T; ++t) contacts[t] = contact_vertices(k, thresholds[t]);
    for (size_t s = 0; s < shared.size(); ++s) {
      RankOptions r = shared[s];
      r.contact_obstacles = false;  // the scores alone
      const auto ranked = rank_grasps(
          k.generated, density[c], contacts[threshold_index(r.contact_threshold)], {}, false, g, r);
      for (const auto& x : ranked.scores) score[s][c].push_back(x.score);
    }
    std::map<double, std::vector<Eigen::Vector3d>> observed;
    for (size_t d = 0; d < checks.size(); ++d) {
      const double clear = checks[d].hand_clearance;
      if (!observed.count(clear))
        observed[clear] = drop_hand_points(k.scene, k.hand_vertices, clear);
      for (size_t t = 0; t < infeasible_depth[d].size(); ++t) {
        const std::vector<Eigen::Vector3d> none,
            &v = checks[d].contact_obstacles ? contacts[t] : none;
        infeasible_depth[d][t][c] =
            flags(rank_grasps(k.generated, density[c], v, observed[clear], true, g, checks[d]));
        if (checks[d].contact_obstacles)
          infeasible_rgb[d][t][c] =
              flags(rank_grasps(k.generated, density[c], v, {}, false, g, checks[d]));
      }
    }
    if (bar) bar->advance(1);
  }
  if (bar) bar->finish();
  RankSweep out;
  out.cases = static_cast<int64_t>(C);
  int64_t held = 0, total = 0;
  double oracle = 0;
  for (const auto& k : cases) {
    const auto n = std::count(k.outcomes.begin(), k.outcomes.end(), sim::Outcome::Success);
    held += n;
    total += static_cast<int64_t>(k.outcomes.size());
    oracle += static_cast<double>(std::min<int64_t>(n, kTop)) / kTop;
  }
  out.success_all = total ? 100.0 * static_cast<double>(held) / static_cast<double>(total) : 0;
  out.oracle_at_10 = 100.0 * oracle / static_cast<double>(C);
  // ranked_order over the scores of `sc` with the feasibility of `f` (none: all feasible).
  auto order = [](const std::vector<double>& sc, const Flags* f, const RankOptions& r) {
    std::vector<GraspScore> combined(sc.size());
    for (size_t i = 0; i < sc.size(); ++i) {
      combined[i].score = sc[i];
      combined[i].colliding = f && ((*f)[i] & 1);
      combined[i].contact_colliding = f && ((*f)[i] & 2);
    }
    return ranked_order(combined, r);
  };
  for (size_t s = 0; s < shared.size(); ++s) {
    const size_t t_s = threshold_index(shared[s].contact_threshold);
    Tally rgb_unchecked;  // the RGB ranking of every check without contact_obstacles
    for (size_t c = 0; c < C; ++c)
      rgb_unchecked.add(order(score[s][c], nullptr, shared[s]), cases[c].outcomes);
    for (size_t d = 0; d < checks.size(); ++d) {
      RankOptions r = shared[s];
      r.contact_obstacles = checks[d].contact_obstacles;
      r.max_collision_points = checks[d].max_collision_points;
      r.box_inflation = checks[d].box_inflation;
      r.hand_clearance = checks[d].hand_clearance;
      r.collision_at_max_opening = checks[d].collision_at_max_opening;
      const size_t t = r.contact_obstacles ? t_s : 0;
      Tally depth, rgb;
      for (size_t c = 0; c < C; ++c) {
        depth.add(order(score[s][c], &infeasible_depth[d][t][c], r), cases[c].outcomes);
        if (r.contact_obstacles)
          rgb.add(order(score[s][c], &infeasible_rgb[d][t][c], r), cases[c].outcomes);
      }
      out.points.push_back(
          {r, r.contact_obstacles ? rgb.rates() : rgb_unchecked.rates(), depth.rates()});
    }
  }
  for (size_t k = 1; k < out.points.size(); ++k)
    if (out.points[k].criterion() > out.points[out.best].criterion()) out.best = k;
  std::vector<double> now, chosen, ones(C, 1.0);
  std::vector<int64_t> objects;
  for (const auto& k : cases) objects.push_back(k.object);
  out.current = score_ranking(cases, o.current, &density, &now);
  score_ranking(cases, out.points[out.best].rank, &density, &chosen);
  out.gain = paired_ratio(now, ones, chosen, ones, objects);
  return out;
}

RankSweep sweep_ranking(model::GraspModel& m, const data::Dataset& ds, const RankSweepOptions& o,
                        bool quiet) {
  check(o.eval.simulate && !o.eval.sim_ranked_only, "rank sweep",
        "the sweep needs every generated grasp simulated (simulate, not sim_ranked_only)");
  std::vector<RankingCase> cases;
  auto e = o.eval;
  e.rank = o.current;  // its own rankings (unused here) as the model ranks now
  e.on_ranking_case = [&](RankingCase&& c) { cases.push_back(std::move(c)); };
  evaluate(m, ds, e, "rank sweep", quiet);
  return sweep_ranking_cases(cases, o, quiet);
}

void write_rank_sweep(const RankSweep& s, const RankSweepOptions& o, const std::string& out_dir,
                      const std::string& title) {
  check(!s.points.empty(), "rank sweep", "no points to write");
  std::error_code ec;
  sfs::create_directories(out_dir, ec);
  check(!ec, out_dir, "cannot create the sweep folder: " + ec.message());
  auto rates_json = [](const RankRates& r) {
    auto num = [](double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(); };
    return nlohmann::json{{"success_at_1", num(r.success_at_1)},
                          {"success_at_10", num(r.success_at_10)},
                          {"filled_at_10", num(r.filled_at_10)},
                          {"mean_kept", r.mean_kept}};
  };
  std::ostringstream jl;
  for (size_t k = 0; k < s.points.size(); ++k) {
    const auto& p = s.points[k];
    jl << nlohmann::json({{"ranking", p.rank.to_json()},
                          {"rgb", rates_json(p.rgb)},
                          {"depth", rates_json(p.depth)},
                          {"criterion", p.criterion()},
                          {"best", k == s.best}})
              .dump()
       << "\n";
  }
  fs::write_file_atomic((sfs::path(out_dir) / "rank_sweep.jsonl").string(), jl.str());

  auto options = [](const RankOptions& r) {
    return format_number(r.contact_sigma) + " | " + format_number(r.contact_threshold) + " | " +
           format_number(r.density_power) + " | " + std::to_string(r.max_collision_points) + " | " +
           format_number(r.box_inflation) + " | " + format_number(r.hand_clearance) + " | " +
           (r.collision_at_max_opening ? "yes" : "no") + " | " +
           (r.contact_obstacles ? "yes" : "no");
  };
  auto row = [&](const std::string& label, const RankPoint& p) {
    return "| " + label + " | " + options(p.rank) + " | " + fixed(p.rgb.success_at_1, 1) + " | " +
           fixed(p.rgb.success_at_10, 1) + " | " + fixed(p.depth.success_at_1, 1) + " | " +
           fixed(p.depth.success_at_10, 1) + " | " + fixed(p.depth.mean_kept, 2) + " | " +
           fixed(p.criterion(), 2) + " |\n";
  };
  const std::string head =
      "| | contact σ (m) | contact threshold | density power | max collision points | box "
      "inflation "
      "(m) | hand clearance (m) | collision at max opening | contact obstacles | success@1 | "
      "success@10 | RGB-D success@1 | RGB-D success@10 | RGB-D kept of 10 | criterion |\n| --- | "
      "--- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n";
  std::ostringstream md;
  md << "# " << title << "\n\nSplit `" << o.eval.split << "`, " << s.cases << " simulated samples, "
     << o.eval.sampler.grasps << " generated grasps each, every one simulated once ("
     << format_fixed(s.success_all, 1)
     << " % held); each point ranks the same grasps and reads their outcomes, so the points "
        "are paired. A perfect ranking would fill "
     << format_fixed(s.oracle_at_10, 1)
     << " % of the 10 best slots. Criterion: the mean of the RGB and the RGB-D rankings' "
        "filled success@10 (successes among the 10 best-ranked over 10 slots per sample: a "
        "filter that keeps fewer is charged for the empty slots); success@1 / @10 as eval "
        "reports them (success@10 over the kept trials). Collision at max opening: the collision "
        "boxes opened fully (as the simulator's trial starts), else at the planned width. Contact "
        "obstacles: the predicted contact vertices count as object points in the collision "
        "check, the RGB ranking's only check (its boxes opened fully).\n\n"
     << head << row("**chosen**", s.points[s.best]) << row("current", s.current)
     << "\nThe chosen point against the current options (the model's ranking.json, else "
        "RankOptions' defaults), paired by sample: criterion "
     << fixed(s.gain.diff, 2) << " ± " << fixed(s.gain.se_cluster, 2)
     << " points (standard error clustered by object, " << s.gain.clusters
     << " objects). The choice is the maximum over " << s.points.size()
     << " points of one split: the test split (an independent set of objects) is where its "
        "gain is measured.\n\n## The best 15 points\n\n"
     << head;
  std::vector<size_t> by(s.points.size());
  for (size_t k = 0; k < by.size(); ++k) by[k] = k;
  std::stable_sort(by.begin(), by.end(), [&](size_t a, size_t b) {
    return s.points[a].criterion() > s.points[b].criterion();
  });
  for (size_t k = 0; k < std::min<size_t>(15, by.size()); ++k)
    md << row(std::to_string(k + 1), s.points[by[k]]);
  // Each option's sensitivity: the best criterion among the points with each of its values.
  md << "\n## Each option's values (the best criterion among the points with that value)\n\n"
        "| option | value | best criterion | its success@10 | its RGB-D success@10 |\n"
        "| --- | --- | --- | --- | --- |\n";
  auto marginal = [&](const std::string& name, const std::vector<double>& values,
                      const std::function<double(const RankOptions&)>& get) {
    for (double v : values) {
      const RankPoint* best = nullptr;
      for (const auto& p : s.points)
        if (get(p.rank) == v && (!best || p.criterion() > best->criterion())) best = &p;
      if (!best) continue;
      md << "| " << name << " | " << format_number(v) << " | " << fixed(best->criterion(), 2)
         << " | " << fixed(best->rgb.success_at_10, 1) << " | "
         << fixed(best->depth.success_at_10, 1) << " |\n";
    }
  };
  std::vector<double> mcp(o.max_collision_points.begin(), o.max_collision_points.end()),
      full(o.collision_at_max_opening.begin(), o.collision_at_max_opening.end()),
      obstacles(o.contact_obstacles.begin(), o.contact_obstacles.end());
  marginal("contact σ (m)", o.contact_sigmas, [](const RankOptions& r) { return r.contact_sigma; });
  marginal("contact threshold", o.contact_thresholds,
           [](const RankOptions& r) { return r.contact_threshold; });
  marginal("density power", o.density_powers, [](const RankOptions& r) { return r.density_power; });
  marginal("max collision points", mcp,
           [](const RankOptions& r) { return static_cast<double>(r.max_collision_points); });
  marginal("box inflation (m)", o.box_inflations,
           [](const RankOptions& r) { return r.box_inflation; });
  marginal("hand clearance (m)", o.hand_clearances,
           [](const RankOptions& r) { return r.hand_clearance; });
  marginal("collision at max opening (1 yes, 0 no)", full,
           [](const RankOptions& r) { return r.collision_at_max_opening ? 1.0 : 0.0; });
  marginal("contact obstacles (1 yes, 0 no)", obstacles,
           [](const RankOptions& r) { return r.contact_obstacles ? 1.0 : 0.0; });
  md << "\n![the best criterion against the hand clearance, one line per box inflation]"
        "(rank_sweep.png)\n\n![the best criterion against contact σ, one line per density power]"
        "(rank_sweep_contact.png)\n";
  fs::write_file_atomic((sfs::path(out_dir) / "rank_sweep.md").string(), md.str());

  // The best criterion over the other options along x, one line per value of `line`.
  auto plot = [&](const std::string& file, const std::string& xlabel, double x_scale,
                  const std::vector<double>& xs, const std::function<double(const RankOptions&)>& x,
                  const std::string& line_name, const std::vector<double>& lines,
                  const std::function<double(const RankOptions&)>& line) {
    std::vector<render::Series> series;
    for (double l : lines) {
      render::Series se{line_name + " " + format_number(l), {}, {}};
      for (double v : xs) {
        double best = -1;
        for (const auto& q : s.points)
          if (line(q.rank) == l && x(q.rank) == v) best = std::max(best, q.criterion());
        se.x.push_back(v * x_scale);
        se.y.push_back(best);
      }
      series.push_back(std::move(se));
    }
    render::line_plot((sfs::path(out_dir) / file).string(), series,
                      {title, xlabel, "best criterion (filled success@10, %)", false, 800, 480});
  };
  plot(
      "rank_sweep.png", "hand clearance (cm)", 100, o.hand_clearances,
      [](const RankOptions& r) { return r.hand_clearance; }, "box inflation (m)", o.box_inflations,
      [](const RankOptions& r) { return r.box_inflation; });
  plot(
      "rank_sweep_contact.png", "contact σ (cm)", 100, o.contact_sigmas,
      [](const RankOptions& r) { return r.contact_sigma; }, "density power", o.density_powers,
      [](const RankOptions& r) { return r.density_power; });
}

}  // namespace hgf::eval
