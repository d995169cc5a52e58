// Simulated grasp execution (issue target: >= 50 simulated grasps per second on one core).
//   build/bench/bench_sim --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
// BM_SimHeld: one full trial that holds (close, settle, lift, six shake periods, hold) of a box
// across its thin side: the longest a trial runs. BM_SimLabels: the ground-truth labels of 8
// synthetic benchmark samples (test-split objects), one core: the mix of outcomes an evaluation
// meets (collisions end at once, held grasps run the whole protocol). BM_SimLabelsAllCores: the
// same on every core, as `simulate` and `eval` run it.
#include <benchmark/benchmark.h>

#include <thread>

#include "data/synth.hpp"
#include "sim/simulator.hpp"

namespace {

using hgf::sim::SimObject;
using hgf::sim::Simulator;

void BM_SimHeld(benchmark::State& st) {
  hgf::labels::Primitive box;
  box.kind = hgf::labels::Primitive::Kind::Box;
  box.dims = {0.04, 0.06, 0.10};
  const Simulator sim(hgf::labels::default_gripper(), SimObject::from_primitive(box), {});
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() << 1, 0, 0, 0, 0, -1, 0, 1, 0;
  int success = 0;
  for (auto _ : st) success += sim.run(T).outcome == hgf::sim::Outcome::Success;
  st.SetItemsProcessed(st.iterations());
  st.counters["success"] = static_cast<double>(success) / static_cast<double>(st.iterations());
}

struct LabelSet {
  std::vector<std::unique_ptr<Simulator>> sims;
  std::vector<std::vector<Eigen::Isometry3d>> grasps;
  size_t total = 0;
};

const LabelSet& labels() {
  static const LabelSet set = [] {
    LabelSet s;
    const hgf::data::SynthWorld world({}, 0);
    for (int64_t i = 0, found = 0; found < 8 && i < 400; ++i) {
      const auto smp = world.generate(i);
      if (smp.split != hgf::data::SplitTag::Test) continue;
      ++found;
      const auto& inst = world.instances()[static_cast<size_t>(smp.object_instance)];
      s.sims.push_back(std::make_unique<Simulator>(hgf::labels::default_gripper(),
                                                   SimObject::from_primitive(inst.shape),
                                                   hgf::sim::SimOptions{}));
      std::vector<Eigen::Isometry3d> g;
      const Eigen::Matrix4d T_obj_wrist = smp.T_wrist_obj.inverse();
      for (const auto& T : smp.T_wrist_grasp) g.emplace_back(T_obj_wrist * T);
      s.total += g.size();
      s.grasps.push_back(std::move(g));
    }
    return s;
  }();
  return set;
}

void run_labels(benchmark::State& st, int threads) {
  const auto& set = labels();
  int64_t success = 0, trials = 0;
  for (auto _ : st)
    for (size_t k = 0; k < set.sims.size(); ++k)
      for (const auto& r : set.sims[k]->run_all(set.grasps[k], threads)) {
        success += r.outcome == hgf::sim::Outcome::Success;
        ++trials;
      }
  st.SetItemsProcessed(trials);
  st.counters["grasps"] = static_cast<double>(set.total);
  st.counters["success"] = static_cast<double>(success) / static_cast<double>(trials);
}

void BM_SimLabels(benchmark::State& st) {
  run_labels(st, 1);
}
void BM_SimLabelsAllCores(benchmark::State& st) {
  run_labels(st, static_cast<int>(std::thread::hardware_concurrency()));
}

BENCHMARK(BM_SimHeld)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_SimLabels)->Unit(benchmark::kMillisecond)->Iterations(1);
BENCHMARK(BM_SimLabelsAllCores)->Unit(benchmark::kMillisecond)->Iterations(1)->UseRealTime();

}  // namespace
