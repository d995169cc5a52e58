#include "eval/noise_curve.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <map>
#include <set>
#include <sstream>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/json_io.hpp"
#include "data/hand_noise.hpp"
#include "eval/ablate.hpp"
#include "eval/metrics.hpp"
#include "render/plot.hpp"
#include "train/trainer.hpp"

namespace hgf::eval {

namespace sfs = std::filesystem;

const std::vector<CurveMetric>& curve_metrics() {
  static const std::vector<CurveMetric> m = {
      {"ta_top1", "TA top-1 (%)", true},
      {"contact_f1", "contact F1 (%)", true},
      {"ca", "CA (%)", true},
      {"emd_symmetric.mean", "symmetric EMD", false},
      {"emd.mean", "EMD (paper)", false},
      {"sim.success_at_10", "simulated success@10 (%)", true},
  };
  return m;
}

double curve_value(const nlohmann::json& summary, const std::string& key) {
  const nlohmann::json* j = &summary;
  std::stringstream ks(key);
  for (std::string part; std::getline(ks, part, '.');) {
    if (!j->is_object() || !j->contains(part)) return std::numeric_limits<double>::quiet_NaN();
    j = &j->at(part);
  }
  return j->is_number() ? j->get<double>() : std::numeric_limits<double>::quiet_NaN();
}

namespace {

std::string num(double x, int digits) {
  return std::isfinite(x) ? format_fixed(x, digits) : std::string("–");
}

// Least-squares slope of y against x over the finite points (NaN with fewer than two).
double slope(const std::vector<double>& x, const std::vector<double>& y) {
  double n = 0, sx = 0, sy = 0;
  for (size_t i = 0; i < x.size(); ++i)
    if (std::isfinite(y[i])) n += 1, sx += x[i], sy += y[i];
  if (n < 2) return std::numeric_limits<double>::quiet_NaN();
  double sxx = 0, sxy = 0;
  for (size_t i = 0; i < x.size(); ++i)
    if (std::isfinite(y[i])) {
      sxx += (x[i] - sx / n) * (x[i] - sx / n);
      sxy += (x[i] - sx / n) * (y[i] - sy / n);
    }
  return sxx > 0 ? sxy / sxx : std::numeric_limits<double>::quiet_NaN();
}

void flatten(const nlohmann::json& j, const std::string& prefix,
             std::map<std::string, nlohmann::json>& out) {
  if (!j.is_object()) {
    out[prefix] = j;
    return;
  }
  for (const auto& [k, v] : j.items()) flatten(v, prefix.empty() ? k : prefix + "." + k, out);
}

}  // namespace

std::map<std::string, nlohmann::json> config_leaves(const nlohmann::json& j) {
  std::map<std::string, nlohmann::json> out;
  flatten(j, "", out);
  return out;
}

NoiseCurve read_noise_curve(const std::vector<std::string>& ablation_dirs) {
  check(ablation_dirs.size() >= 2, "noise-curve",
        "need at least two ablation folders (one per --hand-noise level), got " +
            std::to_string(ablation_dirs.size()));
  const double wilor = data::hand_noise("wilor").orient_sigma;
  NoiseCurve c;
  for (const auto& dir : ablation_dirs) {
    NoiseLevel l;
    l.dir = dir;
    const auto cfg_path = (sfs::path(dir) / "ablate_config.json").string();
    const auto met_path = (sfs::path(dir) / "metrics.json").string();
    l.config = read_json_file(cfg_path, "ablation configuration (run `ablate` into this folder)");
    check(l.config.is_object(), cfg_path, "expected a JSON object");
    // The training config as that run had it: keys a folder's version did not write take the
    // defaults it behaved as, so a newer folder's non-default value of such a key (e.g.
    // model.score.t_schedule) is compared, not skipped.
    if (l.config.contains("train"))
      l.config["train"] = train::TrainConfig::from_json(l.config.at("train"), cfg_path).to_json();
    // ablate writes it only when not the default; absent reads as the default, so a folder
    // without it is compared with one that has it, not listed as unrecorded.
    l.config["instances_per_family"] = ablate_instances(l.config, cfg_path);
    if (l.config.contains("hand_noise")) {
      // Written since estimated hands exist; absent = the true hand (the earlier ablations).
      const auto& hn = l.config.at("hand_noise");
      check(hn.is_object() && hn.contains("level") && hn.at("level").is_string() &&
                hn.contains("orient_sigma") && hn.at("orient_sigma").is_number(),
            cfg_path, "field 'hand_noise' needs a string 'level' and a number 'orient_sigma'");
      l.level = hn.at("level").get<std::string>();
      l.scale = hn.at("orient_sigma").get<double>() / wilor;
      check(std::isfinite(l.scale) && l.scale >= 0, cfg_path,
            "field 'hand_noise.orient_sigma' must be finite and ≥ 0");
    } else {
      l.level = "none";
    }
    const auto m = read_json_file(met_path, "ablation metrics (the ablation has not finished)");
    check(m.is_object() && m.contains("results") && m.at("results").is_array() &&
              !m.at("results").empty(),
          met_path, "field 'results' must be a non-empty array");
    for (const auto& r : m.at("results")) {
      check(r.is_object() && r.contains("name") && r.at("name").is_string(), met_path,
            "every entry of 'results' needs a string 'name'");
      l.results.push_back(r);
    }
    for (const auto& o : c.levels)
      check(o.level != l.level, dir,
            "the same hand-noise level '" + l.level + "' as " + o.dir + " (one folder per level)");
    c.levels.push_back(std::move(l));
  }
  // Same budget apart from the noise: every configuration leaf is compared across all the folders
  // that record it (the first one recording it is the reference), so two newer folders are
  // compared on keys an older one lacks.
  std::vector<std::map<std::string, nlohmann::json>> flat(c.levels.size());
  std::set<std::string> keys;
  for (size_t i = 0; i < c.levels.size(); ++i) {
    flat[i] = config_leaves(c.levels[i].config);
    for (const auto& [k, v] : flat[i])
      if (k.rfind("hand_noise", 0) != 0) keys.insert(k);
  }
  std::set<std::string> unrecorded;
  for (const auto& k : keys) {
    const nlohmann::json* ref = nullptr;
    size_t ref_i = 0;
    for (size_t i = 0; i < c.levels.size(); ++i) {
      const auto it = flat[i].find(k);
      if (it == flat[i].end()) {
        unrecorded.insert(k);
        continue;
      }
      if (!ref) {
        ref = &it->second;
        ref_i = i;
        continue;
      }
      check(*ref == it->second, c.levels[i].dir + "/ablate_config.json",
            "field '" + k + "' is " + it->second.dump() + " but " + ref->dump() + " in " +
                c.levels[ref_i].dir +
                " (a noise curve compares one budget at several noise levels)");
    }
  }
  c.unrecorded.assign(unrecorded.begin(), unrecorded.end());
  std::stable_sort(c.levels.begin(), c.levels.end(),
                   [](const NoiseLevel& a, const NoiseLevel& b) { return a.scale < b.scale; });
  return c;
}

std::string write_noise_curve(const NoiseCurve& c, const std::string& out_dir) {
  std::error_code ec;
  sfs::create_directories(out_dir, ec);
  check(!ec, out_dir, "cannot create the noise-curve folder: " + ec.message());
  // Variants in the order of their first appearance, kept when seen at two levels or more.
  std::vector<std::string> names;
  std::map<std::string, std::vector<const nlohmann::json*>> by;  // name → summary per level
  for (size_t li = 0; li < c.levels.size(); ++li)
    for (const auto& r : c.levels[li].results) {
      const auto n = r.at("name").get<std::string>();
      if (!by.count(n)) {
        names.push_back(n);
        by[n].assign(c.levels.size(), nullptr);
      }
      by[n][li] = &r;
    }
  std::vector<std::string> drawn;
  for (const auto& n : names)
    if (std::count_if(by[n].begin(), by[n].end(), [](auto* p) { return p != nullptr; }) >= 2)
      drawn.push_back(n);
  check(!drawn.empty(), "noise-curve",
        "no variant was evaluated at two noise levels (run `ablate --variants` for the same "
        "variants at each level)");
  std::vector<double> xs;
  for (const auto& l : c.levels) xs.push_back(l.scale);
  auto values = [&](const std::string& n, const std::string& key) {
    std::vector<double> y;
    for (auto* p : by[n])
      y.push_back(p ? curve_value(*p, key) : std::numeric_limits<double>::quiet_NaN());
    return y;
  };

  nlohmann::json out = {{"levels", nlohmann::json::array()},
                        {"unrecorded", c.unrecorded},
                        {"variants", nlohmann::json::object()}};
  for (const auto& l : c.levels)
    out["levels"].push_back({{"dir", l.dir}, {"level", l.level}, {"scale", l.scale}});
  std::ostringstream md;
  md << "# Metrics against the hand-noise level\n\n"
     << "The same ablation budget trained and evaluated at each `--hand-noise` level (the "
        "networks read the hand estimate; labels, contacts and the wrist frame stay the true "
        "hand's; docs/dataset.md, \"Estimated hands\"). Noise scale: σ of the joint, "
        "orientation and shape errors relative to the `wilor` level (0 = the true hand; `4x` "
        "keeps `2x`'s depth error). Folders:\n\n";
  for (const auto& l : c.levels)
    md << "- `" << l.level << "` (scale " << num(l.scale, 2) << "): `" << l.dir << "`\n";
  md << "\nSlope: least-squares change per unit of noise scale over the levels a variant was "
        "evaluated at (points of % for TA, F1, CA and success; EMD units for the EMDs). The "
        "commands that regenerate it are in docs/evaluation.md, \"Metrics against the "
        "hand-noise level\".\n";

  for (const auto& metric : curve_metrics()) {
    std::vector<render::Series> series;
    md << "\n## " << metric.label << (metric.higher_is_better ? " ↑" : " ↓") << "\n\n";
    std::string file = metric.key;
    std::replace(file.begin(), file.end(), '.', '_');
    md << "![" << metric.label << "](" << file << ".png)\n\n| variant |";
    for (const auto& l : c.levels) md << " " << l.level << " |";
    md << " slope per unit |\n| --- |";
    for (size_t i = 0; i < c.levels.size(); ++i) md << " ---: |";
    md << " ---: |\n";
    const int digits = metric.key.rfind("emd", 0) == 0 ? 3 : 1;
    for (const auto& n : drawn) {
      const auto y = values(n, metric.key);
      const double s = slope(xs, y);
      out["variants"][n][metric.key] = {{"values", y}, {"slope", s}};
      md << "| " << n << " |";
      for (double v : y) md << " " << num(v, digits) << " |";
      md << " " << (std::isfinite(s) && s > 0 ? "+" : "") << num(s, digits) << " |\n";
      render::Series se{n, {}, {}};
      for (size_t i = 0; i < xs.size(); ++i) {
        se.x.push_back(xs[i]);
        se.y.push_back(y[i]);
      }
      series.push_back(std::move(se));
    }
    render::line_plot((sfs::path(out_dir) / (file + ".png")).string(), series,
                      {metric.label + " against the hand-noise level",
                       "hand-noise scale (× the wilor level; 0 = true hand)", metric.label});
  }
  // The paper's claim in this form: does the image keep the grasp type as the hand degrades?
  md << "\n## Image+codebook against hand-only\n\n";
  bool any = false;
  for (const std::string method : {"flow", "diffusion"}) {
    const auto a = method + " / image+codebook", h = method + " / hand-only";
    if (!by.count(a) || !by.count(h)) continue;
    any = true;
    const auto ta = values(a, "ta_top1"), th = values(h, "ta_top1");
    md << "- " << method << ": TA gap (image+codebook − hand-only)";
    for (size_t i = 0; i < c.levels.size(); ++i) {
      md << (i ? ", " : " ") << c.levels[i].level << " ";
      if (std::isfinite(ta[i]) && std::isfinite(th[i]))
        md << num(ta[i] - th[i], 1) << " points";
      else
        md << "not evaluated";
    }
    md << "; TA slope " << num(slope(xs, th), 1) << " (hand-only) vs " << num(slope(xs, ta), 1)
       << " (image+codebook) points per unit of noise.\n";
  }
  if (!any) md << "Neither method has both variants at two levels.\n";
  if (!c.unrecorded.empty()) {
    md << "\nConfiguration keys recorded by only some folders (written by a version without "
          "them, which behaved as their default; not compared):";
    for (const auto& k : c.unrecorded) md << " `" << k << "`";
    md << ".\n";
  }
  fs::write_file_atomic((sfs::path(out_dir) / "curve.json").string(), out.dump(2) + "\n");
  fs::write_file_atomic((sfs::path(out_dir) / "report.md").string(), md.str());
  return md.str();
}

}  // namespace hgf::eval
