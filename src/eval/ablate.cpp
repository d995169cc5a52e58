#include "eval/ablate.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <optional>
#include <sstream>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/json_io.hpp"
#include "data/synth.hpp"
#include "eval/baselines.hpp"
#include "eval/noise_curve.hpp"
#include "eval/report.hpp"

namespace hgf::eval {

namespace sfs = std::filesystem;

nlohmann::json AblateBudget::to_json() const {
  nlohmann::json j = {
      {"budget", name},           {"samples", samples},
      {"data_seed", data_seed},   {"hand_noise", data::hand_noise(hand_noise).to_json()},
      {"train", train.to_json()}, {"eval", eval.to_json()}};
  // Only when set: folders without overrides keep the keys they always had (noise-curve compares
  // budgets key by key).
  if (!train_overrides.is_null()) j["train_overrides"] = train_overrides;
  if (instances_per_family != kDefaultInstancesPerFamily)
    j["instances_per_family"] = instances_per_family;
  return j;
}

namespace {

// Refuses nulls (a merge patch's "delete", which would bring back a default unseen) anywhere.
void check_no_null(const nlohmann::json& j, const std::string& where, const std::string& path) {
  check(!j.is_null(), where, "field '" + path + "' is null: give the value to use");
  if (j.is_object())
    for (const auto& [k, v] : j.items()) check_no_null(v, where, path.empty() ? k : path + "." + k);
}

}  // namespace

void override_training(AblateBudget& b, const nlohmann::json& overrides, const std::string& where) {
  check(overrides.is_object(), where,
        "the training overrides must be a JSON object of training-config fields");
  check_no_null(overrides, where, "");
  if (overrides.contains("model") && overrides["model"].is_object())
    for (const char* own : {"method", "variant"})
      check(!overrides["model"].contains(own), where,
            std::string("field 'model.") + own +
                "' is each ablation run's own (--variants chooses the runs), not an override");
  auto j = b.train.to_json();
  // A preset names the whole DiT size: the budget's explicit dim/depth/heads would otherwise
  // override it (from_json applies the preset first), so they go, and the override's own
  // fields apply on top of the preset.
  const auto& m = overrides.contains("model") ? overrides["model"] : nlohmann::json();
  if (m.is_object() && m.contains("dit") && m["dit"].is_object() && m["dit"].contains("preset"))
    j["model"]["dit"] = nlohmann::json::object();
  j.merge_patch(overrides);
  b.train = train::TrainConfig::from_json(j, where);  // unknown fields and ranges named there
  if (b.train_overrides.is_null())
    b.train_overrides = overrides;
  else
    b.train_overrides.merge_patch(overrides);  // a second call adds to the first
}

void check_same_runs(const nlohmann::json& before, const nlohmann::json& now,
                     const std::string& where) {
  check(before.is_object(), where, "not a JSON object: an ablation folder's configuration");
  const auto overrides = [](const nlohmann::json& j) {
    return j.contains("train_overrides") ? j["train_overrides"] : nlohmann::json();
  };
  const auto refuse = [&](const std::string& field, const std::string& was, const std::string& is) {
    throw Error(where + ": this folder's runs were made with field '" + field + "' = " + was +
                ", this run has " + is +
                ": its finished runs would be reused as they are; give another --out");
  };
  const auto shown = [](const nlohmann::json& j) { return j.is_null() ? "none" : j.dump(); };
  if (overrides(before) != overrides(now))
    refuse("train_overrides", shown(overrides(before)), shown(overrides(now)));
  // Absent: the default, which every folder written before the key existed used.
  const int instances_before = ablate_instances(before, where),
            instances_now = ablate_instances(now, "this run's budget");
  if (instances_before != instances_now)
    refuse("instances_per_family", std::to_string(instances_before), std::to_string(instances_now));
  // Leaf by leaf over the fields both record (json's == compares 1 and 1.0, 1e-3 and 0.001 as
  // equal numbers), as noise-curve compares folders.
  const auto was = config_leaves(before);
  for (const auto& [field, value] : config_leaves(now)) {
    const auto it = was.find(field);
    if (it == was.end() || it->second == value) continue;
    for (const std::string key : {"budget", "samples", "data_seed", "hand_noise", "train"})
      if (field == key || field.rfind(key + ".", 0) == 0)
        refuse(field, it->second.dump(), value.dump());
  }
}

int ablate_instances(const nlohmann::json& config, const std::string& where) {
  if (!config.is_object() || !config.contains("instances_per_family"))
    return AblateBudget::kDefaultInstancesPerFamily;
  const auto& v = config["instances_per_family"];
  // Compared as a number, as every other field is (a file may hold 48 as 48.0).
  const double x = v.is_number() ? v.get<double>() : std::nan("");
  check(x >= AblateBudget::kMinInstancesPerFamily && x <= AblateBudget::kMaxInstancesPerFamily &&
            x == std::floor(x),
        where,
        "field 'instances_per_family' must be a whole number from " +
            std::to_string(AblateBudget::kMinInstancesPerFamily) + " to " +
            std::to_string(AblateBudget::kMaxInstancesPerFamily) + ", got " + v.dump());
  return static_cast<int>(x);
}

AblateBudget ablate_budget(const std::string& name, const std::string& hand_noise) {
  AblateBudget b;
  b.name = name;
  data::hand_noise(hand_noise);  // an unknown level is an error here, before any work
  b.hand_noise = hand_noise;
  auto& t = b.train;
  t.model.perception.backbone.image_size = 96;
  t.model.perception.backbone.channels = {24, 48, 72, 96};
  t.ema = 0.999;
  t.seed = 0;
  // The committed ablation's networks: the linear taxonomy head, the image-keeping oracle and the
  // unnormalised CNN (model/config.hpp's defaults; configs/small.json uses the paper's head and
  // oracle and the GroupNorm CNN). Stated here so cached runs of this budget keep resuming with the
  // networks they hold if the defaults change.
  t.model.perception.taxonomy_head = "linear";
  t.model.perception.oracle_conditioning = "image";
  t.model.perception.backbone.norm = "none";  // configs/ablate-tuned-sigma-3000-gn.json: "group"
  if (name == "smoke") {
    b.samples = 48;
    t.steps = 12;
    t.batch = 6;
    t.grasps_per_item = 2;
    t.warmup = 2;
    t.ema = 0;
    t.log_every = 4;
    t.val_every = 6;
    t.ckpt_every = 6;
    t.val_batches = 1;
    t.loader_threads = 1;
    t.model.perception.dim = 32;
    t.model.perception.heads = 2;
    t.model.perception.backbone.image_size = 32;
    t.model.perception.backbone.channels = {8, 16};
    t.model.dit.dim = 32;
    t.model.dit.depth = 1;
    t.model.dit.heads = 2;
    t.model.dit.cond_dim = 32;
    b.eval.max_samples = 3;
    b.eval.sampler.grasps = 16;
    b.eval.sampler.ode.steps = 4;
    b.eval.sampler.sde.steps = 6;
  } else if (name == "full") {
    b.samples = 1600;
    b.data_seed = 7;
    t.steps = 1500;
    t.batch = 32;
    t.grasps_per_item = 16;
    t.warmup = 100;
    t.val_every = 250;
    t.ckpt_every = 250;
    b.eval.max_samples = 120;
  } else {
    throw Error("--budget: unknown budget '" + name + "' (expected smoke or full)");
  }
  // Re-derive the fields that depend on the perception options (DiT condition width etc.).
  t.model = model::ModelConfig::from_json(t.model.to_json(), "ablate budget " + name);
  return b;
}

namespace {

// The folder name of a variant's run and evaluation ("flow/image+codebook" → flow-image-codebook).
std::string run_tag(const std::string& name) {
  auto t = name;
  for (auto& c : t)
    if (c == '/' || c == '+') c = '-';
  return t;
}

std::string join(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : ", ") + x;
  return s;
}

bool file_exists(const sfs::path& p) {
  std::error_code ec;
  return sfs::exists(p, ec);
}

// Version of the cached per-variant evaluations (eval/<tag>.jsonl); 2 added the finger-swap
// symmetric and near-threshold metrics; 3 the sampler's and the simulator's derived random
// streams (core/rng.hpp) and the fused DiT kernels; 4 the top-1 predicted grasp type (the
// confusion matrix); 5 the rankings read the estimated hand (its contacts) and the RGB-D ranking
// drops the hand's depth points (RankOptions::hand_clearance); 6 the evaluation options in the
// header. An older cache is evaluated again (the trained run is reused), since its generated
// grasps and class logits were not stored.
constexpr int kResultFormat = 6;

// The cached evaluation at `path` when it was made by this format with these evaluation options
// (EvalOptions::to_json), else nullopt: a cache of other options (another --eval-samples,
// --simulate after --no-simulate) is not this run's result.
std::optional<EvalResult> read_result(const sfs::path& path, const nlohmann::json& options) {
  std::ifstream in(path);
  EvalResult r;
  std::string line;
  bool head = true;
  int64_t lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(line);
      if (head &&
          (j.value("format", 1) != kResultFormat || !j.contains("eval") || j["eval"] != options))
        return std::nullopt;
    } catch (const nlohmann::json::exception& e) {
      throw Error(path.string() + ":" + std::to_string(lineno) + ": " + e.what() +
                  " (delete the file to evaluate this variant again)");
    }
    if (head) {
      r.name = j.at("name");
      r.method = j.at("method");
      r.variant = j.at("variant");
      r.seconds = j.at("seconds");
      head = false;
      continue;
    }
    try {
      r.samples.push_back(SampleMetrics::from_json(j));
    } catch (const nlohmann::json::exception& e) {
      throw Error(path.string() + ":" + std::to_string(lineno) + ": " + e.what() +
                  " (delete the file to evaluate this variant again)");
    }
  }
  return r;
}

