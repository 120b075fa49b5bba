// Checks and orientation on primitives (valid) and on deliberately broken meshes: a hole, a
// flipped face, a bow-tie vertex, an edge shared by three faces, NaN, degenerate faces.
#include <gtest/gtest.h>

#include <limits>

#include "orthosim/core/error.hpp"
#include "orthosim/mesh/checks.hpp"
#include "orthosim/mesh/measures.hpp"
#include "orthosim/mesh/primitives.hpp"

namespace orthosim::mesh {
namespace {

std::string orient_error(TriangleMesh m) {
  try {
    orient(m, "m.stl");
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no InputError)";
}

/// Two closed tetrahedra sharing only vertex 0: every edge has two faces, but vertex 0 joins two
/// separate fans (a bow-tie).
TriangleMesh bow_tie() {
  TriangleMesh m;
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {-1, 0, 0}, {0, -1, 0}, {0, 0, -1}};
  // Tetrahedron (0,1,2,3) outward, and its point reflection (0,4,5,6) — reflection flips
  // handedness, so its faces are listed with two corners swapped.
  m.triangles = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}, {0, 4, 5}, {0, 6, 4}, {0, 5, 6}, {4, 6, 5}};
  return m;
}

TEST(Checks, PrimitivesAreValidSolids) {
  const Eigen::Vector3d c(1, 2, 3);
  for (const TriangleMesh& m :
       {make_icosphere(c, 5, 3), make_uv_sphere(c, 5, 16, 8), make_box(c, c + Eigen::Vector3d(1, 2, 3)),
        make_cylinder(c, Eigen::Vector3d::UnitY(), 2, 5, 12), make_spherical_shell(c, 4, 5, 24, 180),
        make_spherical_shell(c, 4, 5, 24, 90)}) {
    const MeshCheck k = check_mesh(m);
    EXPECT_TRUE(k.watertight());
    EXPECT_TRUE(k.manifold());
    EXPECT_TRUE(k.consistently_oriented());
    EXPECT_TRUE(k.outward_oriented());
    EXPECT_TRUE(k.valid_solid());
    EXPECT_EQ(k.edges * 2, 3 * m.triangle_count());
    EXPECT_NEAR(k.signed_volume_mm3, signed_volume(m), 1e-9);
    TriangleMesh copy = m;
    const OrientResult r = orient(copy, "m");
    EXPECT_FALSE(r.flipped);
    EXPECT_TRUE(r.warning.empty());
    EXPECT_EQ(copy.triangles, m.triangles);
  }
}

TEST(Checks, AHoleIsNotWatertightAndCannotBeOriented) {
  TriangleMesh m = make_icosphere(Eigen::Vector3d::Zero(), 5, 2);
  m.triangles.erase(m.triangles.begin() + 17);
  const MeshCheck k = check_mesh(m);
  EXPECT_EQ(k.boundary_edges, 3u);
  EXPECT_FALSE(k.watertight());
  EXPECT_TRUE(k.manifold());
  EXPECT_TRUE(k.consistently_oriented());
  EXPECT_FALSE(k.outward_oriented());
  EXPECT_EQ(orient_error(m), "m.stl: not watertight: 3 edges belong to only one face (a hole); cannot determine the outside");
}

TEST(Checks, OneFlippedFaceIsInconsistentAndRefused) {
  TriangleMesh m = make_icosphere(Eigen::Vector3d::Zero(), 5, 2);
  std::swap(m.triangles[40][0], m.triangles[40][1]);
  const MeshCheck k = check_mesh(m);
  EXPECT_TRUE(k.watertight());
  EXPECT_EQ(k.inconsistent_edges, 3u);
  EXPECT_FALSE(k.consistently_oriented());
  EXPECT_FALSE(k.outward_oriented());
  EXPECT_NE(orient_error(m).find("inconsistent face orientation: 3 edges"), std::string::npos);
}

TEST(Checks, AConsistentlyInwardMeshIsFlippedWithAWarning) {
  const TriangleMesh good = make_spherical_shell(Eigen::Vector3d(0, 0, 5), 20, 25, 32, 90);
  TriangleMesh m = good;
  for (auto& t : m.triangles) std::swap(t[0], t[2]);
  const MeshCheck k = check_mesh(m);
  EXPECT_TRUE(k.consistently_oriented());
  EXPECT_LT(k.signed_volume_mm3, 0);
  EXPECT_FALSE(k.outward_oriented());
  const OrientResult r = orient(m, "cup.ply");
  EXPECT_TRUE(r.flipped);
  EXPECT_NE(r.warning.find("cup.ply: faces were oriented inward"), std::string::npos);
  EXPECT_TRUE(check_mesh(m).outward_oriented());
  EXPECT_NEAR(signed_volume(m), signed_volume(good), 1e-9 * signed_volume(good));
}

TEST(Checks, BowTieVertexIsNonManifoldThoughEveryEdgeHasTwoFaces) {
  const TriangleMesh m = bow_tie();
  const MeshCheck k = check_mesh(m);
  EXPECT_TRUE(k.watertight());
  EXPECT_TRUE(k.consistently_oriented());
  EXPECT_EQ(k.non_manifold_vertices, 1u);
  EXPECT_FALSE(k.manifold());
  EXPECT_NEAR(k.signed_volume_mm3, 2.0 / 6.0, 1e-12);
  EXPECT_FALSE(k.valid_solid());
}

TEST(Checks, EdgeSharedByThreeFacesIsNonManifold) {
  TriangleMesh m;
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}};
  m.triangles = {{0, 1, 2}, {1, 0, 3}, {0, 1, 4}};
  const MeshCheck k = check_mesh(m);
  EXPECT_EQ(k.non_manifold_edges, 1u);
  EXPECT_FALSE(k.manifold());
  EXPECT_FALSE(k.watertight());
  EXPECT_NE(orient_error(m).find("not manifold: 1 edges"), std::string::npos);
}

TEST(Checks, NonFiniteAndDegenerateAndInvalidAreCounted) {
  TriangleMesh m = make_box(Eigen::Vector3d::Zero(), Eigen::Vector3d(1, 1, 1));
  m.vertices.push_back({2, 0, 0});
  m.vertices.push_back({3, 0, 0});
  m.vertices.push_back({std::numeric_limits<double>::quiet_NaN(), 0, 0});
  m.triangles.push_back({1, 8, 9});  // collinear: zero area
  m.triangles.push_back({1, 1, 8});  // repeated corner
  MeshCheck k = check_mesh(m);
  EXPECT_EQ(k.degenerate_faces, 2u);
  EXPECT_EQ(k.non_finite_vertices, 1u);
  EXPECT_FALSE(k.valid_solid());
  EXPECT_NE(orient_error(m).find("NaN or infinite"), std::string::npos);
  m.triangles.push_back({0, 1, 42});
  k = check_mesh(m);
  EXPECT_EQ(k.invalid_indices, 1u);
  EXPECT_FALSE(k.watertight());
  EXPECT_FALSE(k.manifold());
}

TEST(Checks, ASoupHasOnlyBoundaryEdges) {
  TriangleMesh m;
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 0}, {0, 1, 0}, {-1, 0, 0}};
  m.triangles = {{0, 1, 2}, {3, 4, 5}};
  const MeshCheck k = check_mesh(m);
  EXPECT_EQ(k.boundary_edges, 6u);
  EXPECT_FALSE(k.watertight());
}

}  // namespace
}  // namespace orthosim::mesh
