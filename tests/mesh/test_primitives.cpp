// The generators' shapes against their analytic volume and area, and their topology: closed,
// every edge used twice in opposite directions (outward, counter-clockwise faces).
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "orthosim/core/error.hpp"
#include "orthosim/mesh/edges.hpp"
#include "orthosim/mesh/measures.hpp"
#include "orthosim/mesh/primitives.hpp"

namespace orthosim::mesh {
namespace {

constexpr double kPi = std::numbers::pi;

/// Every edge shared by exactly two faces that traverse it in opposite directions.
void expect_closed_and_consistent(const TriangleMesh& mesh) {
  const EdgeTable table = build_edge_table(mesh);
  ASSERT_FALSE(table.edges.empty());
  for (std::size_t e = 0; e < table.edges.size(); ++e) {
    ASSERT_EQ(table.uses[e], 2) << "edge " << table.edges[e][0] << "-" << table.edges[e][1];
    ASSERT_EQ(table.forward_uses[e], 1) << "edge " << table.edges[e][0] << "-" << table.edges[e][1];
  }
  for (std::size_t t = 0; t < mesh.triangle_count(); ++t) {
    ASSERT_GT(mesh.scaled_normal(t).norm(), 0.0) << "degenerate triangle " << t;
  }
  // Euler characteristic of a closed surface: V − E + F = 2 per sphere-like component.
}

TEST(Primitives, IcosphereIsClosedOutwardAndApproachesTheSphere) {
  const Eigen::Vector3d c(10, -5, 3);
  for (int s = 0; s <= 4; ++s) {
    const TriangleMesh m = make_icosphere(c, 20.0, s);
    EXPECT_EQ(m.triangle_count(), 20u * (1u << (2 * s)));
    expect_closed_and_consistent(m);
    EXPECT_EQ(static_cast<long>(m.vertex_count()) - static_cast<long>(build_edge_table(m).edges.size()) +
                  static_cast<long>(m.triangle_count()),
              2);
    for (const auto& v : m.vertices) EXPECT_NEAR((v - c).norm(), 20.0, 1e-12);
    EXPECT_GT(signed_volume(m), 0.0);
    EXPECT_LT(signed_volume(m), 4.0 / 3.0 * kPi * 8000.0);  // inscribed polyhedron
  }
  const TriangleMesh fine = make_icosphere(c, 20.0, 5);
  EXPECT_NEAR(signed_volume(fine) / (4.0 / 3.0 * kPi * 8000.0), 1.0, 2e-3);
  EXPECT_NEAR(surface_area(fine) / (4.0 * kPi * 400.0), 1.0, 2e-3);
  EXPECT_EQ(make_icosphere(c, 1.0, 6).triangle_count(), 81920u);
}

TEST(Primitives, UvSphereIsClosedOutward) {
  const TriangleMesh m = make_uv_sphere(Eigen::Vector3d::Zero(), 5.0, 64, 32);
  EXPECT_EQ(m.triangle_count(), 2u * 64u * 31u);
  expect_closed_and_consistent(m);
  EXPECT_NEAR(signed_volume(m) / (4.0 / 3.0 * kPi * 125.0), 1.0, 5e-3);
  EXPECT_NO_THROW(make_uv_sphere(Eigen::Vector3d::Zero(), 1.0, 3, 2));
  expect_closed_and_consistent(make_uv_sphere(Eigen::Vector3d::Zero(), 1.0, 3, 2));
}

TEST(Primitives, BoxHasExactVolumeAreaAndBounds) {
  const TriangleMesh m = make_box(Eigen::Vector3d(-1, 2, 3), Eigen::Vector3d(2, 4, 7));
  expect_closed_and_consistent(m);
  EXPECT_DOUBLE_EQ(signed_volume(m), 3.0 * 2.0 * 4.0);
  EXPECT_DOUBLE_EQ(surface_area(m), 2.0 * (3 * 2 + 3 * 4 + 2 * 4));
  const auto box = bounding_box(m);
  EXPECT_EQ(box.min(), Eigen::Vector3d(-1, 2, 3));
  EXPECT_EQ(box.max(), Eigen::Vector3d(2, 4, 7));
  // Every face normal points away from the centre.
  for (std::size_t t = 0; t < m.triangle_count(); ++t) {
    const Eigen::Vector3d centroid = (m.corner(t, 0) + m.corner(t, 1) + m.corner(t, 2)) / 3.0;
    EXPECT_GT(m.scaled_normal(t).dot(centroid - box.center()), 0.0);
  }
}

TEST(Primitives, CylinderMatchesThePrismVolumeForAnyAxis) {
  const int n = 48;
  const double r = 3.0, h = 10.0;
  // The inscribed n-gon prism: area n/2 r² sin(2π/n), times h.
  const double expected = 0.5 * n * r * r * std::sin(2 * kPi / n) * h;
  for (const Eigen::Vector3d& axis : {Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(1, 0, 0),
                                     Eigen::Vector3d(1, 2, -2).normalized()}) {
    const TriangleMesh m = make_cylinder(Eigen::Vector3d(5, 5, 5), axis, r, h, n);
    EXPECT_EQ(m.triangle_count(), 4u * n);
    expect_closed_and_consistent(m);
    EXPECT_NEAR(signed_volume(m), expected, 1e-9 * expected);
  }
  EXPECT_THROW(make_cylinder(Eigen::Vector3d::Zero(), Eigen::Vector3d(0, 0, 2), 1, 1, 8), InputError);
}

TEST(Primitives, SphericalShellIsAClosedSolidWithInwardFacingInnerSurface) {
  const Eigen::Vector3d c(1, 2, 3);
  const double ri = 24.0, ro = 30.0;
  // Hollow ball: two closed surfaces; volume of the solid between them.
  const TriangleMesh ball = make_spherical_shell(c, ri, ro, 96, 180.0);
  expect_closed_and_consistent(ball);
  const double full = 4.0 / 3.0 * kPi * (ro * ro * ro - ri * ri * ri);
  EXPECT_NEAR(signed_volume(ball) / full, 1.0, 5e-3);
  // Hemispherical cup: half of it, with the flat rim in z = c.z.
  const TriangleMesh cup = make_spherical_shell(c, ri, ro, 96, 90.0);
  expect_closed_and_consistent(cup);
  EXPECT_NEAR(signed_volume(cup) / (full / 2.0), 1.0, 5e-3);
  EXPECT_NEAR(bounding_box(cup).min().z(), c.z(), 1e-12);
  // The inner surface's normals point to the centre: faces with all corners at radius ri.
  std::size_t inner = 0;
  for (std::size_t t = 0; t < cup.triangle_count(); ++t) {
    bool on_inner = true;
    for (int k = 0; k < 3; ++k) on_inner = on_inner && std::abs((cup.corner(t, k) - c).norm() - ri) < 1e-9;
    if (!on_inner) continue;
    ++inner;
    const Eigen::Vector3d centroid = (cup.corner(t, 0) + cup.corner(t, 1) + cup.corner(t, 2)) / 3.0;
    EXPECT_LT(cup.scaled_normal(t).dot(centroid - c), 0.0);
  }
  EXPECT_GT(inner, 0u);
  // A shallow cap (60°) and a deep one (150°) are closed solids too.
  for (const double angle : {60.0, 150.0}) {
    const TriangleMesh cap = make_spherical_shell(c, ri, ro, 32, angle);
    expect_closed_and_consistent(cap);
    const double exact = 2.0 / 3.0 * kPi * (ro * ro * ro - ri * ri * ri) * (1.0 - std::cos(angle * kPi / 180.0));
    EXPECT_NEAR(signed_volume(cap) / exact, 1.0, 3e-2);
  }
  EXPECT_THROW(make_spherical_shell(c, 30.0, 24.0, 32), InputError);
}

}  // namespace
}  // namespace orthosim::mesh
