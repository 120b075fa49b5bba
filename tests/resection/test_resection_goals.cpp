// Issue 22: goals beyond ROM (the alpha angle), combined targets, a surgeon's limits, "not
// reached is not success" (exit 3), the removed volume, the margin from registration.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>

#include <nlohmann/json.hpp>

#include "orthosim/anatomy/alpha_angle.hpp"
#include "orthosim/anatomy/frames.hpp"
#include "orthosim/anatomy/landmarks.hpp"
#include "orthosim/anatomy/side.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/mesh/checks.hpp"
#include "orthosim/mesh/io.hpp"
#include "orthosim/phantom/hip_phantom.hpp"
#include "orthosim/resection/resection.hpp"
#include "orthosim/resection/sphericity.hpp"
#include "orthosim/rom/hip_setup.hpp"
#include "orthosim/rom/motion.hpp"
#include "phantom_cases.hpp"
#include "support/cli.hpp"
#include "support/sanitizer.hpp"

namespace orthosim::resection {
namespace {

const phantom::HipPhantom& goal_phantom(phantom::HipVariant v) { return testing::resection_phantom(v); }
HipModel goal_hip(const phantom::HipPhantom& ph) { return testing::resection_phantom_hip(ph); }

/// `orthosim anatomy alpha`'s measurement: its own head fit on the mesh given.
double fitted_max_alpha(const mesh::TriangleMesh& femur, const anatomy::HipFrames& frames) {
  const Eigen::Matrix3d axes = frames.femur_from_femoral_frame.linear();
  const auto r = anatomy::measure_alpha_angle(femur, frames.head_centre_mm, axes.col(2),
                                              -anatomy::side_sign(frames.side) * axes.col(1));
  return r.max_alpha_deg;
}

const ResectionPlan& alpha50_plan() {
  static const ResectionPlan plan = [] {
    ResectionOptions o;
    o.closed_loop_all_six = false;
    return plan_resection(goal_hip(goal_phantom(phantom::HipVariant::kCam)), {{"alpha", 50.0}}, o);
  }();
  return plan;
}

TEST(SphericityGoal, ClockRangesAreTheRunsAboveTheTarget) {
  AlphaProfile p;
  for (int i = 0; i < 12; ++i) {
    p.clock_deg.push_back(30.0 * i);
    p.alpha_deg.push_back(i == 11 || i <= 2 ? 65.0 : 40.0);  // 11:00 … 2:00 exceed 50°
  }
  p.threshold_mm = 0.5;
  const auto g = make_sphericity_goal(p, 50.0, std::nullopt);
  ASSERT_EQ(g.clock_ranges_deg.size(), 1u);
  EXPECT_DOUBLE_EQ(g.clock_ranges_deg[0].first, 315.0);   // half a spacing before 11:00
  EXPECT_DOUBLE_EQ(g.clock_ranges_deg[0].second, 435.0);  // half a spacing after 2:00
  EXPECT_DOUBLE_EQ(clock_distance_deg(0.0, g.clock_ranges_deg), 0.0);
  EXPECT_DOUBLE_EQ(clock_distance_deg(90.0, g.clock_ranges_deg), 15.0);
  EXPECT_DOUBLE_EQ(clock_distance_deg(300.0, g.clock_ranges_deg), 15.0);
  EXPECT_DOUBLE_EQ(clock_distance_deg(180.0, g.clock_ranges_deg), 105.0);
  EXPECT_TRUE(make_sphericity_goal(p, 70.0, std::nullopt).clock_ranges_deg.empty());
}

TEST(SphericityGoal, SolidIsTheBoneOutsideTheSphereAndTheNeck) {
  SphericityGoal g;
  g.frame = {Eigen::Vector3d(1, 2, 3), 24.0, Eigen::Vector3d::UnitX()};
  g.clock = anatomy::ClockFrame::make(Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitZ(), Eigen::Vector3d::UnitY());
  g.cut_start_deg = 49;
  g.allowance_mm = 0.25;
  g.clock_ranges_deg = {{0.0, 360.0}};
  const Eigen::Vector3d c = g.frame.head_centre;
  auto at = [&](double theta_deg, double r) -> Eigen::Vector3d {
    const double t = theta_deg * M_PI / 180.0;
    return c + r * Eigen::Vector3d(std::cos(t), 0, std::sin(t));  // 12 o'clock plane
  };
  // On the sphere above θt: inside the solid exactly beyond R + a.
  EXPECT_NEAR(sphericity_solid(g, at(70, 26.25)), -2.0, 1e-9);
  EXPECT_NEAR(sphericity_solid(g, at(70, 23.25)), 1.0, 1e-9);
  // The articular cap is never cut.
  EXPECT_GT(sphericity_solid(g, at(130, 30.0)), 0.0);
  // Below θt the allowed surface is the neck of radius (R + a)·sin θt, flaring out.
  const double rho_t = 24.25 * std::sin(49 * M_PI / 180.0);
  const double x_t = 24.25 * std::cos(49 * M_PI / 180.0);
  EXPECT_NEAR(sphericity_solid(g, c + Eigen::Vector3d(x_t + 1e-6, 0, rho_t + 1.0)), -1.0, 1e-3);
  EXPECT_GT(sphericity_solid(g, c + Eigen::Vector3d(x_t + 10.0, 0, rho_t + 1.0)), 0.0);  // flared: kept
  // Outside the clock range (posterior) nothing is cut.
  g.clock_ranges_deg = {{60.0, 120.0}};
  EXPECT_GT(sphericity_solid(g, c + 27.0 * Eigen::Vector3d(std::cos(1.2), -std::sin(1.2), 0)), 0.0);
}

TEST(ResectionGoals, AlphaTargetBringsTheCamBelowTheTargetAndTheHealthyFemurLosesNothing) {
  ORTHOSIM_RELEASE_SUITE_ONLY("the alpha goal carves a 40k-facet femur");
  const auto& cam = goal_phantom(phantom::HipVariant::kCam);
  const auto& plan = alpha50_plan();
  ASSERT_TRUE(plan.sphericity);
  EXPECT_TRUE(plan.sphericity->reached);
  EXPECT_TRUE(plan.reached);
  ASSERT_FALSE(plan.sphericity->clock_ranges_deg.empty());
  ASSERT_TRUE(plan.alpha_before_deg);
  EXPECT_GT(*plan.alpha_before_deg, 65.0);
  // `anatomy alpha` on the written mesh, with its own head fit: ≤ 52° (issue 22 acceptance).
  const double after = fitted_max_alpha(plan.femur_resected, goal_hip(cam).frames);
  EXPECT_LE(after, 52.0);
  EXPECT_GT(after, 40.0);  // not below a healthy head's: the neck was not cut away
  // The removed volume is the mesh volumes' difference; the level set agrees within 2 %.
  EXPECT_GT(plan.total_volume_mm3, 100.0);
  EXPECT_NEAR(plan.level_set_volume_mm3, plan.total_volume_mm3, 0.02 * plan.total_volume_mm3);
  EXPECT_TRUE(mesh::check_mesh(plan.femur_resected).valid_solid());
  // Bone left the cam's clock only: the far side's alpha is untouched.
  ASSERT_EQ(plan.alpha_before_per_clock_deg.size(), plan.alpha_after_per_clock_deg.size());
  for (std::size_t i = 0; i < plan.alpha_clock_deg.size(); ++i) {
    if (std::abs(plan.alpha_clock_deg[i] - 255.0) < 30.0) {  // 7:30–9:30, opposite the cam at 2:30
      EXPECT_DOUBLE_EQ(plan.alpha_after_per_clock_deg[i], plan.alpha_before_per_clock_deg[i]);
    }
  }
  ASSERT_TRUE(plan.metrics);
  EXPECT_LE(plan.metrics->max_depth_mm, cam.truth.cam_height_mm + 1.0);

  ResectionOptions o;
  o.closed_loop_all_six = false;
  const auto healthy = plan_resection(goal_hip(goal_phantom(phantom::HipVariant::kHealthy)), {{"alpha", 50.0}}, o);
  EXPECT_TRUE(healthy.regions.empty());
  EXPECT_EQ(healthy.total_volume_mm3, 0.0);
  EXPECT_TRUE(healthy.reached);
}

TEST(ResectionGoals, CombinedTargetsReachEach) {
  ORTHOSIM_RELEASE_SUITE_ONLY("a sweep and the alpha goal on a 40k-facet femur");
  const auto& cam = goal_phantom(phantom::HipVariant::kCam);
  ResectionOptions o;
  o.closed_loop_all_six = false;
  // ir90 at 30°: past the bump's distal part that the alpha goal alone leaves.
  const auto plan = plan_resection(goal_hip(cam), {{"ir90", 30.0}, {"alpha", 50.0}}, o);
  EXPECT_TRUE(plan.reached);
  ASSERT_EQ(plan.closed_loop.size(), 1u);
  EXPECT_GE(plan.closed_loop[0].after_deg, 29.5);
  ASSERT_TRUE(plan.sphericity && plan.sphericity->after_max_deg);
  EXPECT_LE(*plan.sphericity->after_max_deg, 52.0);
  // The union removes at least what the alpha goal alone removes.
  EXPECT_GE(plan.total_volume_mm3, alpha50_plan().total_volume_mm3 - 5.0);
}

TEST(ResectionGoals, DepthLimitRefusesAnUnreachableTargetAtOnceOrPlansUpToIt) {
  const auto& cam = goal_phantom(phantom::HipVariant::kCam);
  ResectionOptions o;
  o.closed_loop_all_six = false;
  const auto refused = plan_resection(goal_hip(cam), {{"ir90", 89.0}}, o);
  EXPECT_FALSE(refused.reached);
  ASSERT_EQ(refused.stopped_by.size(), 1u);
  EXPECT_EQ(refused.stopped_by[0], "max-depth");
  EXPECT_TRUE(refused.regions.empty());
  ASSERT_EQ(refused.sweeps.size(), 1u);
  EXPECT_GT(refused.sweeps[0].needed_depth_mm, o.limits.max_depth_mm);
  EXPECT_GT(refused.sweeps[0].swept_to_deg, refused.sweeps[0].pathologic_deg);
  EXPECT_LT(refused.sweeps[0].swept_to_deg, 89.0);

  // A shallow limit, planned up to it: no cut deeper than the limit.
  o.limits.max_depth_mm = 1.5;
  o.plan_within_limits = true;
  const auto capped = plan_resection(goal_hip(cam), {{"ir90", 30.0}}, o);
  EXPECT_FALSE(capped.reached);
  ASSERT_FALSE(capped.stopped_by.empty());
  EXPECT_EQ(capped.stopped_by[0], "max-depth");
  ASSERT_TRUE(capped.metrics);
  EXPECT_LE(capped.metrics->max_depth_mm, 1.5 + 0.3);
  EXPECT_GT(capped.closed_loop[0].after_deg, capped.closed_loop[0].before_deg);
}

TEST(ResectionGoals, ClockAndNeckSectionLimitsStopThePlanAndSaySo) {
  ORTHOSIM_RELEASE_SUITE_ONLY("two plans on a 40k-facet femur");
  const auto& cam = goal_phantom(phantom::HipVariant::kCam);
  ResectionOptions o;
  o.closed_loop_all_six = false;
  // Posterior only (7:00–10:00): the cam at 2:30 stays, the target is not reached.
  o.limits.clock_range_deg = parse_clock_range("7:00-10:00");
  const auto clock = plan_resection(goal_hip(cam), {{"alpha", 50.0}}, o);
  EXPECT_FALSE(clock.reached);
  EXPECT_NE(std::find(clock.stopped_by.begin(), clock.stopped_by.end(), "clock"), clock.stopped_by.end());
  EXPECT_LT(clock.total_volume_mm3, 1.0);

  o.limits.clock_range_deg.reset();
  // Every section at or beyond the junction keeps 95 % of its area: the alpha goal thins the
  // junction by about 11 % on this phantom, so the cut is made shallower until it holds.
  o.limits.min_neck_section_fraction = 0.95;
  const auto neck = plan_resection(goal_hip(cam), {{"alpha", 50.0}}, o);
  EXPECT_FALSE(neck.reached);
  EXPECT_NE(std::find(neck.stopped_by.begin(), neck.stopped_by.end(), "min-neck-section"), neck.stopped_by.end());
  ASSERT_TRUE(neck.metrics);
  for (const auto& plane : neck.metrics->sections)
    if (plane.distance_mm >= neck.metrics->junction_mm && std::isfinite(plane.area_mm2.before))
      EXPECT_GE(plane.area_mm2.after, 0.95 * plane.area_mm2.before) << plane.distance_mm;
  EXPECT_GT(neck.total_volume_mm3, 10.0);  // a shallower cut, not none
  EXPECT_LT(neck.total_volume_mm3, alpha50_plan().total_volume_mm3);
}

TEST(ResectionGoals, ParsingAndValidationNameTheProblem) {
  EXPECT_THROW(parse_target("alpha:20"), InputError);
  EXPECT_THROW(parse_target("alpha:x"), InputError);
  EXPECT_TRUE(parse_target("alpha:50").sphericity());
  EXPECT_EQ(parse_clock_range("11:00-3:30"), (std::pair<double, double>{330.0, 465.0}));
  EXPECT_EQ(parse_clock_range("1:30-2:00"), (std::pair<double, double>{45.0, 60.0}));
  EXPECT_THROW(parse_clock_range("13:00-2:00"), InputError);
  EXPECT_THROW(parse_clock_range("2:00"), InputError);
  ResectionOptions o;
  o.voxel_mm = 0;
  try {
    o.validate();
    ADD_FAILURE() << "voxel 0 accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("ResectionOptions::voxel_mm"), std::string::npos) << e.what();
  }
}

TEST(ResectCli, NotReachedExitsThreeWithTheOutputsWrittenAndMarginFromRegistration) {
  namespace fs = std::filesystem;
  const orthosim::test::TempDir dir;
  const auto& cam = goal_phantom(phantom::HipVariant::kCam);
  mesh::write_mesh(dir / "pelvis.stl", cam.pelvis);
  mesh::write_mesh(dir / "femur.stl", cam.femur);
  anatomy::write_landmarks_csv(dir / "landmarks.csv", cam.landmarks);
  const std::string common = "resect --pelvis " + (dir / "pelvis.stl").string() + " --femur " +
                             (dir / "femur.stl").string() + " --landmarks " + (dir / "landmarks.csv").string();
  auto r = orthosim::test::run_cli(common + " --target ir90:89 --quiet --out " + (dir / "far").string());
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("not reached"), std::string::npos) << r.err;
  const auto doc = nlohmann::json::parse(orthosim::test::slurp(dir / "far" / "resection.json"));
  EXPECT_FALSE(doc["reached"].get<bool>());
  EXPECT_EQ(doc["stopped_by"][0], "max-depth");

