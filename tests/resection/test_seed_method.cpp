// The seed method (§5.2 end, §5.3, Figs. 5-14 to 5-17; issue 22 item 3): ball pivoting and its
// checked closure on analytic surfaces, then the whole method through the planner on the
// analytic fixture, on the cam hip phantom (issue 22's acceptance: the healthy phantom's ir90
// reached within 0.5°, a closed surface, the reported volume within 2 % of the femur's volume
// change, fewer than twice the input's facets) and on a real CT hip.
#include <gtest/gtest.h>

#include <cmath>
#include <map>

#include "phantom_cases.hpp"
#include "fixtures.hpp"
#include "orthosim/anatomy/frames.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/mesh/checks.hpp"
#include "orthosim/mesh/measures.hpp"
#include "orthosim/mesh/primitives.hpp"
#include "orthosim/mesh/remesh.hpp"
#include "orthosim/phantom/hip_phantom.hpp"
#include "orthosim/resection/ball_pivoting.hpp"
#include "orthosim/resection/resection.hpp"
#include "orthosim/resection/seed_method.hpp"
#include "orthosim/rom/articular.hpp"
#include "orthosim/rom/hip_setup.hpp"
#include "orthosim/rom/motion.hpp"
#include "support/real_data.hpp"
#include "support/sanitizer.hpp"

