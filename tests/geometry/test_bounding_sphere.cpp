// Bounding spheres (§5.2 leaves and merged nodes) against their definitions.
#include <gtest/gtest.h>

#include <random>

#include "orthosim/geometry/bounding_sphere.hpp"

namespace orthosim::geometry {
namespace {

using V = Eigen::Vector3d;

TEST(BoundingSphere, AcuteTriangleGetsItsCircumsphere) {
  const V a(0, 0, 0), b(2, 0, 0), c(1, 1.5, 0);
  const Sphere s = smallest_enclosing_sphere(a, b, c);
  EXPECT_NEAR((a - s.centre).norm(), s.radius, 1e-12);
  EXPECT_NEAR((b - s.centre).norm(), s.radius, 1e-12);
  EXPECT_NEAR((c - s.centre).norm(), s.radius, 1e-12);
  EXPECT_NEAR(s.centre.z(), 0, 1e-12);
}

TEST(BoundingSphere, ObtuseTriangleGetsItsLongestEdgeAsDiameter) {
  const V a(0, 0, 0), b(4, 0, 0), c(1, 0.5, 0.2);
  const Sphere s = smallest_enclosing_sphere(a, b, c);
  EXPECT_NEAR(s.radius, 2.0, 1e-12);
  EXPECT_TRUE(s.centre.isApprox(V(2, 0, 0)));
}

TEST(BoundingSphere, DegenerateTrianglesAreExact) {
  const Sphere collinear = smallest_enclosing_sphere(V(0, 0, 0), V(1, 1, 1), V(3, 3, 3));
  EXPECT_NEAR(collinear.radius, std::sqrt(27.0) / 2, 1e-12);
  const Sphere point = smallest_enclosing_sphere(V(1, 2, 3), V(1, 2, 3), V(1, 2, 3));
  EXPECT_EQ(point.radius, 0.0);
  EXPECT_TRUE(point.centre.isApprox(V(1, 2, 3)));
}

// The smallest sphere of three points is the smallest enclosing candidate among the three
// edge-diameter spheres and the circumsphere; compare with that brute force.
TEST(BoundingSphere, RandomTrianglesMatchBruteForceCandidates) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-10, 10);
  for (int trial = 0; trial < 2000; ++trial) {
    const V a(u(rng), u(rng), u(rng)), b(u(rng), u(rng), u(rng)), c(u(rng), u(rng), u(rng));
    const Sphere s = smallest_enclosing_sphere(a, b, c);
    for (const V* p : {&a, &b, &c}) EXPECT_LE((*p - s.centre).norm(), s.radius * (1 + 1e-12));
    double best = 1e300;
    const V pts[3] = {a, b, c};
    for (int i = 0; i < 3; ++i) {
      const V m = 0.5 * (pts[i] + pts[(i + 1) % 3]);
      const double r = 0.5 * (pts[i] - pts[(i + 1) % 3]).norm();
      if ((pts[(i + 2) % 3] - m).norm() <= r + 1e-12) best = std::min(best, r);
    }
    const V ab = b - a, ac = c - a, n = ab.cross(ac);
    const V cc = a + (ac.squaredNorm() * n.cross(ab) + ab.squaredNorm() * ac.cross(n)) / (2 * n.squaredNorm());
    best = std::min(best, (a - cc).norm());
    EXPECT_NEAR(s.radius, best, 1e-9 * (1 + best));
  }
}

TEST(BoundingSphere, TwoSpheresExact) {
  const Sphere s = enclosing_sphere(Sphere{V(0, 0, 0), 1}, Sphere{V(10, 0, 0), 2});
  EXPECT_NEAR(s.radius, 6.5, 1e-12);
  EXPECT_TRUE(s.centre.isApprox(V(5.5, 0, 0)));  // spans x = −1 … 12
  const Sphere inside = enclosing_sphere(Sphere{V(0, 0, 0), 5}, Sphere{V(1, 0, 0), 2});
  EXPECT_EQ(inside.radius, 5.0);
}

TEST(BoundingSphere, SetOfSpheresEnclosesAllAndIsNearlySmallest) {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> n(0, 1);
  std::uniform_real_distribution<double> u(0, 1);
  for (int trial = 0; trial < 200; ++trial) {
    // Points (radius 0) on a sphere of radius 7 around c, plus small spheres well inside: the
    // smallest enclosing sphere is that sphere (the points cover every hemisphere).
    const V c(u(rng) * 20, u(rng) * 20, u(rng) * 20);
    std::vector<Sphere> set;
    for (int k = 0; k < 60; ++k) set.push_back({c + 7 * V(n(rng), n(rng), n(rng)).normalized(), 0});
    for (int k = 0; k < 10; ++k) set.push_back({c + V(u(rng), u(rng), u(rng)), 0.5});
    const Sphere s = enclosing_sphere(set);
    for (const auto& t : set) EXPECT_TRUE(contains(s, t, 1e-9));
    EXPECT_LE(s.radius, 7.0 * 1.04);
    EXPECT_GE(s.radius, 7.0 * 0.9);  // 60 random points on the sphere leave no big gap
  }
}

TEST(BoundingSphere, OneSphereContainingTheRestIsReturned) {
  const std::vector<Sphere> set = {{V(0, 0, 0), 1}, {V(0, 0, 0), 10}, {V(3, 0, 0), 2}};
  const Sphere s = enclosing_sphere(set);
  EXPECT_EQ(s.radius, 10.0);
}

}  // namespace
}  // namespace orthosim::geometry