void write_result(const EvalResult& r, const nlohmann::json& options, const sfs::path& path) {
  std::ostringstream o;
  o << nlohmann::json({{"format", kResultFormat},
                       {"name", r.name},
                       {"method", r.method},
                       {"variant", r.variant},
                       {"seconds", r.seconds},
                       {"eval", options}})
           .dump()
    << "\n";
  for (const auto& s : r.samples) o << s.to_json().dump() << "\n";
  fs::write_file_atomic(path.string(), o.str());
}

std::string pct(double x) {
  return format_fixed(x, 1);
}
std::string num(double x) {
  return format_fixed(x, 3);
}

// The claims, each stated as holds / does not hold with its numbers.
std::string checks(const std::vector<EvalResult>& rs) {
  std::map<std::string, nlohmann::json> by;
  for (const auto& r : rs) by[r.method + "/" + r.variant] = r.summary();
  std::ostringstream md;
  md << "## Checks\n\n";
  int failed = 0;
  auto line = [&](bool ok, const std::string& text) {
    failed += !ok;
    md << "- " << (ok ? "**holds**: " : "**does not hold**: ") << text << "\n";
  };
  // The EMD must be far below the untrained prior's: on the finger-swap symmetric distance
  // (a swapped grasp is the same grasp), with the paper's distance stated beside it.
  for (const auto& r : rs) {
    const auto s = by[r.method + "/" + r.variant];
    const double e = s["emd_symmetric"]["mean"], pr = s["baselines"]["prior_symmetric"]["mean"],
                 tp = s["baselines"]["thumb_index_symmetric"]["mean"], ep = s["emd"]["mean"],
                 pp = s["baselines"]["prior"]["mean"];
    line(e <= 0.7 * pr && e < tp, r.name + ": symmetric EMD " + num(e) + " vs prior " + num(pr) +
                                      " (" + pct(100 * (1 - e / pr)) +
                                      "% lower; need ≥ 30%) and template " + num(tp) +
                                      "; paper-style EMD " + num(ep) + " vs prior " + num(pp) +
                                      " (" + pct(100 * (1 - ep / pp)) + "% lower)");
  }
  for (const std::string v : {"hand-only", "image", "image+codebook", "contact-oracle"}) {
    if (!by.count("flow/" + v) || !by.count("diffusion/" + v)) continue;
    const double f = by["flow/" + v]["emd"]["mean"], d = by["diffusion/" + v]["emd"]["mean"],
                 fs = by["flow/" + v]["emd_symmetric"]["mean"],
                 ds = by["diffusion/" + v]["emd_symmetric"]["mean"];
    line(f < d && fs < ds, "HOGraspFlow vs HOGraspDiff, " + v + ": EMD " + num(f) + " vs " +
                               num(d) + ", symmetric " + num(fs) + " vs " + num(ds));
  }
  for (const std::string m : {"flow", "diffusion"})
    for (const std::string v : {"image", "image+codebook"}) {
      if (!by.count(m + "/" + v) || !by.count(m + "/hand-only")) continue;
      const auto& a = by[m + "/" + v];
      const auto& h = by[m + "/hand-only"];
      const double ta = a["ta_top1"], th = h["ta_top1"], ea = a["emd"]["mean"],
                   eh = h["emd"]["mean"];
      line(ta >= th + 10 && ea < eh, m + ", " + v + " vs hand-only: TA " + pct(ta) + "% vs " +
                                         pct(th) + "% (need +10 points), EMD " + num(ea) + " vs " +
                                         num(eh));
    }
  // Simulated execution: the labels must hold (validating simulator and labels together), and
  // every model's top-ranked grasp must hold more often than the untrained prior's grasps.
  if (!rs.empty() && by[rs[0].method + "/" + rs[0].variant]["sim"]["samples"].get<int64_t>() > 0) {
    const auto& s0 = by[rs[0].method + "/" + rs[0].variant]["sim"];
    const double lab = s0["labels"].is_number() ? s0["labels"].get<double>() : 0.0;
    line(lab >= 90, "ground-truth labels hold in simulation: " + pct(lab) + "% (aim ≥ 90%)");
    for (const auto& r : rs) {
      const auto& s = by[r.method + "/" + r.variant]["sim"];
      if (!s["success_at_1"].is_number() || !s["prior"].is_number()) continue;
      const double a1 = s["success_at_1"], pr = s["prior"];
      line(a1 > pr, r.name + ": success@1 " + pct(a1) + "% vs untrained prior " + pct(pr) + "%");
    }
  }
  md << "\n"
     << (failed ? std::to_string(failed) + " check(s) do not hold; see the numbers above."
                : std::string("All checks hold."))
     << "\n";
  if (!rs.empty()) {
    const auto s = rs[0].summary();
    const double fl = s["baselines"]["gt_split_half"]["mean"], pr = s["baselines"]["prior"]["mean"],
                 fls = s["baselines"]["gt_split_half_symmetric"]["mean"],
                 prs = s["baselines"]["prior_symmetric"]["mean"];
    md << "\nFor scale: two random halves of the same ground-truth set (about half of its grasps "
          "each) are "
       << num(fl) << " apart on average (symmetric: " << num(fls) << "), only "
       << pct(100 * (1 - fl / pr)) << "% (symmetric: " << pct(100 * (1 - fls / prs))
       << "%) below the prior. The labels are spread (every contact pair contributes a circle of "
          "approach angles), so even two samples of the label distribution itself are this far "
          "apart at these set sizes; the models' EMDs (100 generated grasps against all labels) "
          "are on that scale.\n";
  }
  return md.str();
}

}  // namespace

