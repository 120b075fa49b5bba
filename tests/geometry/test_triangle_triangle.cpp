// Triangle–triangle intersection and distance against constructed cases and brute force.
#include <gtest/gtest.h>

#include <random>

#include "orthosim/geometry/closest_point_triangle.hpp"
#include "orthosim/geometry/triangle_triangle.hpp"

namespace orthosim::geometry {
namespace {

using V = Eigen::Vector3d;

TEST(TriangleTriangle, CrossingTrianglesIntersect) {
  // Triangle in z = 0 and a vertical one piercing its interior.
  EXPECT_TRUE(triangles_intersect(V(0, 0, 0), V(4, 0, 0), V(0, 4, 0), V(1, 1, -1), V(1, 1, 1), V(1.5, 1.5, 1)));
}

TEST(TriangleTriangle, EdgeCrossingBetweenVerticesIsFound) {
  // A thin blade whose edge cuts through the big triangle far from every vertex of both.
  V p;
  EXPECT_TRUE(triangles_intersect(V(-10, -10, 0), V(10, -10, 0), V(0, 10, 0), V(-3, 0, -0.01), V(3, 0, -0.01),
                                  V(0, 0, 5), &p));
  EXPECT_NEAR(p.z(), 0, 1e-12);
}

TEST(TriangleTriangle, SeparatedAndParallel) {
  EXPECT_FALSE(triangles_intersect(V(0, 0, 0), V(4, 0, 0), V(0, 4, 0), V(0, 0, 0.5), V(4, 0, 0.5), V(0, 4, 0.5)));
  const auto d = triangle_distance(V(0, 0, 0), V(4, 0, 0), V(0, 4, 0), V(1, 1, 0.5), V(2, 1, 0.5), V(1, 2, 0.5));
  EXPECT_NEAR(d.distance, 0.5, 1e-12);
  EXPECT_FALSE(d.intersecting);
}

TEST(TriangleTriangle, TouchingAtAVertexCounts) {
  EXPECT_TRUE(triangles_intersect(V(0, 0, 0), V(4, 0, 0), V(0, 4, 0), V(1, 1, 0), V(1, 1, 2), V(2, 1, 2)));
}

TEST(TriangleTriangle, CoplanarCases) {
  EXPECT_TRUE(triangles_intersect(V(0, 0, 0), V(4, 0, 0), V(0, 4, 0), V(1, 1, 0), V(5, 1, 0), V(1, 5, 0)));
  EXPECT_TRUE(triangles_intersect(V(0, 0, 0), V(4, 0, 0), V(0, 4, 0), V(0.5, 0.5, 0), V(1, 0.5, 0), V(0.5, 1, 0)));
  EXPECT_FALSE(triangles_intersect(V(0, 0, 0), V(4, 0, 0), V(0, 4, 0), V(5, 5, 0), V(9, 5, 0), V(5, 9, 0)));
}

TEST(TriangleTriangle, EdgeEdgeDistance) {
  // Two triangles whose closest features are crossing edges 0.3 apart.
  const auto d = triangle_distance(V(-1, 0, 0), V(1, 0, 0), V(0, 0, -2), V(0, -1, 0.3), V(0, 1, 0.3), V(0, 0, 2));
  EXPECT_NEAR(d.distance, 0.3, 1e-12);
  EXPECT_TRUE(d.on_first.isApprox(V(0, 0, 0)));
  EXPECT_TRUE(d.on_second.isApprox(V(0, 0, 0.3)));
}

V sample(const V& a, const V& b, const V& c, double s, double t) {
  if (s + t > 1) s = 1 - s, t = 1 - t;
  return a + s * (b - a) + t * (c - a);
}

// Reference for intersection: Möller–Trumbore ray–triangle on each edge, written independently.
bool edge_hits(const V& p, const V& q, const V& a, const V& b, const V& c) {
  const V dir = q - p, e1 = b - a, e2 = c - a, h = dir.cross(e2);
  const double det = e1.dot(h);
  if (std::abs(det) < 1e-14) return false;
  const double f = 1 / det;
  const V s = p - a;
  const double u = f * s.dot(h);
  if (u < 0 || u > 1) return false;
  const V qv = s.cross(e1);
  const double v = f * dir.dot(qv);
  if (v < 0 || u + v > 1) return false;
  const double t = f * e2.dot(qv);
  return t >= 0 && t <= 1;
}

TEST(TriangleTriangle, RandomPairsAgreeWithReferenceAndSampling) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1, 1), w(0, 1);
  int hits = 0;
  for (int trial = 0; trial < 3000; ++trial) {
    const V a0(u(rng), u(rng), u(rng)), a1(u(rng), u(rng), u(rng)), a2(u(rng), u(rng), u(rng));
    const V off(u(rng), u(rng), u(rng));
    const V b0 = off + V(u(rng), u(rng), u(rng)), b1 = off + V(u(rng), u(rng), u(rng)),
            b2 = off + V(u(rng), u(rng), u(rng));
    const bool ref = edge_hits(a0, a1, b0, b1, b2) || edge_hits(a1, a2, b0, b1, b2) || edge_hits(a2, a0, b0, b1, b2) ||
                     edge_hits(b0, b1, a0, a1, a2) || edge_hits(b1, b2, a0, a1, a2) || edge_hits(b2, b0, a0, a1, a2);
    EXPECT_EQ(triangles_intersect(a0, a1, a2, b0, b1, b2), ref) << trial;
    EXPECT_EQ(triangles_intersect(b0, b1, b2, a0, a1, a2), ref) << trial;
    hits += ref;
    const auto d = triangle_distance(a0, a1, a2, b0, b1, b2);
    EXPECT_EQ(d.intersecting, ref);
    EXPECT_NEAR((d.on_first - d.on_second).norm(), d.distance, 1e-9);
    if (ref) continue;
    // The distance is realised (points on the triangles) and no sampled pair is closer.
    EXPECT_NEAR(closest_point_on_triangle(d.on_first, a0, a1, a2).squared_distance, 0, 1e-18);
    EXPECT_NEAR(closest_point_on_triangle(d.on_second, b0, b1, b2).squared_distance, 0, 1e-18);
    for (int k = 0; k < 200; ++k) {
      const V x = sample(a0, a1, a2, w(rng), w(rng));
      EXPECT_GE(std::sqrt(closest_point_on_triangle(x, b0, b1, b2).squared_distance), d.distance - 1e-9);
    }
  }
  EXPECT_GT(hits, 100);  // both outcomes are exercised
}

TEST(TriangleTriangle, SegmentSegmentParallelAndDegenerate) {
  const auto par = closest_points_segments(V(0, 0, 0), V(2, 0, 0), V(1, 1, 0), V(3, 1, 0));
  EXPECT_NEAR(par.squared_distance, 1.0, 1e-12);
  const auto pt = closest_points_segments(V(0, 0, 0), V(0, 0, 0), V(-1, 2, 0), V(1, 2, 0));
  EXPECT_NEAR(pt.squared_distance, 4.0, 1e-12);
}

}  // namespace
}  // namespace orthosim::geometry
