// Resection plans of issue 22's benchmark table, closed loop of the target motion (and once of
// all six movements), on the
// default cam hip phantom (65k-facet femur; motion target the healthy phantom's ir90) and on the
// real CT hip libhip_m1_l (55.6k-facet femur; target its current ir90 + 5°; read from
// $ORTHOSIM_REAL_DATA or ../shared/data/real, skipped when absent): the seed method (< 10 s on
// the phantom, < 20 s on a 70k-facet femur), the volume method on the real femur (< 10 s) and
// the alpha target (alpha:50 on the phantom, alpha:45 on the real femur; < 5 s). Counters: the
// volume removed and the level set's, facets before and after, ROM or alpha before and after,
// the stage times, the process's peak RSS (both phantoms included).
#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include <cstdlib>
#include <filesystem>
#include <optional>

#include "orthosim/anatomy/frames.hpp"
#include "orthosim/phantom/hip_phantom.hpp"
#include "orthosim/resection/resection.hpp"
#include "orthosim/rom/articular.hpp"
#include "orthosim/rom/hip_setup.hpp"
#include "orthosim/rom/motion.hpp"

namespace {
using namespace orthosim;
using namespace orthosim::resection;

struct SeedBenchCase {
  mesh::TriangleMesh pelvis, femur;
  HipModel hip;
  double target_deg = 0;
};

const SeedBenchCase& cam_case() {
  static const SeedBenchCase c = [] {
    SeedBenchCase s;
    phantom::HipPhantomParameters p;
    p.variant = phantom::HipVariant::kCam;
    auto cam = phantom::make_hip_phantom(p);
    s.pelvis = cam.pelvis;
    s.femur = cam.femur;
    s.hip.frames = anatomy::build_hip_frames(cam.landmarks, {}, &s.pelvis, &s.femur);
    const auto healthy = phantom::make_hip_phantom({});
    rom::RomOptions o;
    const auto h = rom::prepare_hip(healthy.pelvis, healthy.femur, healthy.landmarks, {}, o, "pelvis", "femur");
    s.target_deg = rom::simulate_motion(h->model, rom::builtin_motion("ir90"), o).search.rom_deg;
    return s;
  }();
  return c;
}

const std::optional<SeedBenchCase>& real_case() {
  static const std::optional<SeedBenchCase> c = []() -> std::optional<SeedBenchCase> {
    // $ORTHOSIM_REAL_DATA, else the shared data next to the project.
    const char* env = std::getenv("ORTHOSIM_REAL_DATA");
    const std::filesystem::path root =
        env ? std::filesystem::path(env) : std::filesystem::path(ORTHOSIM_SOURCE_DIR) / ".." / "shared" / "data" / "real";
    const std::filesystem::path dir = root / "libhip_m1_l";
    if (!std::filesystem::exists(dir / "femur.stl")) return std::nullopt;
    SeedBenchCase s;
    const auto loaded = rom::load_hip({dir / "pelvis.stl", dir / "femur.stl", dir / "landmarks.mrk.json", LengthUnit::millimetre});
    s.pelvis = loaded.pelvis;
    s.femur = loaded.femur;
    s.hip.frames = anatomy::build_hip_frames(loaded.landmarks, {}, &s.pelvis, &s.femur);
    s.hip.articular = rom::find_articular_surfaces(s.pelvis, s.femur, s.hip.frames, "pelvis").surfaces;
    s.hip.pelvis = &s.pelvis;
    s.hip.femur = &s.femur;
    ResectionOptions probe;
    probe.closed_loop_all_six = false;
    s.target_deg = plan_resection(s.hip, {{"ir90", 0.0}}, probe).closed_loop.at(0).before_deg + 5.0;
    return s;
  }();
  return c;
}

double peak_rss_mb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;
}

