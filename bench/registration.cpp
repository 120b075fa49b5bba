// Registration benchmarks (issue 8): closest-point queries, one ICP, one study of 100 Monte-Carlo
// iterations × 9 starts with 40 points on the femur — ours (exact closest points on triangles)
// against Open3D 0.16 point-to-point ICP on the same digitised points and the same starts
// (KD-tree on the femur's vertices built once), both with the iterations on the TBB threads,
// on one thread and on every core (make bench sets OMP_NUM_THREADS=1, so that Open3D adds no
// threads of its own) — and the whole examples/chapter4.json grid.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <ctime>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>

#include <tbb/global_control.h>
#include <tbb/parallel_for.h>

#include <open3d/geometry/KDTreeFlann.h>
#include <open3d/geometry/PointCloud.h>
#include <open3d/pipelines/registration/TransformationEstimation.h>

#include "orthosim/core/random.hpp"
#include "orthosim/core/transform.hpp"
#include "orthosim/core/units.hpp"
#include "orthosim/registration/femur_regions.hpp"
#include "orthosim/registration/simulation.hpp"
#include "orthosim/registration/study.hpp"
#if __has_include("orthosim/phantom/hip_phantom.hpp")
#include "orthosim/phantom/hip_phantom.hpp"
#define ORTHOSIM_HAVE_PHANTOM 1
#else
#include "../tests/registration/femur_fixture.hpp"
#endif