std::vector<std::string> ablation_variants() {
  std::vector<std::string> v;
  for (const std::string method : {"diffusion", "flow"})
    for (const std::string variant : {"hand-only", "image", "image+codebook", "contact-oracle"})
      v.push_back(method + "/" + variant);
  return v;
}

std::string ablate(const AblateBudget& b, const std::string& out_dir, bool quiet,
                   const std::vector<std::string>& variants) {
  // The subset in report order, checked before any work.
  const auto all = ablation_variants();
  std::vector<std::string> chosen;
  for (const auto& v : variants) {
    auto known = std::find(all.begin(), all.end(), v) != all.end();
    check(known, "--variants", "unknown variant '" + v + "' (expected one of " + join(all) + ")");
  }
  for (const auto& v : all)
    if (variants.empty() || std::find(variants.begin(), variants.end(), v) != variants.end())
      chosen.push_back(v);
  const sfs::path out(out_dir), data_dir = out / "data";
  const auto config = out / "ablate_config.json";
  if (file_exists(config))
    check_same_runs(read_json_file(config.string(), "an ablation folder's configuration"),
                    b.to_json(), config.string());
  std::error_code ec;
  sfs::create_directories(out / "eval", ec);
  check(!ec, out_dir, "cannot create the ablation folder: " + ec.message());
  fs::write_file_atomic(config.string(), b.to_json().dump(2) + "\n");
  data::SynthRunOptions so;
  so.samples = b.samples;
  so.seed = b.data_seed;
  so.quiet = quiet;
  data::SynthOptions synth;
  synth.hand_noise = data::hand_noise(b.hand_noise);
  synth.instances_per_family = b.instances_per_family;
  data::run_synth(data_dir.string(), synth, so);
  const data::Dataset test(data_dir.string(), b.eval.split);
  check(
      test.size() > 0, data_dir.string(),
      "the " + b.eval.split + " split has no samples: too few samples for every split (--samples)");
  // A count at or above the split's evaluates the whole split: stated as 0, so that both
  // share one cache and the report does not claim more samples than there are.
  auto eval_options = b.eval;
  if (eval_options.max_samples >= test.size()) eval_options.max_samples = 0;
  // Read back as a file stores it, so that a cache compares equal to the options that made it.
  // Strict: a cache that lacks a key a later version records is evaluated again.
  const auto options = nlohmann::json::parse(eval_options.to_json().dump());
  std::vector<EvalResult> results;
  for (const auto& name : all) {
    const auto res = out / "eval" / (run_tag(name) + ".jsonl");
    if (std::find(chosen.begin(), chosen.end(), name) == chosen.end()) {
      // Not asked for: reported when an earlier run of this folder evaluated it with these
      // options, so a subset run never shrinks the report and the rest can be added later.
      if (file_exists(res)) {
        if (auto cached = read_result(res, options))
          results.push_back(std::move(*cached));
        else
          std::cerr << "ablate: " << res.string() << " was evaluated with other options or by "
                    << "an older version; left out of the report (--variants " << name
                    << " evaluates it again)\n";
      }
      continue;
    }
    const auto slash = name.find('/');
    const auto method = name.substr(0, slash), variant = name.substr(slash + 1);
    auto tc = b.train;
    tc.model.method = model::parse_method(method);
    tc.model.perception.variant = model::parse_variant(variant);
    tc.model = model::ModelConfig::from_json(tc.model.to_json(), "ablate " + variant);
    const auto run = out / "runs" / run_tag(name);
    if (file_exists(res))
      if (auto cached = read_result(res, options)) {
        results.push_back(std::move(*cached));
        continue;
      }
    train::train(tc, data_dir.string(), run.string(), quiet);
    auto m = model::load_model((run / "model").string());
    results.push_back(evaluate(m, test, eval_options, method + " / " + variant, quiet));
    write_result(results.back(), options, res);
  }
  const auto md = checks(results);
  std::ostringstream notes;
  notes << "## Setup\n\nBudget `" << b.name << "`: " << b.samples << " synthetic samples (seed "
        << b.data_seed << "; split by object instance"
        << (b.instances_per_family == AblateBudget::kDefaultInstancesPerFamily
                ? std::string()
                : ", " + std::to_string(b.instances_per_family) +
                      " instances per family (`--instances`)")
        << "; the networks read "
        << (b.hand_noise == "none" ? std::string("the true hand")
                                   : "the hand estimate at `--hand-noise " + b.hand_noise +
                                         "` (docs/dataset.md, \"Estimated hands\"; labels, "
                                         "contacts and the wrist frame stay the true hand's)")
        << "), " << b.train.steps << " steps × " << b.train.batch << " hands × "
        << b.train.grasps_per_item
        << " grasps per run, the same seed for every run; the full configuration is in "
        << "`ablate_config.json`.";
  if (!b.train_overrides.is_null())
    notes << " Training fields replaced for every run (`ablate --train-overrides`): `"
          << b.train_overrides.dump() << "`.";
  std::vector<std::string> reported;
  for (const auto& r : results) reported.push_back(r.method + "/" + r.variant);
  const bool denoise =
      std::find(reported.begin(), reported.end(), "flow/image+codebook") != reported.end();
  if (reported.size() < all.size())
    notes << " This report holds " << reported.size() << " of the " << all.size() << " variants ("
          << join(reported) << "; `ablate --variants` adds the others).";
  notes << " Histograms per method: `emd_hist_<method>.png`";
  if (denoise)
    notes << "; the denoising process of one test sample (flow, image+codebook): `denoising.png` "
             "(bars above the panels: progress from noise to data; last panel: ground truth with "
             "the labelled contacts)";
  notes << ".\n\n" << md;
  write_report(results, eval_options, out_dir,
               "Ablation on the synthetic benchmark (budget " + b.name +
                   (b.hand_noise == "none" ? "" : ", hand noise " + b.hand_noise) + ")",
               notes.str());
  for (const std::string method : {"flow", "diffusion"}) {
    std::vector<EvalResult> sub;
    for (const auto& r : results)
      if (r.method == method) sub.push_back(r);
    if (sub.empty()) continue;
    write_emd_histogram(
        sub, (out / ("emd_hist_" + method + ".png")).string(),
        "EMD per test sample, " + std::string(method == "flow" ? "HOGraspFlow" : "HOGraspDiff"));
  }
  if (denoise) {
    auto m = model::load_model((out / "runs" / "flow-image-codebook" / "model").string());
    denoising_figure(m, test, 0, eval_options.sampler, (out / "denoising.png").string());
  }
  return md;
}

}  // namespace hgf::eval
