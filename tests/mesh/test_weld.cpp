// Welding ("data compression", §5.2 / Table 5-1): a triangle soup of N facets has 3N vertices;
// welding a closed genus-0 surface leaves N/2 + 2 (Euler: V − E + F = 2 with E = 3N/2).
#include <gtest/gtest.h>

#include <random>

#include "orthosim/core/error.hpp"
#include "orthosim/mesh/checks.hpp"
#include "orthosim/mesh/io.hpp"
#include "orthosim/mesh/primitives.hpp"
#include "orthosim/mesh/weld.hpp"

namespace orthosim::mesh {
namespace {

/// The same surface with every facet's corners stored separately (what an STL holds).
TriangleMesh soup_of(const TriangleMesh& m) {
  TriangleMesh soup;
  for (std::size_t t = 0; t < m.triangle_count(); ++t) {
    const auto base = static_cast<std::int32_t>(soup.vertices.size());
    for (int k = 0; k < 3; ++k) soup.vertices.push_back(m.corner(t, k));
    soup.triangles.push_back({base, base + 1, base + 2});
  }
  return soup;
}

TEST(Weld, TriangleSoupFromStlCompressesToHalfTheFacetCount) {
  const TriangleMesh sphere = make_icosphere(Eigen::Vector3d(3, 1, 4), 25.0, 6);  // 81,920 facets
  TriangleMesh m = parse_mesh(encode_mesh(sphere, MeshEncoding::stl_binary), MeshFormat::stl, "soup.stl");
  const std::size_t n = m.triangle_count();
  EXPECT_EQ(m.vertex_count(), 3 * n);
  const WeldReport r = weld(m);
  EXPECT_EQ(r.vertices_before, 3 * n);
  EXPECT_EQ(r.vertices_after, n / 2 + 2);
  EXPECT_EQ(m.vertex_count(), n / 2 + 2);
  EXPECT_EQ(r.triangles_after, n);
  EXPECT_EQ(r.merged_vertices, 3 * n - (n / 2 + 2));
  EXPECT_EQ(r.degenerate_faces_removed + r.duplicate_faces_removed + r.unused_vertices_removed, 0u);
  EXPECT_TRUE(check_mesh(m).valid_solid());
}

TEST(Weld, ExactWeldRestoresTheOriginalConnectivity) {
  const TriangleMesh sphere = make_uv_sphere(Eigen::Vector3d::Zero(), 10.0, 24, 12);
  TriangleMesh m = soup_of(sphere);
  weld(m);
  ASSERT_EQ(m.vertex_count(), sphere.vertex_count());
  ASSERT_EQ(m.triangle_count(), sphere.triangle_count());
  for (std::size_t t = 0; t < m.triangle_count(); ++t) {
    for (int k = 0; k < 3; ++k) EXPECT_EQ(m.corner(t, k), sphere.corner(t, k));
  }
}

TEST(Weld, ToleranceMergesNearbyCopiesThatExactWeldKeepsApart) {
  const TriangleMesh sphere = make_icosphere(Eigen::Vector3d::Zero(), 20.0, 3);
  TriangleMesh noisy = soup_of(sphere);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> jitter(-1e-4, 1e-4);  // |offset| < 1.8e-4 mm
  for (auto& v : noisy.vertices) v += Eigen::Vector3d(jitter(rng), jitter(rng), jitter(rng));
  TriangleMesh exact = noisy;
  weld(exact, 0.0);
  EXPECT_EQ(exact.vertex_count(), noisy.vertex_count());
  EXPECT_FALSE(check_mesh(exact).watertight());
  const WeldReport r = weld(noisy, 1e-3);
  EXPECT_EQ(r.vertices_after, sphere.vertex_count());
  EXPECT_TRUE(check_mesh(noisy).valid_solid());
  // Kept vertices did not move: each is an input position within the jitter of the original.
  for (const auto& v : noisy.vertices) EXPECT_NEAR(v.norm(), 20.0, 1e-3);
}

TEST(Weld, DropsDegenerateAndDuplicateFacesAndUnusedVertices) {
  TriangleMesh m = make_box(Eigen::Vector3d::Zero(), Eigen::Vector3d(1, 1, 1));
  const std::size_t faces = m.triangle_count();
  m.vertices.push_back(m.vertices[0]);                      // 8: a copy of vertex 0
  m.vertices.push_back(Eigen::Vector3d(5, 5, 5));           // 9: used by nothing after welding
  m.triangles.push_back({0, 8, 1});                         // degenerate once 8 merges into 0
  m.triangles.push_back({9, 9, 2});                         // degenerate as stored
  m.triangles.push_back(m.triangles[0]);                    // duplicate
  m.triangles.push_back({m.triangles[1][0], m.triangles[1][2], m.triangles[1][1]});  // reversed duplicate
  const WeldReport r = weld(m);
  EXPECT_EQ(r.merged_vertices, 1u);
  EXPECT_EQ(r.degenerate_faces_removed, 2u);
  EXPECT_EQ(r.duplicate_faces_removed, 2u);
  EXPECT_EQ(r.unused_vertices_removed, 1u);
  EXPECT_EQ(m.triangle_count(), faces);
  EXPECT_EQ(m.vertex_count(), 8u);
  EXPECT_TRUE(check_mesh(m).valid_solid());
}

TEST(Weld, PlusAndMinusZeroAreOneVertex) {
  TriangleMesh m;
  m.vertices = {{0.0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {-0.0, 0, -0.0}, {0, 0, 1}};
  m.triangles = {{0, 1, 2}, {3, 2, 4}};
  weld(m);
  EXPECT_EQ(m.vertex_count(), 4u);
  EXPECT_EQ(m.triangles[1][0], 0);
}

TEST(Weld, RejectsABadToleranceAndBadIndices) {
  TriangleMesh m = make_box(Eigen::Vector3d::Zero(), Eigen::Vector3d(1, 1, 1));
  EXPECT_THROW(weld(m, -1.0), InputError);
  EXPECT_THROW(weld(m, std::numeric_limits<double>::quiet_NaN()), InputError);
  m.triangles.push_back({0, 1, 99});
  EXPECT_THROW(weld(m), InputError);
}

}  // namespace
}  // namespace orthosim::mesh
