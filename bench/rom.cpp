// ROM simulation benchmarks (issue 5) on the default hip phantom (healthy, ≈ 80k + 65k facets):
//  - the six §5.2 movements with refinement to 0.01° (dissertation, Table 5-4: 7.1 s; target
//    < 50 ms),
//  - a 61 × 61 ROM map (flexion 0–120° × rotation −60–60° at 2°; target < 1 s),
//  - the same six-movement sweep (1° steps, then bisection to 0.01°) driven by FCL 0.7 collide
//    queries on BVHModel<OBBRSS>, in the same run, with the ratio FCL / ours.
// Setup (phantom generation, body/tree building) is outside the timed loops; the bodies' build
// time is reported as its own benchmark.
#include <benchmark/benchmark.h>

#include "orthosim/phantom/hip_phantom.hpp"

#include <chrono>
#include <cmath>
#include <fcl/fcl.h>
#include <memory>

#include "orthosim/rom/hip_setup.hpp"
#include "orthosim/rom/rom_map.hpp"

namespace {

using namespace orthosim;

struct Setup {
  phantom::HipPhantom phantom;
  std::unique_ptr<rom::PreparedHip> hip;
  rom::RomOptions options;
};

Setup& setup() {
  static Setup* s = [] {
    auto* x = new Setup;
    x->phantom = phantom::make_hip_phantom({});
    x->hip = rom::prepare_hip(x->phantom.pelvis, x->phantom.femur, x->phantom.landmarks, {}, x->options,
                              "pelvis", "femur");
    return x;
  }();
  return *s;
}

double g_ours_six_ms = 0;

void BM_BodiesBuild(benchmark::State& state) {
  Setup& s = setup();
  for (auto _ : state) {
    auto hip = rom::prepare_hip(s.phantom.pelvis, s.phantom.femur, s.phantom.landmarks, {}, s.options,
                                "pelvis", "femur");
    benchmark::DoNotOptimize(hip.get());
  }
  state.counters["pelvis_facets"] = static_cast<double>(s.phantom.pelvis.triangle_count());
  state.counters["femur_facets"] = static_cast<double>(s.phantom.femur.triangle_count());
}
BENCHMARK(BM_BodiesBuild)->Unit(benchmark::kMillisecond)->Iterations(3);

void BM_SixMovementsRefined(benchmark::State& state) {
  Setup& s = setup();
  std::vector<rom::Motion> motions;
  for (const auto& n : rom::six_movement_names()) motions.push_back(rom::builtin_motion(n));
  std::vector<rom::MotionResult> results;
  double total = 0;
  int n = 0;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    results.clear();
    for (const auto& m : motions) results.push_back(rom::simulate_motion(s.hip->model, m, s.options));
    total += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    ++n;
    benchmark::DoNotOptimize(results.data());
  }
  g_ours_six_ms = total / n;
  int evaluations = 0;
  for (const auto& r : results) {
    state.counters[r.motion.name + "_deg"] = r.search.rom_deg;
    evaluations += r.search.step_evaluations + r.search.refine_evaluations;
  }
  state.counters["poses"] = evaluations;
  state.counters["dissertation_ms"] = 7170;
}
BENCHMARK(BM_SixMovementsRefined)->Unit(benchmark::kMillisecond);

void BM_SixMovementsSeedStepsOnly(benchmark::State& state) {
  Setup& s = setup();
  rom::RomOptions o = s.options;
  o.search.refine = false;
  for (auto _ : state) {
    for (const auto& n : rom::six_movement_names()) {
      auto r = rom::search_rom(rom::make_probe(s.hip->model, rom::builtin_motion(n), o), o.search);
      benchmark::DoNotOptimize(r);
    }
  }
}
BENCHMARK(BM_SixMovementsSeedStepsOnly)->Unit(benchmark::kMillisecond);

