// Remeshing to a maximum edge length (§5.2: 4 mm) by conforming longest-edge bisection: every
// edge ≤ the limit, the surface unchanged (volume and area to 1e-9), still watertight (no
// T-junctions) and outward, and every new vertex on the original surface.
#include <gtest/gtest.h>

#include <limits>
#include <string>

#include "orthosim/core/error.hpp"
#include "orthosim/mesh/checks.hpp"
#include "orthosim/mesh/measures.hpp"
#include "orthosim/mesh/primitives.hpp"
#include "orthosim/mesh/remesh.hpp"
#include "support/input_error.hpp"

namespace orthosim::mesh {
namespace {

void expect_remeshed(TriangleMesh m, double limit) {
  const double volume = signed_volume(m), area = surface_area(m);
  const RemeshReport r = remesh_max_edge(m, limit);
  EXPECT_LE(r.max_edge_after_mm, limit);
  EXPECT_LE(edge_length_stats(m).max, limit);
  EXPECT_EQ(r.triangles_after, m.triangle_count());
  EXPECT_NEAR(signed_volume(m), volume, 1e-9 * std::abs(volume));
  EXPECT_NEAR(surface_area(m), area, 1e-9 * area);
  const MeshCheck k = check_mesh(m);
  EXPECT_TRUE(k.watertight()) << k.boundary_edges << " boundary edges";
  EXPECT_TRUE(k.manifold());
  EXPECT_TRUE(k.outward_oriented());
  EXPECT_EQ(k.degenerate_faces, 0u);
}

TEST(Remesh, BoxFacesAreSplitUntilEveryEdgeFitsAndTheBoxIsUnchanged) {
  const Eigen::Vector3d lo(-3, 0, 2), hi(17, 6, 10);
  TriangleMesh m = make_box(lo, hi);
  expect_remeshed(m, 4.0);
  remesh_max_edge(m, 4.0);
  EXPECT_GT(m.triangle_count(), 12u);
  // Every vertex lies on the box's surface: one coordinate at a face, all within the box.
  for (const auto& v : m.vertices) {
    EXPECT_TRUE((v.array() >= lo.array()).all() && (v.array() <= hi.array()).all());
    EXPECT_TRUE(((v.array() == lo.array()) || (v.array() == hi.array())).any());
  }
}

TEST(Remesh, SpheresCylindersAndCupsKeepTheirSurface) {
  expect_remeshed(make_icosphere(Eigen::Vector3d(1, 2, 3), 30.0, 2), 4.0);
  expect_remeshed(make_uv_sphere(Eigen::Vector3d::Zero(), 25.0, 12, 6), 3.0);
  expect_remeshed(make_cylinder(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ(), 5.0, 60.0, 16), 4.0);
  expect_remeshed(make_spherical_shell(Eigen::Vector3d::Zero(), 24.0, 27.0, 24, 90.0), 2.0);
}

TEST(Remesh, NewVerticesLieOnTheOriginalTriangles) {
  const TriangleMesh original = make_icosphere(Eigen::Vector3d::Zero(), 40.0, 0);  // 20 big faces
  TriangleMesh m = original;
  remesh_max_edge(m, 5.0);
  for (const auto& v : m.vertices) {
    // On some face plane of the icosahedron, inside its triangle (barycentric ≥ 0).
    bool on_face = false;
    for (std::size_t t = 0; t < original.triangle_count() && !on_face; ++t) {
      const Eigen::Vector3d a = original.corner(t, 0), b = original.corner(t, 1), c = original.corner(t, 2);
      const Eigen::Vector3d n = (b - a).cross(c - a);
      if (std::abs(n.normalized().dot(v - a)) > 1e-9) continue;
      const double wa = (c - b).cross(v - b).dot(n), wb = (a - c).cross(v - c).dot(n), wc = (b - a).cross(v - a).dot(n);
      on_face = wa >= -1e-9 * n.squaredNorm() && wb >= -1e-9 * n.squaredNorm() && wc >= -1e-9 * n.squaredNorm();
    }
    EXPECT_TRUE(on_face) << v.transpose();
  }
}

TEST(Remesh, NothingChangesWhenEdgesAlreadyFit) {
  TriangleMesh m = make_icosphere(Eigen::Vector3d::Zero(), 10.0, 3);
  const TriangleMesh before = m;
  const RemeshReport r = remesh_max_edge(m, 4.0);
  EXPECT_EQ(r.passes, 0u);
  EXPECT_EQ(m.triangles, before.triangles);
  EXPECT_EQ(m.vertices, before.vertices);
}

TEST(Remesh, RejectsABadLimitAndAnAbsurdResult) {
  TriangleMesh m = make_box(Eigen::Vector3d::Zero(), Eigen::Vector3d(100, 100, 100));
  EXPECT_THROW(remesh_max_edge(m, 0.0), InputError);
  EXPECT_THROW(remesh_max_edge(m, -4.0), InputError);
  EXPECT_THROW(remesh_max_edge(m, 1e-4), InputError);  // ≈ 10^13 triangles
  EXPECT_EQ(m.triangle_count(), 12u);
  // The library names its parameter, not a command-line flag (the CLI maps it to --max-edge).
  for (const double limit : {-4.0, std::numeric_limits<double>::infinity(), 1e-4}) {
    const std::string what = test::input_error_of([&] { remesh_max_edge(m, limit); });
    EXPECT_EQ(what.rfind(std::string(kRemeshMaxEdgeParameter) + ": ", 0), 0u) << what;
  }
  m.triangles.push_back({0, 0, 1});
  EXPECT_THROW(remesh_max_edge(m, 40.0), InputError);  // weld first
  m.triangles.back() = {0, 1, 8};
  EXPECT_THROW(remesh_max_edge(m, 40.0), InputError);
}

TEST(Remesh, ZoneIsRefinedConformingAndTheRestKeepsItsFacets) {
  // A UV sphere has slivers at its poles (the shape that made the old carve refinement cycle):
  // refine only the cap x > 12 to 0.35 mm.
  const TriangleMesh original = make_uv_sphere(Eigen::Vector3d::Zero(), 25.0, 48, 24);
  TriangleMesh m = original;
  const double volume = signed_volume(m), area = surface_area(m);
  const auto in_cap = [](const Eigen::Vector3d& p) { return p.x() > 12.0; };
  const RemeshReport r = remesh_max_edge(m, 0.35, in_cap);
  EXPECT_GT(r.triangles_after, 10 * r.triangles_before);
  EXPECT_LE(r.max_edge_after_mm, 0.35);
  for (std::size_t t = 0; t < m.triangle_count(); ++t) {
    const bool in_zone = in_cap(m.corner(t, 0)) || in_cap(m.corner(t, 1)) || in_cap(m.corner(t, 2));
    if (!in_zone) continue;
    for (int k = 0; k < 3; ++k) EXPECT_LE((m.corner(t, k) - m.corner(t, (k + 1) % 3)).norm(), 0.35 + 1e-12);
  }
  // Far from the cap nothing changed: the facets with every corner at x < −5 are the original ones.
  auto far_facets = [](const TriangleMesh& mesh) {
    std::size_t n = 0;
    for (std::size_t t = 0; t < mesh.triangle_count(); ++t)
      n += (mesh.corner(t, 0).x() < -5 && mesh.corner(t, 1).x() < -5 && mesh.corner(t, 2).x() < -5) ? 1 : 0;
    return n;
  };
  EXPECT_EQ(far_facets(m), far_facets(original));
  EXPECT_NEAR(signed_volume(m), volume, 1e-9 * volume);
  EXPECT_NEAR(surface_area(m), area, 1e-9 * area);
  const MeshCheck k = check_mesh(m);
  EXPECT_TRUE(k.watertight()) << k.boundary_edges << " boundary edges";
  EXPECT_TRUE(k.manifold());
  EXPECT_TRUE(k.outward_oriented());
}

}  // namespace
}  // namespace orthosim::mesh