namespace orthosim::resection {
namespace {

// --- Ball pivoting and closure ------------------------------------------------------------------

/// Points on a sphere (a Fibonacci lattice: near-uniform spacing) with their outward normals.
void sphere_cloud(double radius, std::size_t n, std::vector<Eigen::Vector3d>& points, std::vector<Eigen::Vector3d>& normals) {
  const double golden = M_PI * (3.0 - std::sqrt(5.0));
  for (std::size_t i = 0; i < n; ++i) {
    const double z = 1.0 - 2.0 * (static_cast<double>(i) + 0.5) / static_cast<double>(n);
    const double r = std::sqrt(1.0 - z * z);
    const Eigen::Vector3d u(r * std::cos(golden * static_cast<double>(i)), r * std::sin(golden * static_cast<double>(i)), z);
    points.push_back(radius * u + Eigen::Vector3d(3, -2, 7));
    normals.push_back(u);
  }
}

TEST(BallPivoting, ClosesASampledSphereWithItsVolume) {
  std::vector<Eigen::Vector3d> p, n;
  sphere_cloud(5.0, 4000, p, n);  // spacing ≈ 0.28 mm
  BallPivotingOptions o;
  o.radii_mm = {0.4, 0.6, 0.9};
  o.smoothing_iterations = 0;
  const auto r = ball_pivoting_surface(p, n, o);
  const auto check = mesh::check_mesh(r.mesh);
  EXPECT_TRUE(check.watertight());
  EXPECT_TRUE(check.manifold());
  EXPECT_TRUE(check.outward_oriented());
  const double exact = 4.0 / 3.0 * M_PI * 125.0;
  // An interpolating surface of chords lies inside the sphere by ≈ s²/(8R): under 1 %.
  EXPECT_LT(check.signed_volume_mm3, exact);
  EXPECT_GT(check.signed_volume_mm3, 0.99 * exact);
  EXPECT_EQ(r.points, p.size());
}

TEST(BallPivoting, InwardNormalsGiveTheSameClosedSurfaceOutward) {
  std::vector<Eigen::Vector3d> p, n;
  sphere_cloud(5.0, 3000, p, n);
  for (auto& v : n) v = -v;
  BallPivotingOptions o;
  o.radii_mm = {0.45, 0.7, 1.0};
  const auto r = ball_pivoting_surface(p, n, o);
  EXPECT_TRUE(mesh::check_mesh(r.mesh).outward_oriented());
}

TEST(BallPivoting, RefusesWhatCannotBeClosed) {
  std::vector<Eigen::Vector3d> p, n;
  sphere_cloud(5.0, 3000, p, n);
  BallPivotingOptions o;
  EXPECT_THROW(ball_pivoting_surface(p, n, o), InputError);  // no radius
  o.radii_mm = {0.45};
  n.pop_back();
  EXPECT_THROW(ball_pivoting_surface(p, n, o), InputError);  // a normal missing
  // A hemisphere: its open rim is a hole of 2π·5 mm, longer than allowed.
  std::vector<Eigen::Vector3d> hp, hn;
  for (std::size_t i = 0; i < p.size(); ++i)
    if (p[i].z() > 7.0) {
      hp.push_back(p[i]);
      hn.push_back((p[i] - Eigen::Vector3d(3, -2, 7)).normalized());
    }
  o.max_hole_perimeter_mm = 20.0;
  EXPECT_THROW(ball_pivoting_surface(hp, hn, o), ComputationError);
  o.max_hole_perimeter_mm = 40.0;  // allowed: the rim is closed by a fan
  const auto r = ball_pivoting_surface(hp, hn, o);
  EXPECT_EQ(r.holes_filled, 1u);
  EXPECT_NEAR(r.largest_hole_perimeter_mm, 2 * M_PI * 5.0, 1.0);
  EXPECT_TRUE(mesh::check_mesh(r.mesh).outward_oriented());
}

TEST(BallPivoting, FillsBoundaryLoopsWithOrientedFans) {
  auto box = mesh::make_box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(2, 3, 4));
  mesh::remesh_max_edge(box, 1.0);
  const double volume = mesh::signed_volume(box);
  // Remove the facets of the top face and one facet of the bottom: two holes.
  mesh::TriangleMesh open;
  open.vertices = box.vertices;
  bool bottom_removed = false;
  for (std::size_t t = 0; t < box.triangles.size(); ++t) {
    const Eigen::Vector3d c = (box.corner(t, 0) + box.corner(t, 1) + box.corner(t, 2)) / 3.0;
    if (std::abs(c.z() - 4.0) < 1e-9) continue;
    if (!bottom_removed && std::abs(c.z()) < 1e-9) {
      bottom_removed = true;
      continue;
    }
    open.triangles.push_back(box.triangles[t]);
  }
  ASSERT_GT(mesh::check_mesh(open).boundary_edges, 3u);
  std::vector<double> perimeters;
  EXPECT_EQ(fill_boundary_loops(open, &perimeters), 2u);
  const auto check = mesh::check_mesh(open);
  EXPECT_TRUE(check.watertight());
  EXPECT_TRUE(check.outward_oriented());
  // The top loop is the 2 × 3 rectangle; its fan is planar, so the volume is the box's.
  ASSERT_EQ(perimeters.size(), 2u);
  EXPECT_NEAR(std::max(perimeters[0], perimeters[1]), 10.0, 1e-9);
  EXPECT_NEAR(check.signed_volume_mm3, volume, 1e-9);
}

// --- The method through the planner --------------------------------------------------------------

/// Acceptance numbers of issue 22 for a seed plan; `what` names the case in messages.
void expect_seed_acceptance(const ResectionPlan& plan, std::size_t input_facets, double target, const char* what) {
  ASSERT_TRUE(plan.seed.has_value()) << what;
  const auto& s = *plan.seed;
  std::cerr << what << ": contacts " << s.collision_points / 2 << ", samples lid " << s.lid_points << " + bottom "
            << s.projected_points << " (spacing " << s.sample_spacing_mm << " mm), bpa " << s.bpa_triangles
            << " facets, " << s.bpa_boundary_edges << " boundary edges -> " << s.closure << "; reconstruction error "
            << s.reconstruction_error_mm << " mm, dilation " << s.dilation_mm << " mm; surface " << s.surface_volume_mm3
            << " mm3; removed " << plan.total_volume_mm3 << " mm3 vs femur change "
            << plan.femur_volume_before_mm3 - plan.femur_volume_after_mm3 << " mm3; facets " << input_facets << " -> "
            << plan.femur_resected.triangle_count() << "; " << plan.closed_loop.at(0).motion << " "
            << plan.closed_loop.at(0).before_deg << " -> " << plan.closed_loop.at(0).after_deg << " (target " << target
            << "); ms: resection " << plan.time_resection_ms << ", carve " << plan.time_carve_ms << "\n";
  EXPECT_TRUE(s.closed) << what;
  EXPECT_TRUE(mesh::check_mesh(s.bpa_surface).valid_solid()) << what;
  EXPECT_GE(s.dilation_mm, plan.options.rom.search.threshold_mm) << what;
  ASSERT_FALSE(plan.regions.empty()) << what;
  EXPECT_TRUE(mesh::check_mesh(plan.resection).watertight()) << what;
  EXPECT_TRUE(mesh::check_mesh(plan.femur_resected).valid_solid()) << what;
  // The closed loop reaches the target (after ≥ target − 0.5°).
  EXPECT_GE(plan.closed_loop.at(0).after_deg, target - 0.5) << what;
  EXPECT_TRUE(plan.closed_loop.at(0).reached()) << what;
  for (const auto& row : plan.closed_loop) EXPECT_GE(row.after_deg, row.before_deg - 0.05) << what << " " << row.motion;
  // The reported volume is the removed volume.
  const double removed = plan.femur_volume_before_mm3 - plan.femur_volume_after_mm3;
  EXPECT_GT(removed, 0.0) << what;
  EXPECT_NEAR(plan.total_volume_mm3, removed, 0.02 * removed) << what;
  EXPECT_LT(plan.femur_resected.triangle_count(), 2 * input_facets) << what;
}

TEST(SeedMethod, AnalyticCamReachesItsFlexionTarget) {
  using namespace testing;
  const auto femur = make_femur({cam_bump()});
  const auto pelvis = make_pelvis();
  HipModel hip;
  hip.pelvis = &pelvis;
  hip.femur = &femur;
  hip.frames = identity_frames();
  ResectionOptions o;
  o.method = Method::seed;
  o.closed_loop_all_six = false;
  const auto plan = plan_resection(hip, {{"flexion", 15.0}}, o);
  expect_seed_acceptance(plan, femur.triangle_count(), 15.0, "analytic cam, flexion 15");
  // The bone removed is the bump's: on its side (−Y), near the block's face.
  EXPECT_LT(plan.regions.front().centroid_mm.y(), 0.0);
}

const phantom::HipPhantom& seed_phantom(phantom::HipVariant v) { return testing::resection_phantom(v); }

TEST(SeedMethod, CamPhantomReachesTheHealthyIr90) {
  ORTHOSIM_RELEASE_SUITE_ONLY("minutes under AddressSanitizer; SeedMethod.AnalyticCamReachesItsFlexionTarget runs the same code");
  // The target: the healthy phantom's ir90 (issue 22).
  const double target = testing::healthy_phantom_ir90_deg();
  const auto& cam = seed_phantom(phantom::HipVariant::kCam);
  const HipModel hip = testing::resection_phantom_hip(cam, "cam phantom");
  ResectionOptions o;
  o.method = Method::seed;
  o.closed_loop_all_six = true;
  const auto plan = plan_resection(hip, {{"ir90", target}}, o);
  ASSERT_TRUE(plan.sweeps.at(0).needs_resection);
  EXPECT_LT(plan.closed_loop.at(0).before_deg, target - 5.0);  // the cam blocks ir90 well before
  expect_seed_acceptance(plan, cam.femur.triangle_count(), target, "cam phantom, healthy ir90");
}

TEST(SeedMethod, RealHipReachesAnIr90BeyondItsRom) {
  ORTHOSIM_RELEASE_SUITE_ONLY("a real CT hip; SeedMethod.AnalyticCamReachesItsFlexionTarget runs the same code");
  ORTHOSIM_REAL_CASE_OR_SKIP(dir, "libhip_m1_l");
  const rom::LoadedHip loaded =
      rom::load_hip({dir / "pelvis.stl", dir / "femur.stl", dir / "landmarks.mrk.json", LengthUnit::millimetre});
  HipModel hip;
  hip.pelvis = &loaded.pelvis;
  hip.femur = &loaded.femur;
  hip.frames = anatomy::build_hip_frames(loaded.landmarks, {}, &loaded.pelvis, &loaded.femur);
  hip.source = "libhip_m1_l";
  const auto articular = rom::find_articular_surfaces(loaded.pelvis, loaded.femur, hip.frames, "pelvis");
  hip.articular = articular.surfaces;
  // The target: 5° beyond the current ir90.
  ResectionOptions probe;
  probe.closed_loop_all_six = false;
  const auto none = plan_resection(hip, {{"ir90", 0.0}}, probe);
  const double target = none.closed_loop.at(0).before_deg + 5.0;
  ResectionOptions o;
  o.method = Method::seed;
  o.closed_loop_all_six = false;
  const auto plan = plan_resection(hip, {{"ir90", target}}, o);
  ASSERT_TRUE(plan.sweeps.at(0).needs_resection);
  expect_seed_acceptance(plan, loaded.femur.triangle_count(), target, "libhip_m1_l, ir90 + 5");
}

}  // namespace
}  // namespace orthosim::resection