  // A registration result: its TRE p95 at the junction is added to the margin.
  {
    std::ofstream js(dir / "simulate.json");
    js << R"json({"schema": "orthosim.register_simulate/2", "targets": {"source": "default: the head-neck junction (40 deg)"},
              "tre_by_target_mm": [{"name": "junction 12:00", "mean": 0.4, "p95": 0.8, "max": 1.0},
                                   {"name": "junction 1:30", "mean": 0.5, "p95": 1.2, "max": 1.5}]})json";
  }
  r = orthosim::test::run_cli(common + " --target flexion:112 --quiet --margin-from " + (dir / "simulate.json").string() +
                              " --out " + (dir / "reg").string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto reg = nlohmann::json::parse(orthosim::test::slurp(dir / "reg" / "resection.json"));
  EXPECT_DOUBLE_EQ(reg["registration_margin"]["margin_mm"].get<double>(), 1.2);
  EXPECT_GT(reg["registration_margin"]["volume_mm3"].get<double>(), 0.0);
  EXPECT_LT(reg["registration_margin"]["volume_mm3"].get<double>(), reg["total_volume_mm3"].get<double>());
  EXPECT_TRUE(fs::exists(dir / "reg" / "femur_resected_depth.ply"));

  // Bad input: one line naming the flag, exit 2.
  r = orthosim::test::run_cli(common + " --target flexion:112 --max-depth 0 --out " + (dir / "bad").string());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--max-depth"), std::string::npos) << r.err;
  r = orthosim::test::run_cli(common + " --target flexion:112 --margin-from " + (dir / "landmarks.csv").string() +
                              " --out " + (dir / "bad2").string());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("landmarks.csv"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace orthosim::resection