namespace {

using namespace orthosim;
using namespace orthosim::registration;
using Eigen::Vector3d;

struct Setup {
  mesh::TriangleMesh mesh;
  ProximalFemur femur;
  std::string source;
  std::unique_ptr<spatial::PointMeshQuery> surface;
  std::vector<std::int32_t> roi;
  std::vector<Vector3d> pattern, targets;
  std::shared_ptr<open3d::geometry::PointCloud> target_cloud;
  std::unique_ptr<open3d::geometry::KDTreeFlann> kdtree;
  double kdtree_build_s = 0, bvh_build_s = 0, grid_build_s = 0;
};

constexpr double kRoiLo = -100, kRoiHi = 40;

Setup& setup() {
  static Setup s = [] {
    Setup s;
#ifdef ORTHOSIM_HAVE_PHANTOM
    phantom::HipPhantomParameters p;  // 65k-facet femur by default
    const phantom::HipPhantom ph = phantom::make_hip_phantom(p, phantom::PhantomBones::kFemurOnly);
    s.mesh = ph.femur;
    s.femur.head_centre = ph.truth.head_centre_mm;
    s.femur.head_radius = ph.truth.head_radius_mm;
    s.femur.neck_axis = ph.truth.neck_axis.normalized();
    s.source = "phantom femur";
#else
    auto f = test::make_femur_fixture();
    s.mesh = f.mesh;
    s.femur = f.femur;
    s.source = "test femur (phantom not in this build)";
#endif
    s.roi = roi_triangles(s.mesh, kRoiLo, kRoiHi);
    const auto& roi = s.roi;
    auto t0 = std::chrono::steady_clock::now();
    s.surface = std::make_unique<spatial::PointMeshQuery>(s.mesh, roi);
    s.bvh_build_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    // The candidate grid ICP answers from (built once per model, like the hierarchy; otherwise
    // the first study would pay for it).
    t0 = std::chrono::steady_clock::now();
    s.surface->prepare_grid();
    s.grid_build_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const std::vector<Region> all = {Region::direct, Region::intermediate, Region::lateral};
    s.pattern = generate_pattern(s.mesh, s.femur, all, 40, 1).positions();
    s.targets = default_targets(*s.surface, s.femur);
    // Open3D's target: the vertices of the ROI triangles.
    std::vector<char> used(s.mesh.vertex_count(), 0);
    for (auto t : roi)
      for (int k = 0; k < 3; ++k) used[(std::size_t)s.mesh.triangles[(std::size_t)t][(std::size_t)k]] = 1;
    s.target_cloud = std::make_shared<open3d::geometry::PointCloud>();
    for (std::size_t v = 0; v < used.size(); ++v)
      if (used[v]) s.target_cloud->points_.push_back(s.mesh.vertices[v]);
    t0 = std::chrono::steady_clock::now();
    s.kdtree = std::make_unique<open3d::geometry::KDTreeFlann>(*s.target_cloud);
    s.kdtree_build_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return s;
  }();
  return s;
}

SimulationParameters study_parameters() {
  SimulationParameters p;  // §4.2: 3 / 0.5 / 0.3 / 0.25 mm, δ 5 mm, θ 5°, 100 iterations
  p.seed = 2026;
  return p;
}

// Open3D 0.16 RegistrationICP's loop (Registration.cpp), with the KD-tree built once instead of
// inside every call: correspondences by SearchHybrid(max distance, 1), fitness and inlier RMSE,
// TransformationEstimationPointToPoint, stop on relative fitness and RMSE change.
struct Open3dResult {
  Eigen::Isometry3d transformation = Eigen::Isometry3d::Identity();
  double rmse = 0;
  int iterations = 0;
};

Open3dResult open3d_icp(const Setup& s, const std::vector<Vector3d>& points, const Eigen::Isometry3d& init,
                        double max_distance, int max_iterations, double relative_rmse) {
  open3d::geometry::PointCloud pcd;
  pcd.points_ = points;
  pcd.Transform(init.matrix());
  Eigen::Matrix4d transformation = init.matrix();
  open3d::pipelines::registration::TransformationEstimationPointToPoint estimation;
  std::vector<int> idx(1);
  std::vector<double> d2(1);
  auto evaluate = [&](open3d::pipelines::registration::CorrespondenceSet& corres, double& fitness, double& rmse) {
    corres.clear();
    double err = 0;
    for (std::size_t i = 0; i < pcd.points_.size(); ++i) {
      if (s.kdtree->SearchHybrid(pcd.points_[i], max_distance, 1, idx, d2) > 0) {
        corres.emplace_back(static_cast<int>(i), idx[0]);
        err += d2[0];
      }
    }
    fitness = static_cast<double>(corres.size()) / static_cast<double>(pcd.points_.size());
    rmse = corres.empty() ? 0.0 : std::sqrt(err / static_cast<double>(corres.size()));
  };
  open3d::pipelines::registration::CorrespondenceSet corres;
  double fitness = 0, rmse = 0;
  evaluate(corres, fitness, rmse);
  Open3dResult r;
  for (int it = 0; it < max_iterations; ++it) {
    const Eigen::Matrix4d update = estimation.ComputeTransformation(pcd, *s.target_cloud, corres);
    transformation = update * transformation;
    pcd.Transform(update);
    const double f0 = fitness, r0 = rmse;
    evaluate(corres, fitness, rmse);
    r.iterations = it + 1;
    if (std::abs(f0 - fitness) < 1e-6 && std::abs(r0 - rmse) < relative_rmse) break;
  }
  r.transformation.matrix() = transformation;
  r.rmse = rmse;
  return r;
}

// The same study with Open3D: iteration i digitises from make_stream_rng(seed, i) exactly as
// simulate_trial does (then the zero initial error), runs the nine starts, keeps the lowest RMSE.
// Iterations run on the TBB threads, as ours do (the KD-tree's searches are const; Open3D's own
// registration calls them from parallel loops).
SimulationSummary open3d_study(const Setup& s, const SimulationParameters& p) {
  std::vector<RegistrationTrial> trials(static_cast<std::size_t>(p.monte_carlo));
  tbb::parallel_for(std::size_t{0}, trials.size(), [&](std::size_t i) {
    auto rng = make_stream_rng(p.seed, i);
    const auto points = digitise(*s.surface, s.pattern, p.noise, rng);
    Vector3d c = Vector3d::Zero();
    for (const auto& x : points) c += x;
    c /= static_cast<double>(points.size());
    RegistrationTrial& t = trials[i];
    t.rms = std::numeric_limits<double>::infinity();
    const auto starts = perturbation_starts(p.perturbation, c);
    for (std::size_t k = 0; k < starts.size(); ++k) {
      const Open3dResult r = open3d_icp(s, points, starts[k], 20.0, p.criteria.max_iterations, p.criteria.rms_change_mm);
      t.icp_iterations += r.iterations;
      if (r.rmse < t.rms) {
        t.rms = r.rmse;
        t.transformation = r.transformation;
        t.best_start = static_cast<int>(k);
      }
    }
    t.translation_error_mm = t.transformation.translation();
    const Vector3d e = matrix_to_euler_xyz(t.transformation.linear());
    t.rotation_error_deg = Vector3d(rad_to_deg(e.x()), rad_to_deg(e.y()), rad_to_deg(e.z()));
    for (const auto& x : s.targets) t.tre_mm.push_back((t.transformation * x - x).norm());
  });
  return summarise(std::move(trials));
}

void report(benchmark::State& state, const SimulationSummary& s, const std::string& prefix = "") {
  state.counters[prefix + "rms_mm"] = s.accuracy_rms_mm;
  state.counters[prefix + "t2sd_mm"] = s.translation_mm.all_2sd;
  state.counters[prefix + "r2sd_deg"] = s.rotation_deg.all_2sd;
  state.counters[prefix + "tre_mean_mm"] = s.tre_mm.mean;
  state.counters[prefix + "icp_iters"] = s.mean_icp_iterations / 9.0;
  // Closest-point passes per start (iterations plus rejected guarded poses). Not counted
  // for Open3D, whose loop has no safeguard: one pass per iteration, plus its initial one.
  if (s.mean_correspondence_passes > 0) state.counters[prefix + "passes"] = s.mean_correspondence_passes / 9.0;
}

/// ICP-like query points: 25 per pattern point, scattered 3 mm along the surface and 0.65 mm
/// off it (the combined noise), the same for every closest-point benchmark.
std::vector<Vector3d> near_surface_points(const Setup& s) {
  auto rng = make_stream_rng(3, 0);
  std::vector<Vector3d> pts;
  for (const auto& p : s.pattern) {
    for (int k = 0; k < 25; ++k) {
      pts.push_back(s.surface->closest_point(p + 3.0 * Vector3d(standard_normal(rng), standard_normal(rng), standard_normal(rng))).point +
                    0.65 * Vector3d(standard_normal(rng), standard_normal(rng), standard_normal(rng)));
    }
  }
  return pts;
}

void BM_ClosestPointNearSurface(benchmark::State& state) {
  Setup& s = setup();
  const std::vector<Vector3d> pts = near_surface_points(s);
  std::vector<std::int32_t> hints(pts.size(), -1);
  for (std::size_t i = 0; i < pts.size(); ++i) hints[i] = s.surface->closest_point(pts[i]).triangle;
  const bool warm = state.range(0) != 0;
  for (auto _ : state) {
    double sum = 0;
    for (std::size_t i = 0; i < pts.size(); ++i) {
      sum += (warm ? s.surface->closest_point(pts[i], hints[i]) : s.surface->closest_point(pts[i])).squared_distance;
    }
    benchmark::DoNotOptimize(sum);
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations() * pts.size()));
  state.counters["triangles"] = static_cast<double>(s.surface->triangle_count());
  state.counters["bvh_build_ms"] = s.bvh_build_s * 1e3;
}
BENCHMARK(BM_ClosestPointNearSurface)->Arg(0)->Arg(1)->ArgNames({"hint"});

