// Resection planning (issue 6): the volume method including the closed loop (ROM of the target
// and the six movements before and after) — target < 10 s; the seed method; peak memory.
// Input: the analytic cam fixture of the tests (tests/resection/fixtures.hpp: spherical head,
// shaft, a cam-like bump, a pelvis block met at 5.4° of flexion; ≈ 48k femur facets), target
// flexion 15°, voxel 0.25 mm, margin 0.5 mm, 0.25° sweep steps. (The hip phantom of issue 3 was
// not on main when this benchmark was written; switch to it when it is.)
#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include <cstdlib>

#include "../tests/resection/fixtures.hpp"
#include "orthosim/resection/resection.hpp"

namespace {
using namespace orthosim;
using namespace orthosim::resection;

struct Input {
  mesh::TriangleMesh femur = testing::make_femur({testing::cam_bump()});
  mesh::TriangleMesh pelvis = testing::make_pelvis();
};
const Input& input() {
  static const Input in;
  return in;
}

double peak_rss_mb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;
}

void run(benchmark::State& state, Method method, bool six) {
  const Input& in = input();
  HipModel hip;
  hip.pelvis = &in.pelvis;
  hip.femur = &in.femur;
  hip.frames = testing::identity_frames();
  ResectionOptions o;
  o.method = method;
  o.closed_loop_all_six = six;
  ResectionPlan plan;
  for (auto _ : state) {
    plan = plan_resection(hip, {{"flexion", 15.0}}, o);
    benchmark::DoNotOptimize(plan.regions.data());
  }
  state.counters["volume_mm3"] = plan.total_volume_mm3;
  state.counters["regions"] = static_cast<double>(plan.regions.size());
  state.counters["before_deg"] = plan.closed_loop.at(0).before_deg;
  state.counters["after_deg"] = plan.closed_loop.at(0).after_deg;
  state.counters["rom_before_ms"] = plan.time_rom_before_ms;
  state.counters["resection_ms"] = plan.time_resection_ms;
  state.counters["carve_ms"] = plan.time_carve_ms;
  state.counters["rom_after_ms"] = plan.time_rom_after_ms;
  state.counters["femur_facets_after"] = static_cast<double>(plan.femur_resected.triangle_count());
  state.counters["peak_rss_mb"] = peak_rss_mb();
}

void BM_VolumeMethodClosedLoopSixMovements(benchmark::State& state) { run(state, Method::volume, true); }
BENCHMARK(BM_VolumeMethodClosedLoopSixMovements)->Unit(benchmark::kMillisecond)->Iterations(1);

void BM_VolumeMethodClosedLoopTargetOnly(benchmark::State& state) { run(state, Method::volume, false); }
BENCHMARK(BM_VolumeMethodClosedLoopTargetOnly)->Unit(benchmark::kMillisecond)->Iterations(1);

void BM_SeedMethodClosedLoopTargetOnly(benchmark::State& state) { run(state, Method::seed, false); }
BENCHMARK(BM_SeedMethodClosedLoopTargetOnly)->Unit(benchmark::kMillisecond)->Iterations(1);

}  // namespace

int main(int argc, char** argv) {
  // Open3D's OpenMP regions stall with two threads on this machine (DESIGN.md).
  setenv("OMP_NUM_THREADS", "1", 0);
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