void run_plan(benchmark::State& state, const SeedBenchCase& c, Method method, std::optional<double> alpha_deg = {},
              bool all_six = false) {
  HipModel hip = c.hip;
  hip.pelvis = &c.pelvis;
  hip.femur = &c.femur;
  ResectionOptions o;
  o.method = method;
  o.closed_loop_all_six = all_six;
  const Target target = alpha_deg ? Target{"alpha", *alpha_deg} : Target{"ir90", c.target_deg};
  ResectionPlan plan;
  for (auto _ : state) {
    plan = plan_resection(hip, {target}, o);
    benchmark::DoNotOptimize(plan.regions.data());
  }
  state.counters["target_deg"] = target.angle_deg;
  if (alpha_deg) {
    state.counters["before_deg"] = plan.alpha_before_deg.value_or(0.0);
    state.counters["after_deg"] = plan.alpha_after_deg.value_or(0.0);
  } else {
    state.counters["before_deg"] = plan.closed_loop.at(0).before_deg;
    state.counters["after_deg"] = plan.closed_loop.at(0).after_deg;
  }
  state.counters["reached"] = plan.reached ? 1 : 0;
  state.counters["peak_rss_mb"] = peak_rss_mb();
  state.counters["level_set_mm3"] = plan.level_set_volume_mm3;
  state.counters["volume_mm3"] = plan.total_volume_mm3;
  state.counters["femur_change_mm3"] = plan.femur_volume_before_mm3 - plan.femur_volume_after_mm3;
  state.counters["facets_before"] = static_cast<double>(c.femur.triangle_count());
  state.counters["facets_after"] = static_cast<double>(plan.femur_resected.triangle_count());
  state.counters["closed"] = plan.seed && plan.seed->closed ? 1 : 0;
  state.counters["rom_before_ms"] = plan.time_rom_before_ms;
  state.counters["resection_ms"] = plan.time_resection_ms;
  state.counters["carve_ms"] = plan.time_carve_ms;
  state.counters["rom_after_ms"] = plan.time_rom_after_ms;
}

bool have_real(benchmark::State& state) {
  if (real_case()) return true;
  state.SkipWithError("../shared/data/real/libhip_m1_l not found");
  return false;
}

void BM_VolumeMethodCamPhantom(benchmark::State& state) { run_plan(state, cam_case(), Method::volume); }
BENCHMARK(BM_VolumeMethodCamPhantom)->Unit(benchmark::kMillisecond)->Iterations(1);

void BM_VolumeMethodCamPhantomClosedLoopSixMovements(benchmark::State& state) {
  run_plan(state, cam_case(), Method::volume, std::nullopt, true);
}
BENCHMARK(BM_VolumeMethodCamPhantomClosedLoopSixMovements)->Unit(benchmark::kMillisecond)->Iterations(1);

void BM_SeedMethodCamPhantom(benchmark::State& state) { run_plan(state, cam_case(), Method::seed); }
BENCHMARK(BM_SeedMethodCamPhantom)->Unit(benchmark::kMillisecond)->Iterations(1);

void BM_SeedMethodRealHip(benchmark::State& state) {
  if (have_real(state)) run_plan(state, *real_case(), Method::seed);
}
BENCHMARK(BM_SeedMethodRealHip)->Unit(benchmark::kMillisecond)->Iterations(1);

void BM_VolumeMethodRealHip(benchmark::State& state) {
  if (have_real(state)) run_plan(state, *real_case(), Method::volume);
}
BENCHMARK(BM_VolumeMethodRealHip)->Unit(benchmark::kMillisecond)->Iterations(1);

void BM_AlphaTargetCamPhantom(benchmark::State& state) { run_plan(state, cam_case(), Method::volume, 50.0); }
BENCHMARK(BM_AlphaTargetCamPhantom)->Unit(benchmark::kMillisecond)->Iterations(1);

void BM_AlphaTargetRealHip(benchmark::State& state) {
  if (have_real(state)) run_plan(state, *real_case(), Method::volume, 45.0);
}
BENCHMARK(BM_AlphaTargetRealHip)->Unit(benchmark::kMillisecond)->Iterations(1);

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