/// The far queries of ICP: the near-surface points above moved by a perturbation start
/// (δ = 5 mm along ±x or ±y, Table 4-1), keeping those more than 2.5 mm off the surface — the
/// first iterations of the perturbed starts, which lie beyond the candidate grid's band. The
/// hint is the unmoved point's closest triangle (what ICP carries from the previous start).
void BM_ClosestPointFar(benchmark::State& state) {
  Setup& s = setup();
  const std::vector<Vector3d> near = near_surface_points(s);
  std::vector<Vector3d> pts;
  std::vector<std::int32_t> hints;
  const Vector3d shifts[4] = {{5, 0, 0}, {-5, 0, 0}, {0, 5, 0}, {0, -5, 0}};
  double distance_sum = 0;
  for (std::size_t i = 0; i < near.size(); ++i) {
    const Vector3d q = near[i] + shifts[i % 4];
    const double d = std::sqrt(s.surface->closest_point(q).squared_distance);
    if (d <= 2.5) continue;
    pts.push_back(q);
    hints.push_back(s.surface->closest_point(near[i]).triangle);
    distance_sum += d;
  }
  const bool warm = state.range(0) != 0;
  for (auto _ : state) {
    double sum = 0;
    for (std::size_t i = 0; i < pts.size(); ++i) {
      sum += (warm ? s.surface->closest_point_near(pts[i], hints[i]) : s.surface->closest_point_near(pts[i])).squared_distance;
    }
    benchmark::DoNotOptimize(sum);
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations() * pts.size()));
  state.counters["points"] = static_cast<double>(pts.size());
  state.counters["mean_distance_mm"] = distance_sum / static_cast<double>(std::max<std::size_t>(1, pts.size()));
}
BENCHMARK(BM_ClosestPointFar)->Arg(0)->Arg(1)->ArgNames({"hint"});

