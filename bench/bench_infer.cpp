// End-to-end deployment latency (issue target: <= 200 ms for one hand and 100 grasps on 2 CPU
// cores with the `small` config): the bundled model (models/hograspflow-small) on the bundled
// example frame (examples/synthetic-frame), everything after the files are read: crop, backbone,
// encoder, sampling, Z-only ICP and ranking (widths + collision check). Per-stage medians come
// out as counters (milliseconds per call). Arguments: flow Euler steps (the bundled
// sampler.json's 6, the 4 and 20 it had before, and the paper's 40), the DiT kernels (1 fused, 0
// the autograd modules), the grasps generated (0: sampler.json's; 100, the target) and
// the depth correction (0: the paper's Z-only ICP; 1: + the rigid refinement by the trimmed
// solver from one start; 2: the trimmed solver with its six restarts, 25°; 3: infer's default,
// the Welsch solver with the restarts on the whole hand, then the palm; 4: the Welsch solver
// from one start; 5: the Welsch solver with the restarts, the whole hand only — 1, 2, 4 and 5
// register the whole hand only, as they did when they were the defaults; 6: infer's default
// with the registrations from the starts on one thread, as before they ran in parallel).
//   build/bench/bench_infer --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>
#include <stb/stb_image.h>
#include <zlib.h>

#include <filesystem>
#include <memory>
#include <vector>

#include "deploy/infer.hpp"
#include "deploy/pipeline.hpp"
#include "hand/procedural.hpp"
#include "render/image_io.hpp"

namespace {

std::string src(const std::string& rel) {
  return (std::filesystem::path(HGF_SOURCE_DIR) / rel).string();
}

void BM_Infer(benchmark::State& st) {
  const auto model_dir = src("models/hograspflow-small"), ex = src("examples/synthetic-frame");
  if (!std::filesystem::exists(model_dir + "/model.safetensors")) {
    st.SkipWithError("no bundled model");
    return;
  }
  auto m = hgf::model::load_model(model_dir);
  const hgf::hand::ProceduralHand hand;
  const auto K = hgf::deploy::load_intrinsics(ex + "/intrinsics.json");
  const auto rgb = hgf::render::load_rgb(ex + "/rgb.png");
  const auto depth = hgf::render::load_depth(ex + "/depth.png");
  const auto det = hgf::deploy::load_hands(ex + "/hands.json").hands.at(0);
  hgf::deploy::InferOptions o;
  o.sampler = hgf::sampling::SamplerOptions::from_json(
      hgf::deploy::read_json(model_dir + "/sampler.json"), model_dir + "/sampler.json");
  o.rank = hgf::deploy::model_rank_options(model_dir);  // as infer ranks with this model
  o.sampler.ode.steps = st.range(0);
  if (st.range(2) > 0) o.sampler.grasps = st.range(2);
  // Second argument: 1 = the fused DiT kernels (the default), 0 = the autograd modules.
  o.sampler.dit_kernels =
      st.range(1) ? hgf::sampling::DiTKernels::Fused : hgf::sampling::DiTKernels::Modules;
  o.sampler.ode.grid.clear();
  if (st.range(3) == 6) {
    o.rigid_options.threads = 1;  // infer's default with its registrations on one thread
  } else if (st.range(3) != 3) {
    const bool welsch = st.range(3) >= 4;
    o.icp_rigid = st.range(3) > 0;
    o.icp_rigid_vertices = hgf::render::RigidVertices::Hand;
    o.rigid_options.solver =
        welsch ? hgf::render::RigidSolver::Welsch : hgf::render::RigidSolver::Trimmed;
    o.rigid_options.restart_angle =
        st.range(3) == 2 || st.range(3) == 5 ? 25 * 3.14159265358979323846 / 180 : 0.0;
  }
  hgf::deploy::StageTimes sum;
  for (auto _ : st) {
    const auto r = hgf::deploy::infer_hand(m, hand, rgb, &depth, K, det, o);
    sum.crop += r.times.crop;
    sum.backbone += r.times.backbone;
    sum.encoder += r.times.encoder;
    sum.sampling += r.times.sampling;
    sum.icp += r.times.icp;
    sum.ranking += r.times.ranking;
  }
  const double n = static_cast<double>(st.iterations());
  st.counters["crop_ms"] = sum.crop / n;
  st.counters["backbone_ms"] = sum.backbone / n;
  st.counters["encoder_ms"] = sum.encoder / n;
  st.counters["sampling_ms"] = sum.sampling / n;
  st.counters["icp_ms"] = sum.icp / n;
  st.counters["ranking_ms"] = sum.ranking / n;
  st.SetItemsProcessed(st.iterations() * o.sampler.grasps);
}
BENCHMARK(BM_Infer)
    ->Args({4, 1, 100, 3})  // the sampler before the tuned retrain (sweep-steps on that model)
    ->Args({6, 1, 0, 3})  // the bundled sampler.json: 6 steps, 200 grasps (results/grasps-per-hand)
    ->Args({6, 1, 0, 0})  // the same with each depth correction (docs/deployment.md)
    ->Args({6, 1, 0, 1})
    ->Args({6, 1, 0, 2})
    ->Args({6, 1, 0, 4})
    ->Args({6, 1, 0, 5})
    ->Args({6, 1, 0, 6})
    ->Args({6, 1, 100, 3})  // the 100 grasps; the history in docs/deployment.md
    ->Args({20, 1, 0, 3})
    ->Args({20, 1, 100, 3})
    ->Args({20, 0, 100, 3})
    ->Args({40, 1, 100, 3})
    ->Args({40, 0, 100, 3})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace

// Decoding the example frame's rgb.png (640x480) once it is read: 0 = the decoder (the stream
// inflated once, the row filters undone), 1 = the path before it (the stream inflated to check
// it, then again by stb_image). The file's read and chunk checks are outside the loop.
void BM_DecodeRgbPng(benchmark::State& st) {
  const auto file = hgf::render::read_image(src("examples/synthetic-frame/rgb.png"));
  std::vector<Bytef> raw(static_cast<size_t>(file.width * file.height * 3 + file.height) + 1);
  for (auto _ : st) {
    if (st.range(0) == 0) {
      benchmark::DoNotOptimize(hgf::render::decode_rgb(file).rgb.data());
    } else {
      uLongf n = static_cast<uLongf>(raw.size());
      benchmark::DoNotOptimize(uncompress(raw.data(), &n,
                                          reinterpret_cast<const Bytef*>(file.idat.data()),
                                          static_cast<uLong>(file.idat.size())));
      int w = 0, h = 0, c = 0;
      std::unique_ptr<stbi_uc, void (*)(void*)> px(
          stbi_load_from_memory(reinterpret_cast<const stbi_uc*>(file.bytes.data()),
                                static_cast<int>(file.bytes.size()), &w, &h, &c, 3),
          stbi_image_free);
      benchmark::DoNotOptimize(px.get());
    }
  }
}
BENCHMARK(BM_DecodeRgbPng)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();
