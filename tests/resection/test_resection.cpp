// Resection planning on analytic fixtures (tests/resection/fixtures.hpp): the swept volume
// against an independent brute-force count, watertight outputs, separation of two lesions, the
// carved femur clearing the pelvis over the whole sweep, the closed loop reaching the target,
// an empty resection when the target is reachable, the seed method, and the CLI end to end.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include <nlohmann/json.hpp>

#include "fixtures.hpp"
#include "orthosim/collision/collision.hpp"
#include "orthosim/mesh/checks.hpp"
#include "orthosim/mesh/io.hpp"
#include "orthosim/mesh/measures.hpp"
#include "orthosim/resection/carve.hpp"
#include "orthosim/resection/resection.hpp"
#include "orthosim/resection/swept_volume.hpp"
#include "orthosim/rom/motion.hpp"
#include "support/cli.hpp"
#include "support/sanitizer.hpp"

namespace orthosim::resection {
namespace {

using namespace testing;

struct Fixture {
  mesh::TriangleMesh femur, pelvis;
  std::shared_ptr<const collision::Body> femur_body, pelvis_body;
  std::vector<Eigen::Isometry3d> poses;
  Fixture(const std::vector<Bump>& bumps, bool two_blocks, double to_deg) {
    femur = make_femur(bumps);
    pelvis = make_pelvis(two_blocks);
    collision::BodyOptions o;
    o.rotation_centre = Eigen::Vector3d::Zero();
    femur_body = collision::make_body(femur, o);
    pelvis_body = collision::make_body(pelvis, o);
    // From neutral (free: the bumps clear the blocks by > 1 mm) to the target, 0.25° steps.
    poses = sweep_poses(identity_frames(), rom::builtin_motion("flexion"), 0.0, to_deg, 0.25);
  }
};

TEST(Fixture, BonesAreValidSolidsAndFreeAtNeutral) {
  Fixture f({cam_bump()}, false, 15);
  EXPECT_TRUE(mesh::check_mesh(f.femur).valid_solid());
  collision::CollisionRequest rq;
  rq.want_distance = true;
  const auto r = collision::collide(*f.pelvis_body, *f.femur_body, f.poses.front(), rq);
  EXPECT_FALSE(r.impinging);
  EXPECT_GT(r.min_signed_distance_mm, 1.0);
  EXPECT_TRUE(collision::collide(*f.pelvis_body, *f.femur_body, f.poses.back(), rq).penetrating);
}

TEST(SweptVolume, MatchesBruteForceCountAtTwiceTheResolution) {
  ORTHOSIM_RELEASE_SUITE_ONLY("4 min; SweptVolume.SeparatesTwoLesionsIntoWatertightRegions sweeps too");
  Fixture f({cam_bump()}, false, 15);
  const double margin = 0.5, voxel = 0.5;
  SweptPelvis u(*f.pelvis_body, {f.poses}, Eigen::Vector3d::Zero(), margin);
  SweptVolumeOptions so;
  so.voxel_mm = voxel;
  so.margin_mm = margin;
  const SweptField field = compute_swept_field(*f.femur_body, u, Eigen::Vector3d::Zero(), so);
  const mesh::TriangleMesh m = mesh_field(field);
  ASSERT_FALSE(m.triangles.empty());
  EXPECT_TRUE(mesh::check_mesh(m).watertight());
  const double level_set_volume = mesh::signed_volume(m);

  // Brute force: every point of a lattice at voxel/2 over a box around the result, every pose,
  // no pruning, no advancement, no meshing.
  const auto regions = label_regions(field);
  ASSERT_EQ(regions.size(), 1u);
  Eigen::AlignedBox3d box = regions[0].bbox;
  box.min().array() -= 1.5;
  box.max().array() += 1.5;
  const double h = voxel / 2;
  std::size_t inside = 0;
  for (double x = box.min().x(); x <= box.max().x(); x += h)
    for (double y = box.min().y(); y <= box.max().y(); y += h)
      for (double z = box.min().z(); z <= box.max().z(); z += h) {
        const Eigen::Vector3d p(x, y, z);
        if (!(f.femur_body->signed_distance(p).distance < 0)) continue;
        for (const auto& pose : f.poses)
          if (f.pelvis_body->signed_distance(pose * p).distance < margin) {
            ++inside;
            break;
          }
      }
  const double brute = static_cast<double>(inside) * h * h * h;
  ASSERT_GT(brute, 10.0);
  EXPECT_NEAR(level_set_volume, brute, 0.05 * brute) << "level set " << level_set_volume << " brute " << brute;
  // The region lies where the bump is (anterior −Y, superior +Z) and goes below the surface.
  EXPECT_LT(regions[0].centroid.y(), 0);
  EXPECT_GT(regions[0].centroid.z(), 15);
  EXPECT_GT(regions[0].max_depth_mm, 1.0);
}

TEST(SweptVolume, SeparatesTwoLesionsIntoWatertightRegions) {
  Fixture f(two_bumps(), true, 22);
  SweptPelvis u(*f.pelvis_body, {f.poses}, Eigen::Vector3d::Zero(), 0.5);
  SweptVolumeOptions so;
  so.voxel_mm = 0.5;
  const SweptField field = compute_swept_field(*f.femur_body, u, Eigen::Vector3d::Zero(), so);
  const auto regions = label_regions(field);
  for (const auto& r : regions)
    std::cerr << "region " << r.voxels.size() << " voxels at " << r.centroid.transpose() << "\n";
  ASSERT_EQ(regions.size(), 2u);
  double sum = 0;
  std::vector<double> xs;
  for (const auto& r : regions) {
    const auto m = mesh_field(field, &r);
    const auto check = mesh::check_mesh(m);
    EXPECT_TRUE(check.watertight());
    EXPECT_TRUE(check.manifold());
    EXPECT_GT(check.signed_volume_mm3, 1.0);
    sum += check.signed_volume_mm3;
    xs.push_back(r.centroid.x());
  }
  EXPECT_LT(std::min(xs[0], xs[1]), -4.0);
  EXPECT_GT(std::max(xs[0], xs[1]), 4.0);
  // The regions are mirror images (x → −x): equal volumes.
  EXPECT_NEAR(mesh::signed_volume(mesh_field(field, &regions[0])), mesh::signed_volume(mesh_field(field, &regions[1])),
              0.03 * sum);
  EXPECT_NEAR(sum, mesh::signed_volume(mesh_field(field)), 1e-6 * sum + 1e-3);
}

TEST(Carve, ResectedFemurClearsThePelvisOverTheWholeSweep) {
  Fixture f({cam_bump()}, false, 15);
  SweptPelvis u(*f.pelvis_body, {f.poses}, Eigen::Vector3d::Zero(), 0.5);
  SweptVolumeOptions so;
  so.voxel_mm = 0.5;
  const SweptField field = compute_swept_field(*f.femur_body, u, Eigen::Vector3d::Zero(), so);
  auto near = [&](const Eigen::Vector3d& p) {
    const Eigen::Vector3i q = (p / field.voxel_mm).array().round().cast<int>();
    return field.s_at(q.x(), q.y(), q.z()) < field.band_mm;
  };
  CarveReport rep;
  const auto carved = carve(f.femur, [&](const Eigen::Vector3d& p, Eigen::Vector3d* g) { return u.exact(p, g); },
                            near, {}, &rep);
  const auto check = mesh::check_mesh(carved);
  EXPECT_TRUE(check.watertight());
  EXPECT_TRUE(check.manifold());
  EXPECT_TRUE(check.outward_oriented());
  EXPECT_GT(rep.moved_vertices, 10u);
  EXPECT_LT(rep.max_residual_mm, 1e-2);
  // The removed volume is the level-set volume (the carve approximates the cut by facets).
  const double removed = mesh::signed_volume(f.femur) - mesh::signed_volume(carved);
  const double planned = mesh::signed_volume(mesh_field(field));
  EXPECT_NEAR(removed, planned, 0.1 * planned);
  // Nothing of the carved femur comes within the touching threshold of the pelvis at any pose.
  collision::BodyOptions o;
  o.rotation_centre = Eigen::Vector3d::Zero();
  const auto body = collision::make_body(carved, o);
  collision::CollisionRequest rq;
  rq.want_distance = true;
  double closest = 1e9;
  for (const auto& pose : f.poses) closest = std::min(closest, collision::collide(*f.pelvis_body, *body, pose, rq).min_signed_distance_mm);
  EXPECT_GT(closest, 0.2);
}

ResectionPlan plan_for(const Fixture& f, const std::vector<Target>& targets, Method method, bool six = false) {
  HipModel hip;
  hip.pelvis = &f.pelvis;
  hip.femur = &f.femur;
  hip.frames = identity_frames();
  ResectionOptions o;
  o.method = method;
  o.voxel_mm = 0.5;
  o.closed_loop_all_six = six;
  auto plan = plan_resection(hip, targets, o);
  std::cerr << "timing ms: rom before " << plan.time_rom_before_ms << ", resection " << plan.time_resection_ms
            << ", carve " << plan.time_carve_ms << ", rom after " << plan.time_rom_after_ms << "; volume "
            << plan.total_volume_mm3 << " mm3; femur " << f.femur.triangle_count() << " -> "
            << plan.femur_resected.triangle_count() << " facets, " << plan.carve.refined_splits << " splits, " << plan.carve.moved_vertices << " moved, residual "
            << plan.carve.max_residual_mm << "\n";
  if (plan.seed)
    std::cerr << "seed: points " << plan.seed->collision_points << ", cloud " << plan.seed->cloud_points
              << ", bpa " << plan.seed->bpa_triangles << " facets, " << plan.seed->bpa_boundary_edges
              << " boundary edges, bpa volume " << mesh::signed_volume(plan.seed->bpa_surface) << "\n";
  for (const auto& row : plan.closed_loop)
    std::cerr << "  " << row.motion << " " << row.before_deg << " -> " << row.after_deg << "\n";
  return plan;
}

TEST(Plan, ClosedLoopReachesTheTargetWithTheVolumeMethod) {
  Fixture f({cam_bump()}, false, 15);
  const auto plan = plan_for(f, {{"flexion", 15.0}}, Method::volume, true);
  ASSERT_EQ(plan.sweeps.size(), 1u);
  EXPECT_TRUE(plan.sweeps[0].needs_resection);
  EXPECT_GT(plan.sweeps[0].pathologic_deg, 3.0);
  EXPECT_LT(plan.sweeps[0].pathologic_deg, 9.0);
  ASSERT_EQ(plan.regions.size(), 1u);
  EXPECT_GT(plan.total_volume_mm3, 10.0);
  EXPECT_LT(plan.regions[0].centroid_mm.y(), 0);  // the bump's side
  EXPECT_TRUE(mesh::check_mesh(plan.femur_resected).watertight());
  EXPECT_TRUE(mesh::check_mesh(plan.resection).watertight());
  ASSERT_EQ(plan.closed_loop.size(), 6u);  // the target first, then the other five movements, each once
  EXPECT_EQ(plan.closed_loop[0].motion, "flexion");
  EXPECT_GE(plan.closed_loop[0].after_deg, 15.0 - 0.5);
  EXPECT_LT(plan.closed_loop[0].before_deg, 9.0);
  EXPECT_TRUE(plan.closed_loop[0].reached());
  // Removing bone never reduces a range of motion.
  for (const auto& row : plan.closed_loop) EXPECT_GE(row.after_deg, row.before_deg - 0.05) << row.motion;
  EXPECT_LT(plan.femur_volume_after_mm3, plan.femur_volume_before_mm3);
}

TEST(Plan, ReachableTargetNeedsNoResection) {
  Fixture f({}, false, 15);  // no bump: the head never meets the block
  const auto plan = plan_for(f, {{"flexion", 15.0}}, Method::volume);
  EXPECT_EQ(plan.total_volume_mm3, 0.0);
  EXPECT_TRUE(plan.regions.empty());
  EXPECT_TRUE(plan.resection.triangles.empty());
  ASSERT_FALSE(plan.messages.empty());
  EXPECT_NE(plan.messages[0].find("no resection needed"), std::string::npos);
  EXPECT_EQ(plan.closed_loop[0].before_deg, plan.closed_loop[0].after_deg);
}

TEST(Plan, TargetBelowTheCurrentRomOfTheCamFemurIsEmpty) {
  Fixture f({cam_bump()}, false, 15);
  const auto plan = plan_for(f, {{"flexion", 2.0}}, Method::volume);
  EXPECT_EQ(plan.total_volume_mm3, 0.0);
  EXPECT_FALSE(plan.sweeps[0].needs_resection);
}

TEST(Plan, SeedMethodGivesAClosedSurfaceAndAClosedLoop) {
  Fixture f({cam_bump()}, false, 15);
  const auto plan = plan_for(f, {{"flexion", 15.0}}, Method::seed);
  ASSERT_TRUE(plan.seed.has_value());
  EXPECT_GT(plan.seed->collision_points, 20u);
  EXPECT_GT(plan.seed->projected_points, 0u);
  EXPECT_GT(plan.seed->lid_points, 0u);
  EXPECT_TRUE(plan.seed->closed) << plan.seed->closure;
  EXPECT_GT(plan.seed->bpa_triangles, 20u);
  ASSERT_FALSE(plan.resection.triangles.empty());
  EXPECT_TRUE(mesh::check_mesh(plan.resection).watertight());
  EXPECT_GT(plan.total_volume_mm3, 1.0);
  ASSERT_EQ(plan.closed_loop.size(), 1u);
  EXPECT_GE(plan.closed_loop[0].after_deg, plan.closed_loop[0].before_deg);
  EXPECT_TRUE(mesh::check_mesh(plan.femur_resected).watertight());
}

TEST(Targets, ParseAndRejectBadInput) {
  const Target t = parse_target("ir90:14");
  EXPECT_EQ(t.motion, "ir90");
  EXPECT_DOUBLE_EQ(t.angle_deg, 14.0);
  EXPECT_THROW(parse_target("ir90"), InputError);
  EXPECT_THROW(parse_target("twist:14"), InputError);
  EXPECT_THROW(parse_target("ir90:abc"), InputError);
  EXPECT_THROW(parse_target("ir90:nan"), InputError);
  EXPECT_THROW(parse_method("laser"), InputError);
}

void write_landmarks(const std::filesystem::path& p) {
  // Pelvic and femoral frames equal to the coordinate axes (left hip, HC = FHC = origin).
  std::ofstream out(p);
  out << "ASIS_L,60,-40,50\nASIS_R,-140,-40,50\nPT_L,-20,-40,-50\nPT_R,-60,-40,-50\nHC,0,0,0\nFHC,0,0,0\n"
         "FE_MED,-40,0,-400\nFE_LAT,40,0,-400\n";
}

TEST(Cli, ResectWritesTheOutputsAndExitsZeroForAnEmptyResection) {
  orthosim::test::TempDir dir;
  Fixture f({cam_bump()}, false, 15);
  mesh::write_mesh(dir / "femur.stl", f.femur);
  mesh::write_mesh(dir / "pelvis.stl", f.pelvis);
  write_landmarks(dir / "lm.csv");
  const std::string common = "resect --pelvis " + (dir / "pelvis.stl").string() + " --femur " +
                             (dir / "femur.stl").string() + " --landmarks " + (dir / "lm.csv").string() +
                             " --voxel 0.5 --quiet";
  auto r = orthosim::test::run_cli(common + " --target flexion:15 --out " + (dir / "out").string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto doc = nlohmann::json::parse(orthosim::test::slurp(dir / "out" / "resection.json"));
  EXPECT_EQ(doc["schema"], "orthosim.resection/1");
  EXPECT_EQ(doc["method"], "volume");
  EXPECT_GT(doc["total_volume_mm3"].get<double>(), 10.0);
  ASSERT_EQ(doc["regions"].size(), 1u);
  for (const char* k : {"volume_mm3", "max_depth_mm", "clock"}) EXPECT_TRUE(doc["regions"][0].contains(k)) << k;
  ASSERT_EQ(doc["closed_loop"].size(), 6u);  // each movement once, the target first
  EXPECT_EQ(doc["closed_loop"][0]["motion"], "flexion");
  EXPECT_GE(doc["closed_loop"][0]["after_deg"].get<double>(), 14.5);
  for (const char* k : {"neck_area_mm2", "alpha_deg", "inputs", "parameters"}) EXPECT_TRUE(doc.contains(k)) << k;
  const auto resected = mesh::read_mesh(dir / "out" / "femur_resected.stl");
  EXPECT_GT(resected.triangle_count(), f.femur.triangle_count());
  EXPECT_TRUE(std::filesystem::exists(dir / "out" / "resection.stl"));
  EXPECT_TRUE(std::filesystem::exists(dir / "out" / "region_1.stl"));

  r = orthosim::test::run_cli(common + " --target flexion:2 --out " + (dir / "empty").string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto empty = nlohmann::json::parse(orthosim::test::slurp(dir / "empty" / "resection.json"));
  EXPECT_EQ(empty["total_volume_mm3"].get<double>(), 0.0);
  EXPECT_EQ(empty["regions"].size(), 0u);

  r = orthosim::test::run_cli(common + " --target flexion:abc --out " + (dir / "bad").string());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--target"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir / "bad" / "resection.json"));
}

}  // namespace
}  // namespace orthosim::resection