// The same points through the candidate grid (PointMeshQuery::closest_point_near), as ICP asks.
void BM_ClosestPointNearSurfaceGrid(benchmark::State& state) {
  Setup& s = setup();
  const std::vector<Vector3d> pts = near_surface_points(s);
  for (auto _ : state) {
    double sum = 0;
    for (const auto& p : pts) sum += s.surface->closest_point_near(p).squared_distance;
    benchmark::DoNotOptimize(sum);
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations() * pts.size()));
  const auto g = s.surface->grid_stats();
  state.counters["grid_build_ms"] = s.grid_build_s * 1e3;
  state.counters["cell_mm"] = g.cell_mm;
  state.counters["listed_cells"] = static_cast<double>(g.listed_cells);
  state.counters["entries_per_cell"] = static_cast<double>(g.entries) / static_cast<double>(std::max<std::size_t>(1, g.listed_cells));
}
BENCHMARK(BM_ClosestPointNearSurfaceGrid);

// Runs one study of study_parameters() on the shared query first, so that "warm" timings find
// the lists a study builds already built, whichever benchmarks ran before. (Cells a study visits
// only once or twice get their lists in later studies, as the visits add up: warm timings can
// still fall a little from one study to the next.)
void warm_shared_surface(Setup& s) {
  static bool warmed = false;
  if (!warmed) (void)run_simulation(*s.surface, s.pattern, s.targets, study_parameters());
  warmed = true;
}

// The query a timed study runs on. Cold: a fresh one, made (hierarchy and grid frame) and later
// dropped outside the timing, whose candidate lists the study's own queries build inside it;
// the lists' statistics go to the counters. Warm: the shared one, whose lists are built.
class StudyQuery {
 public:
  StudyQuery(benchmark::State& state, const Setup& s, bool cold) : state_(state), shared_(*s.surface) {
    if (!cold) return;
    state_.PauseTiming();
    fresh_ = std::make_unique<spatial::PointMeshQuery>(s.mesh, s.roi);
    fresh_->prepare_grid();
    state_.ResumeTiming();
  }
  ~StudyQuery() {
    if (!fresh_) return;
    state_.PauseTiming();
    const auto g = fresh_->grid_stats();
    state_.counters["listed_cells"] = static_cast<double>(g.listed_cells);
    state_.counters["entries_per_cell"] =
        static_cast<double>(g.entries) / static_cast<double>(std::max<std::size_t>(1, g.listed_cells));
    fresh_.reset();
    state_.ResumeTiming();
  }
  StudyQuery(const StudyQuery&) = delete;
  StudyQuery& operator=(const StudyQuery&) = delete;
  const spatial::PointMeshQuery& get() const { return fresh_ ? *fresh_ : shared_; }

