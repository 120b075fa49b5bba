// ICP and the Monte-Carlo simulator on analytic surfaces: exact recovery without noise, a known
// offset recovered, every ICP step stopping at the same minimum, the perturbation scheme escaping a constructed local minimum, identical
// results for 1 and 2 threads, the 2·SD statistics, and degenerate patterns refused.
#include <gtest/gtest.h>

#include <tbb/global_control.h>

#include <cmath>
#include <functional>
#include <limits>
#include <utility>

#include "orthosim/core/error.hpp"
#include "orthosim/core/random.hpp"
#include "orthosim/core/transform.hpp"
#include "orthosim/core/units.hpp"
#include "orthosim/geometry/rigid_fit.hpp"
#include "orthosim/registration/icp.hpp"
#include "orthosim/registration/simulation.hpp"
#include "spatial/analytic_surfaces.hpp"

using Eigen::Vector3d;
using namespace orthosim;
using namespace orthosim::registration;

namespace {

const mesh::TriangleMesh& sphere_mesh() {
  static const mesh::TriangleMesh m = test::make_bumpy_sphere(25.0, 160, 100);
  return m;
}

// Surface points of the upper cap (z > 5) spread by a golden-angle spiral.
std::vector<Vector3d> cap_pattern(const spatial::PointMeshQuery& q, int n, double z_min = 5.0) {
  std::vector<Vector3d> out;
  const double golden = std::numbers::pi * (3.0 - std::sqrt(5.0));
  for (int i = 0; (int)out.size() < n && i < 100 * n; ++i) {
    const double z = 1.0 - 2.0 * (i + 0.5) / (4.0 * n);
    const double r = std::sqrt(1 - z * z);
    const Vector3d dir(r * std::cos(golden * i), r * std::sin(golden * i), z);
    const Vector3d p = q.closest_point(40.0 * dir).point;
    if (p.z() > z_min) out.push_back(p);
  }
  return out;
}

double rotation_error_deg(const Eigen::Isometry3d& t) { return rad_to_deg(rotation_angle(t.linear())); }

TEST(Icp, ZeroNoiseGivesZeroRmsAndIdentity) {
  const spatial::PointMeshQuery q(sphere_mesh());
  const auto pattern = cap_pattern(q, 40);
  ASSERT_EQ(pattern.size(), 40u);
  SimulationParameters p;
  p.noise = {0, 0, 0, 0};
  p.monte_carlo = 4;
  const std::vector<Vector3d> targets = {Vector3d(0, 0, 30)};
  const SimulationSummary s = run_simulation(q, pattern, targets, p);
  EXPECT_LT(s.accuracy_rms_mm, 1e-4);
  for (const auto& t : s.trials) {
    EXPECT_LT(t.rms, 1e-4);
    EXPECT_LT(t.translation_error_mm.norm(), 1e-4);
    EXPECT_LT(t.rotation_error_deg.cwiseAbs().maxCoeff(), 1e-4);
    EXPECT_LT(t.tre_mm[0], 1e-4);
  }
}

TEST(Icp, RecoversAKnownOffsetWithADensePattern) {
  const spatial::PointMeshQuery q(sphere_mesh());
  const auto model_points = cap_pattern(q, 300, -30.0);
  // The points as a camera sees them: model_from_camera = offset (3 mm, 3°).
  const Eigen::Isometry3d offset = make_isometry(Vector3d(3, 0, 0), Vector3d(0, 0, deg_to_rad(3.0)));
  std::vector<Vector3d> camera;
  for (const auto& m : model_points) camera.push_back(offset.inverse() * m);
  const IcpResult r = icp(q, camera);
  EXPECT_TRUE(r.converged);
  const Eigen::Isometry3d err = offset.inverse() * r.transformation;
  EXPECT_LT(err.translation().norm(), 0.01);
  EXPECT_LT(rotation_error_deg(err), 0.01);
  EXPECT_LT(r.rms, 0.01);
  // Plain point-to-point ICP (Fig. 4-1 without acceleration) heads to the same pose, slower.
  IcpCriteria plain;
  plain.step = IcpStep::point_to_point;
  plain.max_iterations = 2000;
  const IcpResult p = icp(q, camera, Eigen::Isometry3d::Identity(), plain);
  EXPECT_GT(p.iterations, r.iterations);
  EXPECT_LT((offset.inverse() * p.transformation).translation().norm(), 0.05);
  // Passes: one per iteration, plus one per guarded pose the safeguard rejected (plain ICP
  // has none); the guarded steps still need fewer passes than the plain one.
  EXPECT_EQ(p.correspondence_passes, p.iterations);
  EXPECT_GE(r.correspondence_passes, r.iterations);
  EXPECT_LT(r.correspondence_passes, p.correspondence_passes);
  // The Anderson-accelerated fit reaches the same pose too.
  IcpCriteria anderson;
  anderson.step = IcpStep::anderson;
  const IcpResult a = icp(q, camera, Eigen::Isometry3d::Identity(), anderson);
  EXPECT_TRUE(a.converged);
  EXPECT_LT((offset.inverse() * a.transformation).translation().norm(), 0.01);
  EXPECT_LT(rotation_error_deg(offset.inverse() * a.transformation), 0.01);
  EXPECT_LT(a.correspondence_passes, p.correspondence_passes);
}

TEST(Icp, PerturbationEscapesALocalMinimum) {
  // Two hills: the pattern is sampled on hill A (at the origin); hill B (at (10, 10)) is wider
  // and lower. Starting over hill B, a single ICP settles there with a residual; the start
  // shifted by (−δ, −δ) lands on hill A and reaches RMS ≈ 0.
  auto h = [](double x, double y) {
    return 6.0 * std::exp(-(x * x) / (2 * 3.0 * 3.0) - (y * y) / (2 * 2.2 * 2.2)) +
           5.0 * std::exp(-((x - 10) * (x - 10) + (y - 10) * (y - 10)) / (2 * 3.6 * 3.6));
  };
  const auto field = test::make_height_field(h, -15, 25, -15, 25, 200);
  const spatial::PointMeshQuery q(field);
  std::vector<Vector3d> pattern;
  for (double x = -6; x <= 6; x += 1.5)
    for (double y = -6; y <= 6; y += 1.5)
      if (x * x + y * y <= 36) pattern.push_back(q.closest_point(Vector3d(x, y, h(x, y))).point);
  // Camera points = the pattern; the start puts them over hill B.
  Eigen::Isometry3d start = Eigen::Isometry3d::Identity();
  start.translation() = Vector3d(10.6, 9.5, 0.0);
  const IcpResult single = icp(q, pattern, start);
  EXPECT_GT(single.rms, 0.05) << "the single start should be trapped on hill B";
  EXPECT_GT(single.transformation.translation().head<2>().norm(), 5.0);
  IcpWorkspace ws;
  const PerturbedIcpResult multi = icp_with_perturbations(q, pattern, start, {10.0, 5.0}, {}, ws);
  EXPECT_LT(multi.best.rms, 1e-3) << multi.best.iterations << " " << multi.best.converged << "\n" << multi.best.transformation.matrix();
  EXPECT_NE(multi.best_start, 0);
  EXPECT_LT(multi.best.transformation.translation().norm(), 0.05);
}

// An anisotropic hill: its slopes, tilt and elongation pin all six degrees of freedom, so the
// sum of squared distances has one well-defined minimum near the identity.
const mesh::TriangleMesh& hill_mesh() {
  static const mesh::TriangleMesh m = test::make_height_field(
      [](double x, double y) { return 6.0 * std::exp(-(x * x) / (2 * 3.0 * 3.0) - (y * y) / (2 * 2.2 * 2.2)); },
      -15, 15, -15, 15, 150);
  return m;
}

// Points on the hill, each moved off the surface by σ = 0.3 mm (fixed seed): a residual at the
// minimum, as in a real registration.
std::vector<Vector3d> noisy_hill_points(const spatial::PointMeshQuery& q) {
  auto rng = make_stream_rng(7, 0);
  std::vector<Vector3d> out;
  for (double x = -6; x <= 6; x += 1.5)
    for (double y = -6; y <= 6; y += 1.5) {
      const Vector3d on = q.closest_point(Vector3d(x, y, 6.0 * std::exp(-(x * x) / 18.0 - (y * y) / 9.68))).point;
      out.push_back(on + 0.3 * Vector3d(standard_normal(rng), standard_normal(rng), standard_normal(rng)));
    }
  return out;
}

TEST(Icp, EveryStepStopsAtTheSameMinimumOfTheDistances) {
  const spatial::PointMeshQuery q(hill_mesh());
  const auto points = noisy_hill_points(q);
  const Eigen::Isometry3d start = make_isometry(Vector3d(1.5, -1.0, 0.8), Vector3d(deg_to_rad(2.0), 0, deg_to_rad(-3.0)));
  IcpCriteria tight;
  tight.rms_change_mm = 1e-13;
  tight.max_iterations = 20000;
  std::vector<IcpResult> results;
  for (IcpStep step : {IcpStep::gauss_newton, IcpStep::anderson, IcpStep::point_to_point}) {
    tight.step = step;
    results.push_back(icp(q, points, start, tight));
    EXPECT_TRUE(results.back().converged) << icp_step_name(step);
  }
  EXPECT_GT(results[0].rms, 0.1);  // a residual: the minimum is not a perfect fit
  for (std::size_t k = 1; k < results.size(); ++k) {
    const Eigen::Isometry3d diff = results[0].transformation.inverse() * results[k].transformation;
    EXPECT_LT(diff.translation().norm(), 1e-4) << k;
    EXPECT_LT(rotation_error_deg(diff), 1e-4) << k;
    EXPECT_NEAR(results[k].rms, results[0].rms, 1e-9) << k;
  }
  // The Gauss–Newton pose is a fixed point of Fig. 4-1's step: the paired fit to its closest
  // points returns it.
  std::vector<Vector3d> closest;
  for (const auto& p : points) closest.push_back(q.closest_point(results[0].transformation * p).point);
  const Eigen::Isometry3d refit = geometry::fit_rigid(points, closest, {}, "test").target_from_source;
  EXPECT_LT((refit.inverse() * results[0].transformation).translation().norm(), 1e-6);
  // Gauss–Newton needs the fewest passes, point-to-point by far the most.
  EXPECT_LT(results[0].correspondence_passes, results[1].correspondence_passes);
  EXPECT_LT(results[1].correspondence_passes, results[2].correspondence_passes);
}

TEST(Icp, TheDeepestAndersonMixingReachesTheSameMinimum) {
  // Depth kMaxAndersonDepth fills the whole mixing matrix (more than six steps: dependent
  // columns); the registration still stops at the minimum Gauss–Newton finds.
  const spatial::PointMeshQuery q(hill_mesh());
  const auto points = noisy_hill_points(q);
  const Eigen::Isometry3d start = make_isometry(Vector3d(1.5, -1.0, 0.8), Vector3d(deg_to_rad(2.0), 0, deg_to_rad(-3.0)));
  IcpCriteria tight;
  tight.rms_change_mm = 1e-13;
  tight.max_iterations = 20000;
  const IcpResult reference = icp(q, points, start, tight);
  tight.step = IcpStep::anderson;
  tight.anderson_depth = IcpCriteria::kMaxAndersonDepth;
  const IcpResult deep = icp(q, points, start, tight);
  EXPECT_TRUE(deep.converged);
  EXPECT_GT(deep.iterations, IcpCriteria::kMaxAndersonDepth + 2);  // the history was full
  const Eigen::Isometry3d diff = reference.transformation.inverse() * deep.transformation;
  EXPECT_LT(diff.translation().norm(), 1e-4);
  EXPECT_LT(rotation_error_deg(diff), 1e-4);
  EXPECT_NEAR(deep.rms, reference.rms, 1e-9);
}

// The message of the InputError that `run` throws (empty when none).
template <class F>
std::string input_error_of(F&& run) {
  try {
    run();
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(Icp, CriteriaOutOfRangeAreRefusedNamingTheField) {
  // anderson_depth 9 used to overrun the 8-column mixing matrix (a crash in Release).
  const spatial::PointMeshQuery q(hill_mesh());
  const auto points = noisy_hill_points(q);
  for (int depth : {0, -1, IcpCriteria::kMaxAndersonDepth + 1, 1000}) {
    IcpCriteria c;
    c.step = IcpStep::anderson;
    c.anderson_depth = depth;
    const std::string what = input_error_of([&] { (void)icp(q, points, Eigen::Isometry3d::Identity(), c); });
    EXPECT_EQ(what.rfind("IcpCriteria::anderson_depth: must be from 1 to 8", 0), 0u) << depth << ": " << what;
  }
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::vector<std::pair<std::string, std::function<void(IcpCriteria&)>>> cases = {
      {"IcpCriteria::max_iterations", [](IcpCriteria& c) { c.max_iterations = 0; }},
      {"IcpCriteria::rms_change_mm", [](IcpCriteria& c) { c.rms_change_mm = -1e-6; }},
      {"IcpCriteria::rms_change_mm", [&](IcpCriteria& c) { c.rms_change_mm = nan; }},
      {"IcpCriteria::step", [](IcpCriteria& c) { c.step = static_cast<IcpStep>(7); }},
      {"IcpCriteria::neighbourhood_margin_mm", [](IcpCriteria& c) { c.neighbourhood_margin_mm = -0.5; }},
      {"IcpCriteria::neighbourhood_margin_mm",
       [](IcpCriteria& c) { c.neighbourhood_margin_mm = std::numeric_limits<double>::infinity(); }},
      {"IcpCriteria::neighbourhood_rebuilds", [](IcpCriteria& c) { c.neighbourhood_rebuilds = -1; }},
  };
  for (const auto& [field, spoil] : cases) {
    IcpCriteria c;
    spoil(c);
    const std::string what = input_error_of([&] { c.validate(); });
    EXPECT_EQ(what.rfind(field + ": ", 0), 0u) << field << ": " << what;
  }
  IcpCriteria edge;  // the ends of every range are accepted
  edge.max_iterations = 1;
  edge.rms_change_mm = 0;
  edge.anderson_depth = 1;
  edge.neighbourhood_margin_mm = 0;
  edge.neighbourhood_rebuilds = 0;
  EXPECT_NO_THROW(edge.validate());
  EXPECT_NO_THROW(IcpCriteria{}.validate());
}

TEST(Simulation, ParametersOutOfRangeAreRefusedNamingTheField) {
  const spatial::PointMeshQuery q(sphere_mesh());
  const auto pattern = cap_pattern(q, 12);
  const double inf = std::numeric_limits<double>::infinity();
  const std::vector<std::pair<std::string, std::function<void(SimulationParameters&)>>> cases = {
      {"NoiseModel::point_variation_mm", [](SimulationParameters& p) { p.noise.point_variation_mm = -1; }},
      {"NoiseModel::human_mm", [&](SimulationParameters& p) { p.noise.human_mm = inf; }},
      {"NoiseModel::segmentation_mm", [](SimulationParameters& p) { p.noise.segmentation_mm = -0.1; }},
      {"NoiseModel::tracking_mm", [](SimulationParameters& p) { p.noise.tracking_mm = -0.1; }},
      {"InitialRegistration::translation_mm", [](SimulationParameters& p) { p.initial.translation_mm = -1; }},
      {"InitialRegistration::rotation_deg", [](SimulationParameters& p) { p.initial.rotation_deg = -1; }},
      {"InitialRegistration::landmark_noise_mm", [](SimulationParameters& p) { p.initial.landmark_noise_mm = -1; }},
      {"initial landmarks", [](SimulationParameters& p) { p.initial.landmarks = {{0, 0, 0}, {1, 1, 1}}; }},
      {"Perturbation::delta_mm", [&](SimulationParameters& p) { p.perturbation.delta_mm = inf; }},
      {"Perturbation::theta_deg", [&](SimulationParameters& p) { p.perturbation.theta_deg = -inf; }},
      {"IcpCriteria::anderson_depth", [](SimulationParameters& p) { p.criteria.anderson_depth = 9; }},
      {"SimulationParameters::monte_carlo", [](SimulationParameters& p) { p.monte_carlo = 0; }},
  };
  for (const auto& [field, spoil] : cases) {
    SimulationParameters p;
    p.monte_carlo = 1;
    spoil(p);
    const std::string what = input_error_of([&] { (void)run_simulation(q, pattern, {}, p); });
    EXPECT_EQ(what.rfind(field + ": ", 0), 0u) << field << ": " << what;
  }
}

TEST(Icp, GaussNewtonStepsPullAFarStartOntoTheSurface) {
  // A Table 4-1 start (5 mm in x and y, 5° about z) plus 4 mm off a gently curved cap (radius
  // 25 mm), points 0.5 mm off the surface: two Gauss–Newton steps bring them to the minimum,
  // point-to-point ICP is still creeping.
  const spatial::PointMeshQuery q(sphere_mesh());
  auto rng = make_stream_rng(7, 1);
  std::vector<Vector3d> points;
  for (const auto& c : cap_pattern(q, 40)) {
    points.push_back(c + 0.5 * Vector3d(standard_normal(rng), standard_normal(rng), standard_normal(rng)));
  }
  const Eigen::Isometry3d start = make_isometry(Vector3d(5, 5, 4), Vector3d(0, 0, deg_to_rad(5.0)));
  EXPECT_GT(rms_to_surface(q, points, start), 4.0);
  IcpCriteria two_steps;
  two_steps.max_iterations = 3;
  IcpCriteria full;
  std::vector<IcpResult> early, converged;
  for (IcpStep step : {IcpStep::gauss_newton, IcpStep::anderson, IcpStep::point_to_point}) {
    two_steps.step = full.step = step;
    early.push_back(icp(q, points, start, two_steps));
    converged.push_back(icp(q, points, start, full));
  }
  EXPECT_EQ(early[0].correspondence_passes, 3);  // no step rejected
  EXPECT_LT(early[0].rms, converged[0].rms + 0.01);
  EXPECT_GT(early[2].rms, 3.0 * early[0].rms);
  EXPECT_TRUE(converged[0].converged);
  EXPECT_LT(converged[0].correspondence_passes, converged[1].correspondence_passes);
  EXPECT_LT(converged[1].correspondence_passes, converged[2].correspondence_passes);
}

TEST(Icp, ARejectedGaussNewtonStepIsReplacedByThePlainStep) {
  // 4 mm above a steep hill (crest radius ≈ 0.8 mm) the linearised distances overshoot: the
  // safeguard replaces the step by Fig. 4-1's step from the same pose (one extra pass), which
  // lands exactly where point-to-point ICP does, and the registration goes on accelerated.
  const spatial::PointMeshQuery q(hill_mesh());
  const auto points = noisy_hill_points(q);
  const Eigen::Isometry3d start = make_isometry(Vector3d(5, 5, 4), Vector3d(0, 0, deg_to_rad(5.0)));
  IcpCriteria one_step;
  one_step.max_iterations = 2;
  const IcpResult gn = icp(q, points, start, one_step);
  one_step.step = IcpStep::point_to_point;
  const IcpResult pp = icp(q, points, start, one_step);
  EXPECT_EQ(gn.correspondence_passes, 3);
  EXPECT_EQ(pp.correspondence_passes, 2);
  EXPECT_EQ(gn.rms, pp.rms);
  EXPECT_TRUE(gn.transformation.isApprox(pp.transformation, 1e-12));
}

TEST(Icp, StepNamesRoundTripAndUnknownNamesAreRefused) {
  for (IcpStep step : {IcpStep::gauss_newton, IcpStep::anderson, IcpStep::point_to_point}) {
    EXPECT_EQ(parse_icp_step(icp_step_name(step), "test"), step);
  }
  try {
    (void)parse_icp_step("levenberg", "study.json");
    FAIL() << "an unknown step name must be refused";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("study.json"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("levenberg"), std::string::npos);
  }
}

TEST(Simulation, IdenticalResultsForOneAndTwoThreads) {
  const spatial::PointMeshQuery q(sphere_mesh());
  const auto pattern = cap_pattern(q, 20);
  SimulationParameters p;
  p.monte_carlo = 12;
  p.seed = 99;
  p.initial.translation_mm = 1.0;
  p.initial.rotation_deg = 1.0;
  const std::vector<Vector3d> targets = {Vector3d(0, 0, 30), Vector3d(20, 0, 10)};
  SimulationSummary one, two;
  {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, 1);
    one = run_simulation(q, pattern, targets, p);
  }
  {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, 2);
    two = run_simulation(q, pattern, targets, p);
  }
  ASSERT_EQ(one.trials.size(), two.trials.size());
  for (std::size_t i = 0; i < one.trials.size(); ++i) {
    EXPECT_EQ(one.trials[i].transformation.matrix(), two.trials[i].transformation.matrix());
    EXPECT_EQ(one.trials[i].rms, two.trials[i].rms);
  }
  EXPECT_EQ(one.accuracy_rms_mm, two.accuracy_rms_mm);
  EXPECT_EQ(one.translation_mm.all_2sd, two.translation_mm.all_2sd);
  // Another seed gives other draws.
  p.seed = 100;
  EXPECT_NE(run_simulation(q, pattern, targets, p).accuracy_rms_mm, one.accuracy_rms_mm);
}

TEST(Simulation, NeighbourhoodCacheGivesTheSameRegistrations) {
  const spatial::PointMeshQuery q(sphere_mesh());
  const auto pattern = cap_pattern(q, 20);
  SimulationParameters p;
  p.monte_carlo = 6;
  p.criteria.neighbourhood_cache = false;
  p.criteria.candidate_grid = false;
  const auto plain = run_simulation(q, pattern, {}, p);
  p.criteria.neighbourhood_cache = true;
  const auto cached = run_simulation(q, pattern, {}, p);
  // Every path gives the same bits (ties go to the lower slot), so the registrations agree
  // exactly, not only within a tolerance.
  for (std::size_t i = 0; i < plain.trials.size(); ++i) {
    EXPECT_EQ(plain.trials[i].transformation.matrix(), cached.trials[i].transformation.matrix()) << i;
    EXPECT_EQ(plain.trials[i].correspondence_passes, cached.trials[i].correspondence_passes) << i;
  }
}

TEST(Simulation, CandidateGridGivesTheSameRegistrations) {
  // The grid is a speed switch: the closest points are exact either way (ties between equally
  // close triangles may differ in the last bit, hence the tolerance).
  const spatial::PointMeshQuery q(sphere_mesh());
  const auto pattern = cap_pattern(q, 30);
  SimulationParameters p;
  p.monte_carlo = 8;
  p.perturbation.delta_mm = 10.0;  // starts beyond the grid's band: both paths are exercised
  p.criteria.neighbourhood_cache = false;  // else the grid is not consulted
  p.criteria.candidate_grid = false;
  const auto plain = run_simulation(q, pattern, {}, p);
  p.criteria.candidate_grid = true;
  const auto gridded = run_simulation(q, pattern, {}, p);
  for (std::size_t i = 0; i < plain.trials.size(); ++i) {
    EXPECT_LT((plain.trials[i].transformation.matrix() - gridded.trials[i].transformation.matrix()).cwiseAbs().maxCoeff(),
              1e-9);
    EXPECT_NEAR(plain.trials[i].rms, gridded.trials[i].rms, 1e-12);
    EXPECT_EQ(plain.trials[i].icp_iterations, gridded.trials[i].icp_iterations);
  }
}

TEST(Icp, SlidingPointsLeaveTheirNeighbourhoodsForTheGrid) {
  // Point-to-point steps from a 3 mm / 4° offset: the points creep towards the minimum in
  // small steps and keep leaving the neighbourhoods they settle in. Each stops rebuilding
  // after IcpCriteria::neighbourhood_rebuilds lists and goes on through the grid; the answers
  // are the hierarchy's, to the bit, either way.
  const spatial::PointMeshQuery q(sphere_mesh());
  const auto pattern = cap_pattern(q, 40);
  const Eigen::Isometry3d start = rotation_about_axis(Vector3d(0.3, -0.2, 1.0).normalized(), deg_to_rad(4.0), Vector3d::Zero()) *
                                  Eigen::Translation3d(2.0, -1.5, 1.0);
  IcpCriteria c;
  c.step = IcpStep::point_to_point;
  c.neighbourhood_cache = false;
  c.candidate_grid = false;
  const IcpResult plain = icp(q, pattern, start, c);
  ASSERT_GT(plain.iterations, 10);
  auto most_rebuilds = [](const IcpWorkspace& ws) {
    int most = 0;
    for (const auto& n : ws.neighbourhoods) most = std::max(most, n.rebuilds);
    return most;
  };
  c.neighbourhood_cache = true;
  c.candidate_grid = true;
  for (int limit : {2, 1000}) {
    c.neighbourhood_rebuilds = limit;
    IcpWorkspace ws;
    const IcpResult r = icp(q, pattern, start, c, ws);
    EXPECT_EQ(r.iterations, plain.iterations) << limit;
    EXPECT_EQ(r.rms, plain.rms) << limit;
    EXPECT_EQ(r.transformation.matrix(), plain.transformation.matrix()) << limit;
    if (limit == 2) {
      EXPECT_EQ(most_rebuilds(ws), 2);  // some point reached the limit, none went past it
    } else {
      EXPECT_GT(most_rebuilds(ws), 2);  // without the limit they do rebuild more often
    }
  }
}

TEST(Icp, CandidateGridMatchesTheHierarchyIterationByIteration) {
  // One registration with the iteration limit 1, 2, ... : the pose after every iteration agrees.
  const spatial::PointMeshQuery q(sphere_mesh());
  const auto pattern = cap_pattern(q, 40);
  const Eigen::Isometry3d start = rotation_about_axis(Vector3d(0.3, -0.2, 1.0).normalized(), deg_to_rad(4.0), Vector3d::Zero()) *
                                  Eigen::Translation3d(1.5, -1.0, 0.8);
  for (int limit = 1; limit <= 12; ++limit) {
    IcpCriteria c;
    c.max_iterations = limit;
    c.neighbourhood_cache = false;
    c.candidate_grid = false;
    const IcpResult a = icp(q, pattern, start, c);
    c.candidate_grid = true;
    const IcpResult b = icp(q, pattern, start, c);
    EXPECT_EQ(a.iterations, b.iterations);
    EXPECT_NEAR(a.rms, b.rms, 1e-12) << limit;
    EXPECT_LT((a.transformation.matrix() - b.transformation.matrix()).cwiseAbs().maxCoeff(), 1e-10) << limit;
  }
}

TEST(Simulation, NoiseRaisesRmsToTheCombinedNoiseLevel) {
  const spatial::PointMeshQuery q(sphere_mesh());
  const auto pattern = cap_pattern(q, 40);
  SimulationParameters p;
  p.monte_carlo = 40;
  p.noise = {0.0, 0.5, 0.3, 0.25};
  const SimulationSummary s = run_simulation(q, pattern, {}, p);
  // Registration absorbs 6 of the 3n degrees of freedom, and only the normal component of the
  // noise is residual: RMS ≈ combined noise per axis (eq. 4-1) ≈ 0.63 mm, a bit lower.
  EXPECT_GT(s.accuracy_rms_mm, 0.4);
  EXPECT_LT(s.accuracy_rms_mm, 0.7);
  EXPECT_GT(s.translation_mm.all_2sd, 0.0);
  EXPECT_NEAR(p.noise.combined_mm(), std::sqrt(0.25 + 0.09 + 0.0625), 1e-12);
}

TEST(Simulation, SummaryStatisticsByHand) {
  std::vector<RegistrationTrial> trials(3);
  const double tx[3] = {1, 2, 6};
  for (int i = 0; i < 3; ++i) {
    trials[(std::size_t)i].rms = i + 1.0;
    trials[(std::size_t)i].translation_error_mm = Vector3d(tx[i], 0, 0);
    trials[(std::size_t)i].tre_mm = {double(i), double(10 + i)};
    trials[(std::size_t)i].correspondence_passes = 100 + 10 * i;
  }
  const SimulationSummary s = summarise(trials);
  EXPECT_DOUBLE_EQ(s.accuracy_rms_mm, 2.0);
  EXPECT_DOUBLE_EQ(s.mean_correspondence_passes, 110.0);
  // x: mean 3, SD sqrt((4+1+9)/2) = sqrt(7).
  EXPECT_NEAR(s.translation_mm.axis_2sd.x(), 2 * std::sqrt(7.0), 1e-12);
  EXPECT_EQ(s.translation_mm.axis_2sd.y(), 0.0);
  // All axes from the trace: sqrt((7 + 0 + 0)/3).
  EXPECT_NEAR(s.translation_mm.all_2sd, 2 * std::sqrt(7.0 / 3.0), 1e-12);
  // Per target: {0, 1, 2} and {10, 11, 12}.
  ASSERT_EQ(s.tre_by_target_mm.size(), 2u);
  EXPECT_NEAR(s.tre_by_target_mm[0].mean, 1.0, 1e-12);
  EXPECT_NEAR(s.tre_by_target_mm[1].max, 12.0, 1e-12);
  EXPECT_NEAR(s.tre_by_target_mm[1].p95, 11.9, 1e-12);
  EXPECT_NEAR(s.tre_mm.mean, 6.0, 1e-12);
  EXPECT_DOUBLE_EQ(s.tre_mm.max, 12.0);
  // p95 of {0,1,2,10,11,12}: position 4.75 → 11 + 0.75.
  EXPECT_NEAR(s.tre_mm.p95, 11.75, 1e-12);
}

TEST(Simulation, PerturbationStartsFollowTable4_1) {
  const auto s = perturbation_starts({5.0, 5.0}, Vector3d(1, 2, 3));
  ASSERT_EQ(s.size(), 9u);
  EXPECT_TRUE(s[0].matrix().isIdentity(1e-15));
  // Perturbation 1: −δ, −δ, +θ about z through the centre: the centre moves by (−5, −5, 0).
  EXPECT_LT((s[1] * Vector3d(1, 2, 3) - Vector3d(-4, -3, 3)).norm(), 1e-12);
  EXPECT_NEAR(rad_to_deg(matrix_to_euler_xyz(s[1].linear()).z()), 5.0, 1e-12);
  EXPECT_NEAR(rad_to_deg(matrix_to_euler_xyz(s[8].linear()).z()), -5.0, 1e-12);
  EXPECT_LT((s[8] * Vector3d(1, 2, 3) - Vector3d(6, 7, 3)).norm(), 1e-12);
}

TEST(Simulation, DegeneratePatternsAreRefused) {
  const spatial::PointMeshQuery q(sphere_mesh());
  SimulationParameters p;
  p.monte_carlo = 1;
  const std::vector<Vector3d> line = {{0, 0, 25}, {1, 1, 25}, {2, 2, 25}, {3, 3, 25}};
  const std::vector<Vector3d> two = {{0, 0, 25}, {1, 1, 25}};
  for (const auto* pat : {&line, &two}) {
    try {
      run_simulation(q, *pat, {}, p, "line.csv");
      FAIL();
    } catch (const InputError& e) {
      const std::string what = e.what();
      EXPECT_EQ(what.rfind("line.csv: ", 0), 0u) << what;
      EXPECT_TRUE(what.find("collinear") != std::string::npos || what.find("at least 3") != std::string::npos) << what;
    }
  }
}

}  // namespace
