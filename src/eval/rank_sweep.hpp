// The ranking's options chosen by simulation on a split (the validation split by default), not
// by habit: one evaluate() in full mode simulates every generated grasp of every sample once
// (EvalOptions::on_ranking_case), then the grasps are ranked again under every point of a grid
// of RankOptions and each point's success@1 / @10 is read off the stored outcomes — in full
// mode a grasp's trial does not depend on the ranking (its batch position, which seeds the
// shake, is its index among the generated; the simulator opens the gripper fully and closes
// until contact), so every point is scored on the same trials, paired. (`eval
// --sim-ranked-only` seeds by rank position instead, so it does not reproduce these numbers
// exactly.) The choice is made with the default gripper and the procedural hand (synth data).
//
// The grid is the product of the options both rankings share (contact σ, contact threshold,
// density power) and the options of the collision check (the contact vertices as obstacles,
// collision points tolerated, box inflation; and of the depth check alone: hand clearance, boxes
// at the planned width or opened fully). Without contact obstacles the RGB ranking has no check. A
// point's criterion is the mean of the RGB and the RGB-D rankings' *filled* success@10: successes
// among the 10 best-ranked grasps over 10 slots per sample, so a filter that keeps fewer than 10
// grasps is charged for the empty slots (success@10 as eval reports it, over the kept trials only,
// would reward dropping grasps). The chosen point is the one with the highest criterion. Writes
// rank_sweep.md (the chosen and the current defaults, the best 15 points, each option's best
// value), rank_sweep.jsonl (one line per point), rank_sweep.png (the best criterion against the
// hand clearance per box inflation) and rank_sweep_contact.png (against contact σ per density
// power).
#pragma once

#include <string>
#include <vector>

#include "eval/compare.hpp"
#include "eval/evaluate.hpp"

namespace hgf::eval {

struct RankSweepOptions {
  std::vector<double> contact_sigmas{0.015, 0.02, 0.03, 0.05};  // m
  std::vector<double> contact_thresholds{0.3, 0.5, 0.7};
  std::vector<double> density_powers{0.5, 1.0, 2.0, 4.0};
  std::vector<int> max_collision_points{0, 1, 3};
  std::vector<double> box_inflations{0.0, 0.003, 0.006, 0.01};    // m
  std::vector<double> hand_clearances{0.01, 0.015, 0.02, 0.025};  // m
  std::vector<bool> collision_at_max_opening{false, true};
  // Off alone by default: on the bundled model it won on validation and lost on the held-out
  // catalogue (docs/results/contact-obstacles); {false, true} tries it.
  std::vector<bool> contact_obstacles{false};
  // The baseline the choice is measured against: how the model ranks now (its ranking.json, or
  // RankOptions' defaults). The grid's other fields (top_k, keep_infeasible) are its too.
  RankOptions current;
  EvalOptions eval = [] {
    EvalOptions e;
    e.split = "val";
    e.max_samples = 120;
    e.simulate = true;
    e.sim_ranked_only = false;  // every generated grasp: any ranking's top 10 is simulated
    e.baselines = false;        // the prior and the template do not depend on the ranking
    e.sim_max_labels = 1;       // neither do the labels
    return e;
  }();
};

// One ranking's rates over the cases (%), and the kept grasps.
struct RankRates {
  double success_at_1 = 0;   // the best-ranked grasp held (a sample with none kept: a miss)
  double success_at_10 = 0;  // of the trials among the ≤ 10 best-ranked (eval's success@10)
  double filled_at_10 = 0;   // successes among the 10 best-ranked over 10 slots per sample
  double mean_kept = 0;      // grasps among the 10 best-ranked, mean over samples (≤ 10)
};

struct RankPoint {
  RankOptions rank;
  // The ranking without depth (the shared options, and with contact_obstacles the tolerated
  // points and the box inflation) and with it.
  RankRates rgb, depth;
  double criterion() const { return 0.5 * (rgb.filled_at_10 + depth.filled_at_10); }
};

// The rates of ranking `cases` under `o` (both rankings: what evaluate() reports for them).
// With `density` (one vector per case, grasp_density of its grasps) the density is not
// computed again.
// `criteria`, when given, receives each case's criterion (%, the mean of its two filled@10).
RankPoint score_ranking(const std::vector<RankingCase>& cases, const RankOptions& o,
                        const std::vector<std::vector<double>>* density = nullptr,
                        std::vector<double>* criteria = nullptr);

struct RankSweep {
  std::vector<RankPoint> points;  // the grid, shared options outermost
  size_t best = 0;                // the highest criterion (first in grid order on ties)
  RankPoint current;              // RankSweepOptions::current on the same cases
  int64_t cases = 0;              // simulated samples
  double success_all = 0;         // % of all generated grasps that held
  double oracle_at_10 = 0;        // % filled@10 a perfect ranking reaches (min(10, held) / 10)
  // The chosen point's criterion against the current options', paired by case (a = current,
  // b = chosen) with the standard error clustered by object.
  PairedRatio gain;
};

// Every point of the grid over `cases`. Throws when a list is empty or holds a value
// RankOptions::validate refuses.
RankSweep sweep_ranking_cases(const std::vector<RankingCase>& cases, const RankSweepOptions& o,
                              bool quiet = false);

// evaluate() on o.eval's split collecting the cases, then sweep_ranking_cases.
RankSweep sweep_ranking(model::GraspModel& m, const data::Dataset& ds, const RankSweepOptions& o,
                        bool quiet = false);

void write_rank_sweep(const RankSweep& s, const RankSweepOptions& o, const std::string& out_dir,
                      const std::string& title);

}  // namespace hgf::eval