 private:
  benchmark::State& state_;
  const spatial::PointMeshQuery& shared_;
  std::unique_ptr<spatial::PointMeshQuery> fresh_;
};

// One study on every core. cold:1 gives each study a fresh query (see StudyQuery): what one
// `register simulate` pays. cold:0 reuses the shared query whose lists are already built: what
// each further study of a `register study` grid pays.
void BM_StudyOurs(benchmark::State& state) {
  Setup& s = setup();
  const bool cold = state.range(0) != 0;
  if (!cold) warm_shared_surface(s);
  const SimulationParameters p = study_parameters();
  SimulationSummary summary;
  // Process CPU time (all threads) beside the wall time: the shared machine's load inflates
  // wall times, CPU seconds much less.
  double cpu_s = 0;
  for (auto _ : state) {
    const StudyQuery query(state, s, cold);
    const std::clock_t c0 = std::clock();
    summary = run_simulation(query.get(), s.pattern, s.targets, p);
    cpu_s += static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC;
  }
  state.counters["cpu_s_per_study"] = cpu_s / static_cast<double>(state.iterations());
  report(state, summary);
  state.SetLabel(s.source);
}
BENCHMARK(BM_StudyOurs)->Arg(1)->Arg(0)->ArgNames({"cold"})->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(3);

