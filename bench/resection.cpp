// Resection planning (issue 6): the volume method including the closed loop (ROM of the target
// and the six movements before and after) — target < 10 s; the seed method; peak memory.
// Input: the default cam hip phantom (issue 3: 65k-facet femur, cam at 2:30, alpha 70°) with its
// landmarks; target ir90 = the healthy phantom's ir90 (the acceptance test of issue 6), voxel
// 0.25 mm, margin 0.5 mm, 0.25° sweep steps. Peak RSS is the process's (it includes both phantoms).
#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include <cstdlib>

#include "orthosim/anatomy/frames.hpp"
#include "orthosim/phantom/hip_phantom.hpp"
#include "orthosim/resection/resection.hpp"
#include "orthosim/rom/hip_setup.hpp"
#include "orthosim/rom/motion.hpp"

namespace {
using namespace orthosim;
using namespace orthosim::resection;

struct Input {
  phantom::HipPhantom cam;
  anatomy::HipFrames frames;
  double target_deg = 0;
  Input() {
    phantom::HipPhantomParameters p;
    p.variant = phantom::HipVariant::kCam;
    cam = phantom::make_hip_phantom(p);
    frames = anatomy::build_hip_frames(cam.landmarks, {}, &cam.pelvis, &cam.femur);
    const auto healthy = phantom::make_hip_phantom({});
    rom::RomOptions o;
    const auto hip = rom::prepare_hip(healthy.pelvis, healthy.femur, healthy.landmarks, {}, o, "pelvis", "femur");
    target_deg = rom::simulate_motion(hip->model, rom::builtin_motion("ir90"), o).search.rom_deg;
  }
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
  hip.pelvis = &in.cam.pelvis;
  hip.femur = &in.cam.femur;
  hip.frames = in.frames;
  ResectionOptions o;
  o.method = method;
  o.closed_loop_all_six = six;
  ResectionPlan plan;
  for (auto _ : state) {
    plan = plan_resection(hip, {{"ir90", in.target_deg}}, o);
    benchmark::DoNotOptimize(plan.regions.data());
  }
  state.counters["volume_mm3"] = plan.total_volume_mm3;
  state.counters["regions"] = static_cast<double>(plan.regions.size());
  state.counters["target_deg"] = in.target_deg;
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
