// Level-set wrapper (mesh/level_set.hpp) against analytic volumes and mesh invariants.
#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <cmath>
#include <numbers>

#include "orthosim/core/error.hpp"
#include "orthosim/mesh/checks.hpp"
#include "orthosim/mesh/level_set.hpp"
#include "orthosim/mesh/measures.hpp"

namespace {
using namespace orthosim;
using Eigen::Vector3d;

mesh::LevelSetOptions voxel(double h) {
  mesh::LevelSetOptions o;
  o.voxel_size_mm = h;
  return o;
}

mesh::Box3 box(double r) {
  mesh::Box3 b;
  b.min = Vector3d::Constant(-r);
  b.max = Vector3d::Constant(r);
  return b;
}

mesh::LevelSet ball(const Vector3d& c, double r, double h = 0.25) {
  return mesh::level_set_from_implicit([=](const Vector3d& p) { return (p - c).norm() - r; },
                                       box(30.0), voxel(h), 1.0);
}

double sphere_volume(double r) { return 4.0 / 3.0 * std::numbers::pi * r * r * r; }
/// Volume of the lens shared by two balls of radius r whose centres are d apart.
double lens_volume(double r, double d) {
  return std::numbers::pi * (4.0 * r + d) * (2.0 * r - d) * (2.0 * r - d) / 12.0;
}

TEST(LevelSet, SphereMeshIsAClosedOutwardSurfaceOnTheSphere) {
  const mesh::LevelSet s = ball(Vector3d(1.0, -2.0, 0.5), 10.0);
  EXPECT_NEAR(s.volume_mm3(), sphere_volume(10.0), 0.01 * sphere_volume(10.0));
  const mesh::TriangleMesh m = mesh::level_set_to_mesh(s);
  const mesh::MeshCheck c = mesh::check_mesh(m);
  EXPECT_TRUE(c.watertight());
  EXPECT_TRUE(c.manifold());
  EXPECT_TRUE(c.outward_oriented());
  EXPECT_NEAR(mesh::signed_volume(m), sphere_volume(10.0), 0.01 * sphere_volume(10.0));
  for (const auto& v : m.vertices) EXPECT_NEAR((v - Vector3d(1.0, -2.0, 0.5)).norm(), 10.0, 0.02);
}

TEST(LevelSet, CsgVolumesMatchTheLensFormula) {
  const mesh::LevelSet a = ball(Vector3d(-6, 0, 0), 10.0);
  const mesh::LevelSet b = ball(Vector3d(6, 0, 0), 10.0);
  const double lens = lens_volume(10.0, 12.0);
  EXPECT_NEAR(mesh::level_set_intersection(a, b).volume_mm3(), lens, 0.02 * lens);
  EXPECT_NEAR(mesh::level_set_union(a, b).volume_mm3(), 2 * sphere_volume(10) - lens,
              0.01 * (2 * sphere_volume(10) - lens));
  EXPECT_NEAR(mesh::level_set_difference(a, b).volume_mm3(), sphere_volume(10) - lens,
              0.01 * (sphere_volume(10) - lens));
  const mesh::MeshCheck c = mesh::check_mesh(mesh::level_set_to_mesh(mesh::level_set_difference(a, b)));
  EXPECT_TRUE(c.outward_oriented());
  EXPECT_TRUE(c.manifold());
}

TEST(LevelSet, MeshRoundTripAndOffset) {
  const mesh::TriangleMesh m = mesh::level_set_to_mesh(ball(Vector3d::Zero(), 10.0, 0.5));
  const mesh::LevelSet back = mesh::level_set_from_mesh(m, voxel(0.5));
  EXPECT_NEAR(back.volume_mm3(), sphere_volume(10.0), 0.015 * sphere_volume(10.0));
  EXPECT_NEAR(back.sample(Vector3d(0, 0, 10.0)), 0.0, 0.1);
  EXPECT_NEAR(back.sample(Vector3d(0, 0, 9.5)), -0.5, 0.1);
  const mesh::LevelSet grown = mesh::level_set_offset(back, 2.0);
  EXPECT_NEAR(grown.volume_mm3(), sphere_volume(12.0), 0.02 * sphere_volume(12.0));
  const mesh::LevelSet shrunk = mesh::level_set_offset(back, -2.0);
  EXPECT_NEAR(shrunk.volume_mm3(), sphere_volume(8.0), 0.02 * sphere_volume(8.0));
}

TEST(LevelSet, ComponentsAreSeparatedLargestFirst) {
  const mesh::LevelSet two = mesh::level_set_union(ball(Vector3d(-12, 0, 0), 5.0, 0.5),
                                                   ball(Vector3d(12, 0, 0), 8.0, 0.5));
  const auto parts = mesh::level_set_components(two);
  ASSERT_EQ(parts.size(), 2u);
  EXPECT_NEAR(parts[0].volume_mm3(), sphere_volume(8.0), 0.03 * sphere_volume(8.0));
  EXPECT_NEAR(parts[1].volume_mm3(), sphere_volume(5.0), 0.03 * sphere_volume(5.0));
  EXPECT_GT(parts[0].bounding_box().min.x(), 0.0);
}

TEST(LevelSet, MeshingIsIdenticalForAnyThreadCount) {
  auto make = [] {
    auto f = [](const Vector3d& p) {
      return std::min((p - Vector3d(3, 0, 0)).norm() - 8.0, (p + Vector3d(3, 1, 0)).norm() - 7.0);
    };
    return mesh::level_set_to_mesh(mesh::level_set_from_implicit(f, box(25.0), voxel(0.3), 1.0));
  };
  mesh::TriangleMesh one, two;
  {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, 1);
    one = make();
  }
  {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, 2);
    two = make();
  }
  ASSERT_EQ(one.vertices.size(), two.vertices.size());
  ASSERT_EQ(one.triangles, two.triangles);
  for (std::size_t i = 0; i < one.vertices.size(); ++i) ASSERT_EQ(one.vertices[i], two.vertices[i]);
}

TEST(LevelSet, RefusesAShapeCutByItsBoxAndMixedVoxelSizes) {
  EXPECT_THROW(mesh::level_set_from_implicit([](const Vector3d& p) { return p.norm() - 40.0; },
                                             box(30.0), voxel(1.0), 1.0),
               ComputationError);
  EXPECT_THROW(mesh::level_set_union(ball(Vector3d::Zero(), 5, 0.5), ball(Vector3d::Zero(), 5, 0.25)),
               ComputationError);
  EXPECT_TRUE(mesh::level_set_to_mesh(mesh::LevelSet()).triangles.empty());
  EXPECT_THROW(mesh::level_set_from_mesh(mesh::TriangleMesh(), voxel(0.5)), InputError);
}

}  // namespace