// The same study on one TBB thread: its wall time is the study's CPU cost, free of idle
// workers spinning (which the all-thread CPU counter above includes) and of how the other
// core happens to be loaded; with BM_StudyOurs it shows how well the two cores are used.
// Arguments: the ICP step (IcpStep: 0 point-to-point, 1 Anderson, 2 Gauss–Newton, the
// default), so that the steps are compared in the same run; and cold, as for BM_StudyOurs.
void BM_StudyOursOneThread(benchmark::State& state) {
  Setup& s = setup();
  SimulationParameters p = study_parameters();
  p.criteria.step = static_cast<IcpStep>(state.range(0));
  const bool cold = state.range(1) != 0;
  if (!cold) warm_shared_surface(s);
  SimulationSummary summary;
  tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
  for (auto _ : state) {
    const StudyQuery query(state, s, cold);
    summary = run_simulation(query.get(), s.pattern, s.targets, p);
  }
  report(state, summary);
}
BENCHMARK(BM_StudyOursOneThread)
    ->Args({static_cast<int>(IcpStep::gauss_newton), 1})
    ->Args({static_cast<int>(IcpStep::gauss_newton), 0})
    ->Args({static_cast<int>(IcpStep::anderson), 0})
    ->ArgNames({"step", "cold"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(3);

void BM_StudyOpen3D(benchmark::State& state) {
  Setup& s = setup();
  const SimulationParameters p = study_parameters();
  SimulationSummary summary;
  for (auto _ : state) summary = open3d_study(s, p);
  report(state, summary);
  state.counters["kdtree_build_ms"] = s.kdtree_build_s * 1e3;
  state.counters["target_points"] = static_cast<double>(s.target_cloud->points_.size());
}
BENCHMARK(BM_StudyOpen3D)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);

// Both in one run: the ratio and both methods' errors side by side, thread for thread: on one
// TBB thread (the issue measured Open3D on one) and on every core (Open3D's iterations spread
// over the TBB threads like ours). Open3D's KD-tree is built once, outside the timing, as the
// issue measured it; so is our hierarchy. Ours is "cold" (a fresh query, whose candidate lists
// are built by the study's own queries, inside the timing: what one `register simulate` pays)
// and "warm" (the shared query whose lists are already built: each further study of a
// `register study` grid). `speedup_*` is Open3D's time over our cold one; every time is the
// lowest of three alternating rounds.
void BM_StudyRatioVsOpen3D(benchmark::State& state) {
  Setup& s = setup();
  warm_shared_surface(s);
  const SimulationParameters p = study_parameters();
  struct Times {
    double cold = 0, warm = 0, open3d = 0;
  } one, all;
  SimulationSummary ours, warm, o3d;
  auto seconds_since = [](std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  // Each time is the lowest of kRounds rounds, the three studies alternating within a round:
  // the shared machine's speed swings by up to a quarter within minutes, and a single round
  // lets a slow spell fall on either side of the ratio.
  constexpr int kRounds = 3;
  auto measure = [&](Times& t) {
    t.cold = t.warm = t.open3d = std::numeric_limits<double>::infinity();
    for (int round = 0; round < kRounds; ++round) {
      const spatial::PointMeshQuery fresh(s.mesh, s.roi);
      fresh.prepare_grid();
      auto t0 = std::chrono::steady_clock::now();
      ours = run_simulation(fresh, s.pattern, s.targets, p);
      t.cold = std::min(t.cold, seconds_since(t0));
      t0 = std::chrono::steady_clock::now();
      warm = run_simulation(*s.surface, s.pattern, s.targets, p);
      t.warm = std::min(t.warm, seconds_since(t0));
      t0 = std::chrono::steady_clock::now();
      o3d = open3d_study(s, p);
      t.open3d = std::min(t.open3d, seconds_since(t0));
      // The grid changes the time, never the numbers.
      if (warm.accuracy_rms_mm != ours.accuracy_rms_mm || warm.tre_mm.mean != ours.tre_mm.mean) {
        state.SkipWithError("the warm study's numbers differ from the cold one's");
      }
    }
  };
  for (auto _ : state) {
    {
      tbb::global_control single(tbb::global_control::max_allowed_parallelism, 1);
      measure(one);
    }
    measure(all);
  }
  state.counters["rounds"] = kRounds;
  state.counters["threads"] = static_cast<double>(
      tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism));
  state.counters["ours_1t_s"] = one.cold;
  state.counters["ours_1t_warm_s"] = one.warm;
  state.counters["open3d_1t_s"] = one.open3d;
  state.counters["speedup_1t"] = one.open3d / one.cold;
  state.counters["speedup_1t_warm"] = one.open3d / one.warm;
  state.counters["ours_s"] = all.cold;
  state.counters["ours_warm_s"] = all.warm;
  state.counters["open3d_s"] = all.open3d;
  state.counters["speedup"] = all.open3d / all.cold;
  state.counters["speedup_warm"] = all.open3d / all.warm;
  report(state, ours, "ours_");
  report(state, o3d, "o3d_");
}
BENCHMARK(BM_StudyRatioVsOpen3D)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);

void BM_Chapter4Study(benchmark::State& state) {
  Setup& s = setup();
  const std::filesystem::path config = std::filesystem::path(__FILE__).parent_path() / ".." / "examples" / "chapter4.json";
  std::ifstream in(config);
  const auto study = parse_study_config(nlohmann::json::parse(in), config.parent_path(), config.string());
  double rms_sum = 0;
  for (auto _ : state) {
    // A fresh query, as `register study` makes: its hierarchy, grid frame and lists are timed.
    const spatial::PointMeshQuery surface(s.mesh, s.roi);
    for (const auto& e : study.experiments) {
      const auto pattern = generate_pattern(s.mesh, s.femur, e.regions, e.points, e.pattern_seed).positions();
      rms_sum += run_simulation(surface, pattern, s.targets, e.parameters).accuracy_rms_mm;
    }
  }
  state.counters["experiments"] = static_cast<double>(study.experiments.size());
  benchmark::DoNotOptimize(rms_sum);
}
BENCHMARK(BM_Chapter4Study)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);

}  // namespace

BENCHMARK_MAIN();
