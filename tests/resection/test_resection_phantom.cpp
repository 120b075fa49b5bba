// Acceptance of issue 6 on the hip phantoms (issue 3): the cam femur resected to the healthy
// femur's ir90 reaches it in the closed loop, the bone removed lies on the cam side of the
// head–neck junction, a reachable target removes nothing, and the dissertation's seed method
// gives a closed surface and a closed-loop figure without hollowing the femur.
#include <gtest/gtest.h>

#include <cmath>
#include <map>

#include "orthosim/anatomy/frames.hpp"
#include "orthosim/mesh/checks.hpp"
#include "orthosim/mesh/measures.hpp"
#include "orthosim/phantom/hip_phantom.hpp"
#include "orthosim/resection/resection.hpp"
#include "orthosim/rom/hip_setup.hpp"
#include "orthosim/rom/motion.hpp"
#include "phantom_cases.hpp"
#include "support/sanitizer.hpp"

namespace orthosim::resection {
namespace {

const phantom::HipPhantom& phantom_of(phantom::HipVariant v) { return testing::resection_phantom(v); }
double healthy_ir90_deg() { return testing::healthy_phantom_ir90_deg(); }
HipModel hip_of(const phantom::HipPhantom& ph) { return testing::resection_phantom_hip(ph); }

/// Clock distance in hours on the 12-hour dial.
double clock_gap_h(double a, double b) {
  const double d = std::fmod(std::abs(a - b), 12.0);
  return std::min(d, 12.0 - d);
}

TEST(PhantomResection, CamFemurResectedToTheHealthyIr90ReachesItOnTheCamSide) {
  ORTHOSIM_RELEASE_SUITE_ONLY("7 min; Plan.ClosedLoopReachesTheTargetWithTheVolumeMethod and the demo "
                              "run the volume method's closed loop");
  const auto& cam = phantom_of(phantom::HipVariant::kCam);
  const double target = healthy_ir90_deg();
  ResectionOptions o;
  o.closed_loop_all_six = true;
  const auto plan = plan_resection(hip_of(cam), {{"ir90", target}}, o);
  std::cerr << "healthy ir90 " << target << "°, cam " << plan.closed_loop[0].before_deg << "° -> "
            << plan.closed_loop[0].after_deg << "°, " << plan.total_volume_mm3 << " mm3 in " << plan.regions.size()
            << " region(s); " << plan.time_resection_ms + plan.time_carve_ms << " ms\n";

  ASSERT_EQ(plan.sweeps.size(), 1u);
  EXPECT_TRUE(plan.sweeps[0].needs_resection);
  EXPECT_LT(plan.sweeps[0].pathologic_deg, target - 5.0);  // the cam blocks ir90 well before
  ASSERT_FALSE(plan.regions.empty());
  EXPECT_GT(plan.total_volume_mm3, 20.0);
  // The closed loop: the target is restored (≥ θt − 0.5°) and no motion loses range.
  ASSERT_EQ(plan.closed_loop.size(), 6u);  // each movement once, the target first
  EXPECT_EQ(plan.closed_loop[0].motion, "ir90");
  EXPECT_GE(plan.closed_loop[0].after_deg, target - 0.5);
  for (const auto& row : plan.closed_loop) EXPECT_GE(row.after_deg, row.before_deg - 0.05) << row.motion;

  // Where: on the lesion's arc of the neck clock, at the head–neck junction (in front of the
  // head's equator towards the neck, near the head's surface), not on the head or the shaft.
  const auto& largest = plan.regions.front();
  EXPECT_LE(clock_gap_h(largest.clock_hours, cam.parameters.cam_clock_h), 2.0) << largest.clock;
  const Eigen::Vector3d from_centre = largest.centroid_mm - cam.truth.head_centre_mm;
  const double theta = std::acos(from_centre.normalized().dot(cam.truth.neck_axis)) * 180.0 / M_PI;
  EXPECT_LT(theta, 80.0);
  EXPECT_GT(theta, 20.0);
  EXPECT_NEAR(from_centre.norm(), cam.truth.head_radius_mm, 6.0);
  EXPECT_LE(largest.max_depth_mm, cam.truth.cam_height_mm + o.margin_mm + 0.5);

  // Outputs: watertight, and the femur lost about the planned volume.
  EXPECT_TRUE(mesh::check_mesh(plan.resection).watertight());
  EXPECT_TRUE(mesh::check_mesh(plan.femur_resected).valid_solid());
  // The reported volume is the removed one; the regions' level sets agree within 2 %.
  const double removed = plan.femur_volume_before_mm3 - plan.femur_volume_after_mm3;
  EXPECT_DOUBLE_EQ(removed, plan.total_volume_mm3);
  EXPECT_NEAR(plan.level_set_volume_mm3, removed, 0.02 * removed);
  EXPECT_TRUE(plan.reached);
  // The figures respond: the section through the region thins, the depth map's deepest point
  // is the region's, and the alpha angle (where the bump starts, θ ≈ 69°) cannot move when
  // only the distal part of the bump is removed — it says so.
  ASSERT_TRUE(plan.metrics);
  const auto& m = *plan.metrics;
  ASSERT_FALSE(m.at_regions.empty());
  EXPECT_LT(m.at_regions[0].area_mm2.after, m.at_regions[0].area_mm2.before - 5.0);
  EXPECT_NEAR(m.max_depth_mm, largest.max_depth_mm, 0.3);
  ASSERT_TRUE(plan.alpha_before_deg && plan.alpha_after_deg);
  EXPECT_NEAR(*plan.alpha_after_deg, *plan.alpha_before_deg, 1.0);
  EXPECT_GT(plan.neck_area_after_mm2, 0.9 * plan.neck_area_before_mm2);
}

TEST(PhantomResection, HealthyFemurWithAReachableTargetRemovesNothing) {
  const auto& healthy = phantom_of(phantom::HipVariant::kHealthy);
  const double target = healthy_ir90_deg() - 2.0;
  const auto plan = plan_resection(hip_of(healthy), {{"ir90", target}}, {});
  EXPECT_FALSE(plan.sweeps.at(0).needs_resection);
  EXPECT_EQ(plan.total_volume_mm3, 0.0);
  EXPECT_TRUE(plan.regions.empty());
  EXPECT_EQ(plan.femur_resected.triangle_count(), healthy.femur.triangle_count());
  ASSERT_FALSE(plan.messages.empty());
  EXPECT_NE(plan.messages[0].find("no resection needed"), std::string::npos);
}

TEST(PhantomResection, SeedMethodGivesAClosedSurfaceAndAClosedLoopWithoutHollowingTheFemur) {
  ORTHOSIM_RELEASE_SUITE_ONLY("8 min; Plan.SeedMethodGivesAClosedSurfaceAndAClosedLoop runs the seed method");
  const auto& cam = phantom_of(phantom::HipVariant::kCam);
  const double target = healthy_ir90_deg();
  ResectionOptions o;
  o.method = Method::seed;
  const auto plan = plan_resection(hip_of(cam), {{"ir90", target}}, o);
  std::cerr << "seed method: " << plan.total_volume_mm3 << " mm3, ir90 " << plan.closed_loop[0].before_deg
            << "° -> " << plan.closed_loop[0].after_deg << "° (target " << target << "°)\n";
  ASSERT_TRUE(plan.seed.has_value());
  EXPECT_GT(plan.seed->collision_points, 100u);
  EXPECT_GT(plan.seed->bpa_triangles, 100u);
  ASSERT_FALSE(plan.resection.triangles.empty());
  EXPECT_TRUE(mesh::check_mesh(plan.resection).watertight());
  ASSERT_EQ(plan.closed_loop.size(), 6u);  // the target, then the other five movements
  for (const auto& row : plan.closed_loop) EXPECT_GE(row.after_deg, row.before_deg - 0.05) << row.motion;
  // The resected femur is re-sampled as a whole: it must stay a solid bone, not a shell (its
  // volume drops by the resection, up to the re-sampling error), and keep its neck.
  EXPECT_TRUE(mesh::check_mesh(plan.femur_resected).valid_solid());
  const double expected = plan.femur_volume_before_mm3 - plan.total_volume_mm3;
  EXPECT_NEAR(plan.femur_volume_after_mm3, expected, 0.003 * plan.femur_volume_before_mm3);
  EXPECT_GT(plan.neck_area_after_mm2, 0.9 * plan.neck_area_before_mm2);
}

}  // namespace
}  // namespace orthosim::resection
