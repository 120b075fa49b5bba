// Closest point on a triangle (Fig. 5-8A): known answers in each of the seven Voronoi regions,
// then random and degenerate triangles against dense brute-force sampling and the convexity
// optimality condition (q is the closest point of a convex set iff (p − q)·(x − q) ≤ 0 for
// every corner x).
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "orthosim/core/random.hpp"
#include "orthosim/geometry/closest_point_triangle.hpp"

using orthosim::geometry::closest_point_on_triangle;
using orthosim::geometry::ClosestPointResult;
using orthosim::geometry::TriangleFeature;
using Eigen::Vector3d;

namespace {

const Vector3d A(0, 0, 0), B(4, 0, 0), C(0, 4, 0);

struct Case {
  Vector3d p;
  TriangleFeature feature;
  Vector3d expected;
};

TEST(ClosestPointTriangle, SevenRegionsKnownAnswers) {
  const Case cases[] = {
      {{-1, -1, 2}, TriangleFeature::V1, {0, 0, 0}},
      {{6, -1, -3}, TriangleFeature::V2, {4, 0, 0}},
      {{-1, 7, 1}, TriangleFeature::V3, {0, 4, 0}},
      {{2, -3, 1}, TriangleFeature::E12, {2, 0, 0}},
      {{-2, 1, 5}, TriangleFeature::E13, {0, 1, 0}},
      {{3, 3, -2}, TriangleFeature::E23, {2, 2, 0}},
      {{1, 1, 7}, TriangleFeature::F, {1, 1, 0}},
  };
  for (const Case& k : cases) {
    const ClosestPointResult r = closest_point_on_triangle(k.p, A, B, C);
    EXPECT_EQ(r.feature, k.feature) << orthosim::geometry::feature_name(r.feature);
    EXPECT_NEAR((r.point - k.expected).norm(), 0.0, 1e-12);
    EXPECT_NEAR(r.squared_distance, (k.p - k.expected).squaredNorm(), 1e-12);
    EXPECT_NEAR((r.barycentric.x() * A + r.barycentric.y() * B + r.barycentric.z() * C - r.point).norm(),
                0.0, 1e-12);
  }
}

TEST(ClosestPointTriangle, FeatureNames) {
  EXPECT_STREQ(orthosim::geometry::feature_name(TriangleFeature::E23), "E23");
  EXPECT_STREQ(orthosim::geometry::feature_name(TriangleFeature::F), "F");
}

Vector3d random_point(std::mt19937_64& rng, double scale) {
  return Vector3d(orthosim::standard_normal(rng), orthosim::standard_normal(rng),
                  orthosim::standard_normal(rng)) * scale;
}

// Checks one query against brute force; returns the feature for coverage statistics.
TriangleFeature check_query(const Vector3d& p, const Vector3d& a, const Vector3d& b,
                            const Vector3d& c, int grid) {
  const ClosestPointResult r = closest_point_on_triangle(p, a, b, c);
  const double scale = 1.0 + p.norm() + a.norm() + b.norm() + c.norm();
  EXPECT_TRUE(r.point.allFinite());
  EXPECT_TRUE(std::isfinite(r.squared_distance));
  EXPECT_TRUE(r.barycentric.allFinite());
  // Barycentrics: a convex combination that reproduces the point.
  EXPECT_NEAR(r.barycentric.sum(), 1.0, 1e-12);
  EXPECT_GE(r.barycentric.minCoeff(), -1e-12);
  EXPECT_LE(r.barycentric.maxCoeff(), 1.0 + 1e-12);
  EXPECT_NEAR((r.barycentric.x() * a + r.barycentric.y() * b + r.barycentric.z() * c - r.point).norm(),
              0.0, 1e-9 * scale);
  EXPECT_NEAR(r.squared_distance, (p - r.point).squaredNorm(), 1e-9 * scale * scale);
  // The feature agrees with the barycentrics.
  const Vector3d& w = r.barycentric;
  switch (r.feature) {
    case TriangleFeature::V1: EXPECT_EQ(w, Vector3d(1, 0, 0)); break;
    case TriangleFeature::V2: EXPECT_EQ(w, Vector3d(0, 1, 0)); break;
    case TriangleFeature::V3: EXPECT_EQ(w, Vector3d(0, 0, 1)); break;
    case TriangleFeature::E12: EXPECT_EQ(w.z(), 0.0); break;
    case TriangleFeature::E13: EXPECT_EQ(w.y(), 0.0); break;
    case TriangleFeature::E23: EXPECT_EQ(w.x(), 0.0); break;
    case TriangleFeature::F: EXPECT_GT(w.minCoeff(), -1e-15); break;
  }
  // Optimality on a convex set.
  for (const Vector3d* x : {&a, &b, &c}) {
    EXPECT_LE((p - r.point).dot(*x - r.point), 1e-9 * scale * scale);
  }
  // Dense brute force: no sample is closer; the best sample is within the grid spacing.
  const double h = std::max({(b - a).norm(), (c - a).norm(), (c - b).norm()}) / grid;
  double best = std::numeric_limits<double>::infinity();
  for (int i = 0; i <= grid; ++i) {
    for (int j = 0; i + j <= grid; ++j) {
      const double u = double(i) / grid, v = double(j) / grid;
      const Vector3d q = (1 - u - v) * a + u * b + v * c;
      best = std::min(best, (p - q).squaredNorm());
    }
  }
  const double d = std::sqrt(r.squared_distance);
  EXPECT_LE(r.squared_distance, best + 1e-9 * scale * scale);
  EXPECT_GE(d, std::sqrt(best) - h - 1e-9 * scale);
  return r.feature;
}

TEST(ClosestPointTriangle, RandomTrianglesAgainstBruteForce) {
  auto rng = orthosim::make_stream_rng(20261213, 0);
  int counts[7] = {};
  for (int t = 0; t < 150; ++t) {
    const Vector3d a = random_point(rng, 5), b = random_point(rng, 5), c = random_point(rng, 5);
    for (int k = 0; k < 12; ++k) {
      const Vector3d p = random_point(rng, 8);
      counts[static_cast<int>(check_query(p, a, b, c, 120))]++;
    }
  }
  for (int f = 0; f < 7; ++f) EXPECT_GT(counts[f], 10) << "feature " << f << " never hit";
}

TEST(ClosestPointTriangle, DegenerateTrianglesStayFiniteAndExact) {
  auto rng = orthosim::make_stream_rng(20261213, 1);
  for (int t = 0; t < 120; ++t) {
    const Vector3d a = random_point(rng, 5), b0 = random_point(rng, 5);
    Vector3d b = b0, c;
    switch (t % 6) {
      case 0: c = a + 0.3 * (b - a); break;             // collinear, c inside ab
      case 1: c = a + 2.5 * (b - a); break;             // collinear, c beyond b
      case 2: c = a; break;                             // zero-length edge ac
      case 3: b = a; c = random_point(rng, 5); break;   // zero-length edge ab
      case 4: b = a; c = a; break;                      // all coincident
      case 5: c = a + 0.5 * (b - a) + Vector3d(1e-9, -1e-9, 1e-9); break;  // sliver
    }
    for (int k = 0; k < 12; ++k) {
      const Vector3d p = (k == 0) ? Vector3d(a) : random_point(rng, 8);
      check_query(p, a, b, c, 60);
    }
  }
}

TEST(ClosestPointTriangle, AllCoincidentIsThatPoint) {
  const Vector3d a(1, 2, 3);
  const ClosestPointResult r = closest_point_on_triangle(Vector3d(4, 6, 3), a, a, a);
  EXPECT_EQ(r.point, a);
  EXPECT_DOUBLE_EQ(r.squared_distance, 25.0);
}

TEST(ClosestPointTriangle, PointOnTheTriangleHasZeroDistance) {
  auto rng = orthosim::make_stream_rng(7, 0);
  for (int t = 0; t < 200; ++t) {
    const Vector3d a = random_point(rng, 5), b = random_point(rng, 5), c = random_point(rng, 5);
    const double u = orthosim::uniform01(rng), v = orthosim::uniform01(rng) * (1 - u);
    const Vector3d q = (1 - u - v) * a + u * b + v * c;
    const ClosestPointResult r = closest_point_on_triangle(q, a, b, c);
    EXPECT_LT(r.squared_distance, 1e-20);
  }
}

}  // namespace