void BM_RomMap61x61(benchmark::State& state) {
  Setup& s = setup();
  const auto [a, b] = rom::parse_map_spec("flexion:0:120:2,rotation:-60:60:2");
  std::size_t free = 0;
  for (auto _ : state) {
    const rom::RomMap map = rom::compute_rom_map(s.hip->model, a, b, s.options);
    free = map.free_count();
    benchmark::DoNotOptimize(map.free.data());
  }
  state.counters["cells"] = 61 * 61;
  state.counters["free_cells"] = static_cast<double>(free);
}
BENCHMARK(BM_RomMap61x61)->Unit(benchmark::kMillisecond);

// ---- FCL peer: the same motions and search, with fcl::collide on OBBRSS models ----

using FclModel = fcl::BVHModel<fcl::OBBRSSd>;

std::shared_ptr<FclModel> fcl_model(const mesh::TriangleMesh& m) {
  auto model = std::make_shared<FclModel>();
  std::vector<fcl::Vector3d> v(m.vertices.begin(), m.vertices.end());
  std::vector<fcl::Triangle> t;
  t.reserve(m.triangle_count());
  for (const auto& tri : m.triangles) {
    t.emplace_back(static_cast<std::size_t>(tri[0]), static_cast<std::size_t>(tri[1]),
                   static_cast<std::size_t>(tri[2]));
  }
  model->beginModel();
  model->addSubModel(v, t);
  model->endModel();
  return model;
}

struct FclSetup {
  std::shared_ptr<FclModel> pelvis, femur;
};

FclSetup& fcl_setup() {
  static FclSetup* f = [] {
    auto* x = new FclSetup;
    x->pelvis = fcl_model(setup().phantom.pelvis);
    x->femur = fcl_model(setup().phantom.femur);
    return x;
  }();
  return *f;
}

void BM_FclBuild(benchmark::State& state) {
  Setup& s = setup();
  for (auto _ : state) {
    auto p = fcl_model(s.phantom.pelvis);
    auto f = fcl_model(s.phantom.femur);
    benchmark::DoNotOptimize(p.get());
    benchmark::DoNotOptimize(f.get());
  }
}
BENCHMARK(BM_FclBuild)->Unit(benchmark::kMillisecond)->Iterations(1);

void BM_SixMovementsRefinedFcl(benchmark::State& state) {
  Setup& s = setup();
  FclSetup& f = fcl_setup();
  fcl::CollisionObjectd pelvis(f.pelvis, fcl::Transform3d::Identity());
  fcl::CollisionObjectd femur(f.femur, fcl::Transform3d::Identity());
  // FCL's collide has no touching threshold: it reports intersection (threshold 0).
  double total = 0;
  int n = 0;
  std::vector<double> roms;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    roms.clear();
    for (const auto& name : rom::six_movement_names()) {
      const rom::Motion m = rom::builtin_motion(name);
      rom::ProbeFn probe = [&](double angle, bool) {
        fcl::Transform3d t = fcl::Transform3d::Identity();
        t.matrix() = s.hip->model.frames.pelvis_from_femur(m.at(angle)).matrix();
        femur.setTransform(t);
        femur.computeAABB();
        fcl::CollisionRequestd req;
        fcl::CollisionResultd res;
        fcl::collide(&pelvis, &femur, req, res);
        return rom::Probe{res.isCollision(), std::numeric_limits<double>::infinity()};
      };
      roms.push_back(rom::search_rom(probe, s.options.search).rom_deg);
    }
    total += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    ++n;
  }
  const double fcl_ms = total / n;
  for (std::size_t i = 0; i < roms.size(); ++i) state.counters[rom::six_movement_names()[i] + "_deg"] = roms[i];
  state.counters["fcl_ms"] = fcl_ms;
  state.counters["ours_ms"] = g_ours_six_ms;
  if (g_ours_six_ms > 0) state.counters["ratio_fcl_over_ours"] = fcl_ms / g_ours_six_ms;
}
BENCHMARK(BM_SixMovementsRefinedFcl)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
