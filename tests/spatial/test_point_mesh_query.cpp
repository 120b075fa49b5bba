// Closest point on a mesh through the box hierarchy: identical to a linear scan over every
// triangle (exact closest points), with and without warm-start hints, on a region of
// interest, and refused on bad input.
#include <gtest/gtest.h>

#include <limits>

#include <Eigen/Geometry>

#include "orthosim/core/error.hpp"
#include "orthosim/core/random.hpp"
#include "orthosim/spatial/point_mesh_query.hpp"
#include "spatial/analytic_surfaces.hpp"

using Eigen::Vector3d;
using orthosim::spatial::MeshPointResult;
using orthosim::spatial::PointMeshQuery;

namespace {

MeshPointResult linear_scan(const orthosim::mesh::TriangleMesh& m, const Vector3d& p,
                            const std::vector<std::int32_t>* subset = nullptr) {
  MeshPointResult best;
  auto consider = [&](std::size_t t) {
    const auto r = orthosim::geometry::closest_point_on_triangle(p, m.corner(t, 0), m.corner(t, 1), m.corner(t, 2));
    if (r.squared_distance < best.squared_distance) {
      best = {r.point, r.squared_distance, static_cast<std::int32_t>(t), r.feature};
    }
  };
  if (subset) {
    for (auto t : *subset) consider(static_cast<std::size_t>(t));
  } else {
    for (std::size_t t = 0; t < m.triangle_count(); ++t) consider(t);
  }
  return best;
}

Vector3d random_point(std::mt19937_64& rng, double scale) {
  return scale * Vector3d(orthosim::standard_normal(rng), orthosim::standard_normal(rng),
                          orthosim::standard_normal(rng));
}

TEST(PointMeshQuery, EqualsLinearScan) {
  const auto m = orthosim::test::make_bumpy_sphere(25.0, 48, 30);
  for (int leaf : {1, 4, 8}) {
    const PointMeshQuery q(m, {}, {leaf});
    EXPECT_EQ(q.triangle_count(), m.triangle_count());
    auto rng = orthosim::make_stream_rng(5, static_cast<std::uint64_t>(leaf));
    for (int i = 0; i < 400; ++i) {
      // Near the surface (the ICP case), inside, and far away.
      const double scale = (i % 3 == 0) ? 15.0 : (i % 3 == 1 ? 30.0 : 200.0);
      const Vector3d p = random_point(rng, scale);
      const MeshPointResult a = q.closest_point(p);
      const MeshPointResult b = linear_scan(m, p);
      EXPECT_DOUBLE_EQ(a.squared_distance, b.squared_distance);
      EXPECT_LT((a.point - b.point).norm(), 1e-9);
      EXPECT_GE(a.triangle, 0);
      // The reported triangle really holds the point at that distance.
      const auto t = static_cast<std::size_t>(a.triangle);
      const auto r = orthosim::geometry::closest_point_on_triangle(p, m.corner(t, 0), m.corner(t, 1), m.corner(t, 2));
      EXPECT_DOUBLE_EQ(r.squared_distance, a.squared_distance);
    }
  }
}

// Every node carries a coin (centroid, mean normal, radius, thickness) around its patch; a node
// whose coin is farther than the best so far is not opened. Points 1–8 mm off a bumpy sphere
// (the perturbed starts of ICP: the coins decide which nodes open) and around a closed box
// (nodes whose mean normal vanishes: the coin becomes a ball) must still get the linear scan's
// answer, for small and big leaves.
TEST(PointMeshQuery, NodeCoinsKeepTheSearchExactOffTheSurface) {
  const auto sphere = orthosim::test::make_bumpy_sphere(25.0, 48, 30);
  orthosim::mesh::TriangleMesh box;
  box.vertices = {{0, 0, 0}, {4, 0, 0}, {4, 3, 0}, {0, 3, 0}, {0, 0, 2}, {4, 0, 2}, {4, 3, 2}, {0, 3, 2}};
  box.triangles = {{0, 2, 1}, {0, 3, 2}, {4, 5, 6}, {4, 6, 7}, {0, 1, 5}, {0, 5, 4},
                   {1, 2, 6}, {1, 6, 5}, {2, 3, 7}, {2, 7, 6}, {3, 0, 4}, {3, 4, 7}};
  for (int leaf : {2, 8, 32, 128}) {
    const PointMeshQuery qs(sphere, {}, {leaf});
    const PointMeshQuery qb(box, {}, {leaf});
    auto rng = orthosim::make_stream_rng(11, static_cast<std::uint64_t>(leaf));
    for (int i = 0; i < 300; ++i) {
      const Vector3d dir = random_point(rng, 1.0).normalized();
      const double off = 1.0 + 7.0 * std::abs(orthosim::standard_normal(rng)) / 2.0;
      const Vector3d p = dir * (25.0 + (i % 2 == 0 ? off : -off));
      const MeshPointResult a = qs.closest_point(p);
      const MeshPointResult b = linear_scan(sphere, p);
      EXPECT_DOUBLE_EQ(a.squared_distance, b.squared_distance) << "leaf " << leaf << " point " << i;
      const Vector3d pb = Vector3d(2, 1.5, 1) + random_point(rng, 2.0);
      const MeshPointResult c = qb.closest_point(pb);
      const MeshPointResult d = linear_scan(box, pb);
      EXPECT_DOUBLE_EQ(c.squared_distance, d.squared_distance) << "leaf " << leaf << " box point " << i;
    }
  }
}

// Far from the origin the rounding of the bounds' own arithmetic and of the grid entries'
// float balls grows with the coordinates, and so must the slack. Points 0.02–1 mm off a bumpy
// sphere 1.5 m from the origin, many of them projecting near shared edges where a neighbour is
// only µm farther, must get the linear scan's distance through the hierarchy and the grid.
// (A float coin measured about the unrounded centre, as GCC 12 at -O3 compiled a plain float
// round trip, failed it: core/float_rounding.hpp, docs/registration.md.)
TEST(PointMeshQuery, BoundsStayExactFarFromTheOrigin) {
  auto m = orthosim::test::make_bumpy_sphere(25.0, 48, 30);
  const Vector3d shift(1200.0, -800.0, 600.0);
  for (auto& v : m.vertices) v += shift;
  const PointMeshQuery q(m);
  auto rng = orthosim::make_stream_rng(17, 0);
  for (int i = 0; i < 3000; ++i) {
    const Vector3d p = shift + random_point(rng, 1.0).normalized() * (25.0 + (i % 2 ? 1.0 : -1.0) *
                                                                               (0.02 + 0.5 * std::abs(orthosim::standard_normal(rng))));
    const MeshPointResult b = linear_scan(m, p);
    EXPECT_DOUBLE_EQ(q.closest_point(p).squared_distance, b.squared_distance) << "point " << i;
    EXPECT_DOUBLE_EQ(q.closest_point_near(p).squared_distance, b.squared_distance) << "point " << i;
  }
}

// The search bounds children and slots in single precision, grown by a margin that must cover
// every rounding (WideNode). Points at the corners, edge midpoints and centroids of triangles
// and 1e-7 to 1e-2 mm off them, where a neighbour is as close or only ulps farther, must get the
// linear scan's distance to the bit; and so must points on either side of the distance from
// the box centre beyond which the search goes back to double precision, 2·(E + 10) mm (∞-norm,
// E the half diagonal).
TEST(PointMeshQuery, SinglePrecisionBoundsStayExactAtEdgesAndAtTheirReach) {
  const auto m = orthosim::test::make_bumpy_sphere(25.0, 48, 30, Vector3d(40.0, -25.0, 310.0));
  const PointMeshQuery q(m);
  for (std::size_t t = 0; t < m.triangle_count(); t += 7) {
    const Vector3d a = m.corner(t, 0), b = m.corner(t, 1), c = m.corner(t, 2);
    const Vector3d n = (b - a).cross(c - a).normalized();
    for (const Vector3d& x : {a, b, c, Vector3d((a + b) / 2), Vector3d((b + c) / 2), Vector3d((a + b + c) / 3)}) {
      for (double off : {0.0, 1e-7, -1e-7, 1e-4, -1e-4, 1e-2, -1e-2}) {
        const Vector3d p = x + off * n;
        EXPECT_EQ(q.closest_point(p).squared_distance, linear_scan(m, p).squared_distance) << t << " " << off;
      }
    }
  }
  Vector3d lo = m.vertices.front(), hi = lo;
  for (const auto& v : m.vertices) {
    lo = lo.cwiseMin(v);
    hi = hi.cwiseMax(v);
  }
  const Vector3d centre = (lo + hi) / 2;
  const double reach = 2.0 * ((hi - lo).norm() / 2 + 10.0);
  for (double f : {0.5, 0.999, 1.001, 2.0}) {
    for (const Vector3d& dir : {Vector3d(1, 0, 0), Vector3d(0, -1, 0), Vector3d(0, 0.6, 1), Vector3d(1, 1, 1)}) {
      const Vector3d p = centre + f * reach * dir / dir.cwiseAbs().maxCoeff();
      EXPECT_EQ(q.closest_point(p).squared_distance, linear_scan(m, p).squared_distance) << f;
    }
  }
}

// The leaf screen's corner terms hold only at corners of at most 90° (SlotQuad). Separate
// obtuse triangles (apex 106° to 174°, every corner order), each queried in the middle of its
// apex's normal cone, in its plane and off it, with a small decoy triangle 1.15 times as far
// behind the query: a bound that overstated the distance at the apex by more than 15 % (the
// corner terms taken at the obtuse corner overstate it by up to 40 %) would let the decoy win.
TEST(PointMeshQuery, PrismBoundsStayExactAtObtuseCorners) {
  orthosim::mesh::TriangleMesh m;
  auto rng = orthosim::make_stream_rng(12, 0);
  std::vector<Vector3d> queries;
  std::vector<std::int32_t> expected;
  auto add = [&](const Vector3d& a, const Vector3d& b, const Vector3d& c) {
    const auto v = static_cast<std::int32_t>(m.vertices.size());
    m.vertices.insert(m.vertices.end(), {a, b, c});
    m.triangles.push_back({v, v + 1, v + 2});
  };
  int group = 0;
  for (double half_base : {1.0, 2.0}) {
    for (double height : {0.05, 0.2, 0.7}) {
      for (double s : {0.05, 0.3, 2.0}) {
        for (double h : {0.0, 0.1, 1.0}) {
          const Eigen::Matrix3d r =
              Eigen::Quaterniond(Eigen::Vector4d(random_point(rng, 1.0).homogeneous()).normalized()).toRotationMatrix();
          const Vector3d apex(20.0 * (group % 6), 20.0 * ((group / 6) % 6), 20.0 * (group / 36));
          const Vector3d left = apex + r * Vector3d(-half_base, height, 0);
          const Vector3d right = apex + r * Vector3d(half_base, height, 0);
          const std::int32_t t = static_cast<std::int32_t>(m.triangle_count());
          // The obtuse corner first, second or third.
          if (group % 3 == 0) add(apex, left, right);
          if (group % 3 == 1) add(left, right, apex);
          if (group % 3 == 2) add(right, apex, left);
          const Vector3d n = r * Vector3d(0, 0, 1);
          const Vector3d query = apex + r * Vector3d(0, -s, 0) + h * n;
          const Vector3d away = (query - apex).normalized();
          const Vector3d centre = query + 1.15 * (query - apex).norm() * away;
          const Vector3d u = away.unitOrthogonal(), w = away.cross(u);
          const double size = 0.2 * (query - apex).norm();
          add(centre + size * u, centre - 0.5 * size * u + size * w, centre - 0.5 * size * u - size * w);
          queries.push_back(query);
          expected.push_back(t);
          ++group;
        }
      }
    }
  }
  const PointMeshQuery q(m, {}, {.leaf_size = 4});
  for (std::size_t i = 0; i < queries.size(); ++i) {
    const MeshPointResult a = q.closest_point(queries[i]);
    ASSERT_EQ(a.triangle, expected[i]) << i;
    EXPECT_EQ(a.squared_distance, linear_scan(m, queries[i]).squared_distance) << i;
  }
}

TEST(PointMeshQuery, HintsDoNotChangeTheAnswer) {
  const auto m = orthosim::test::make_bumpy_sphere(25.0, 40, 24);
  const PointMeshQuery q(m);
  auto rng = orthosim::make_stream_rng(6, 0);
  for (int i = 0; i < 300; ++i) {
    const Vector3d p = random_point(rng, 25.0);
    const MeshPointResult plain = q.closest_point(p);
    for (std::int32_t hint : {-1, 0, plain.triangle, static_cast<std::int32_t>(i % m.triangle_count()), 1 << 30}) {
      const MeshPointResult h = q.closest_point(p, hint);
      // The same triangle and bits, not just the same distance: ties go to the lower slot
      // whatever the search order.
      EXPECT_EQ(h.squared_distance, plain.squared_distance);
      EXPECT_EQ(h.triangle, plain.triangle);
      EXPECT_EQ(h.point, plain.point);
    }
  }
}

TEST(PointMeshQuery, RegionOfInterestSubset) {
  const auto m = orthosim::test::make_bumpy_sphere(25.0, 40, 24);
  std::vector<std::int32_t> upper;
  for (std::size_t t = 0; t < m.triangle_count(); ++t) {
    if (m.corner(t, 0).z() > 5.0) upper.push_back(static_cast<std::int32_t>(t));
  }
  const PointMeshQuery q(m, upper);
  EXPECT_EQ(q.triangle_count(), upper.size());
  EXPECT_TRUE(q.contains_triangle(upper.front()));
  auto rng = orthosim::make_stream_rng(7, 0);
  for (int i = 0; i < 200; ++i) {
    const Vector3d p = random_point(rng, 30.0);
    const MeshPointResult a = q.closest_point(p);
    const MeshPointResult b = linear_scan(m, p, &upper);
    EXPECT_DOUBLE_EQ(a.squared_distance, b.squared_distance);
    EXPECT_TRUE(q.contains_triangle(a.triangle));
  }
}

TEST(PointMeshQuery, RefusesBadInput) {
  orthosim::mesh::TriangleMesh empty;
  EXPECT_THROW(PointMeshQuery(empty, {}, {}, "empty.stl"), orthosim::InputError);
  auto m = orthosim::test::make_bumpy_sphere(10.0, 8, 6);
  const std::vector<std::int32_t> bad = {0, 100000};
  EXPECT_THROW(PointMeshQuery(m, bad), orthosim::InputError);
  m.vertices[3].x() = std::numeric_limits<double>::quiet_NaN();
  try {
    PointMeshQuery q(m, {}, {}, "nan.stl");
    FAIL();
  } catch (const orthosim::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("nan.stl: triangle"), std::string::npos);
  }
}

}  // namespace

namespace {
TEST(PointMeshQuery, NeighbourhoodCacheIsExact) {
  const auto m = orthosim::test::make_bumpy_sphere(25.0, 64, 40);
  const PointMeshQuery q(m);
  auto rng = orthosim::make_stream_rng(8, 0);
  for (double step : {0.01, 0.3, 3.0}) {
    orthosim::spatial::NeighbourhoodCache cache;
    Vector3d p = random_point(rng, 15.0);
    for (int i = 0; i < 300; ++i) {
      p += step * random_point(rng, 1.0);  // a random walk: sometimes inside the cache, sometimes not
      const MeshPointResult a = q.closest_point(p, cache, 0.5);
      const MeshPointResult b = linear_scan(m, p);
      EXPECT_DOUBLE_EQ(a.squared_distance, b.squared_distance) << step << " " << i;
    }
  }
}

TEST(PointMeshQuery, NeighbourhoodCacheKeepsItsListWhileThePointTravels) {
  // As in ICP's perturbed starts: a point settles at A, goes far away (the first pass of the
  // next start) and comes back near A. The list built at A stays put while the point travels,
  // and every answer near A, from the list or not, is the hierarchy's to the bit, up to and
  // beyond the edge of what the list can answer (a point that moved s from A is answered from
  // it only when its distance d satisfies d + s ≤ the list's radius).
  const auto m = orthosim::test::make_bumpy_sphere(25.0, 64, 40);
  const PointMeshQuery q(m);
  auto rng = orthosim::make_stream_rng(9, 0);
  const double margin = 0.5;
  int compared = 0;
  for (int trial = 0; trial < 40; ++trial) {
    const Vector3d dir = random_point(rng, 1.0).normalized();
    const Vector3d a = dir * (25.0 + 0.3 * std::uniform_real_distribution<double>(-1.0, 1.0)(rng));
    orthosim::spatial::NeighbourhoodCache cache;
    (void)q.closest_point(a, cache, margin);
    (void)q.closest_point(a + Vector3d(1e-4, 0, 0), cache, margin);  // settled: the list is built here
    ASSERT_GE(cache.radius, 0.0);
    const Vector3d centre = cache.centre;
    for (int k = 0; k < 30; ++k) {
      const Vector3d far = a + 6.0 * random_point(rng, 1.0).normalized();
      const MeshPointResult f = q.closest_point(far, cache, margin);
      EXPECT_EQ(f.squared_distance, q.closest_point(far).squared_distance);
      EXPECT_EQ(cache.centre, centre) << "a point passing through keeps its list";
      const Vector3d back = a + (5.0 * margin * k / 29.0) * random_point(rng, 1.0).normalized();
      const MeshPointResult r = q.closest_point(back, cache, margin);
      const MeshPointResult h = q.closest_point(back);
      EXPECT_EQ(r.triangle, h.triangle) << trial << " " << k;
      EXPECT_EQ(r.point, h.point) << trial << " " << k;
      EXPECT_EQ(r.squared_distance, h.squared_distance) << trial << " " << k;
      EXPECT_EQ(r.squared_distance, linear_scan(m, back).squared_distance);
      ++compared;
    }
  }
  EXPECT_EQ(compared, 40 * 30);
}

TEST(PointMeshQuery, NeighbourhoodCacheKeepsNoListFarFromTheSurface) {
  // Settled 15 mm off a finely tessellated sphere of 25 mm, the list would be a shell of about
  // 200 triangles: none is kept, and the answers are still the hierarchy's.
  const auto m = orthosim::test::make_bumpy_sphere(25.0, 256, 192);
  const PointMeshQuery q(m);
  orthosim::spatial::NeighbourhoodCache cache;
  const Vector3d far(40.0, 0.0, 0.0);  // on the equator, away from the poles' slivers
  for (int i = 0; i < 4; ++i) {
    const Vector3d p = far + Vector3d(0, 1e-3 * i, 0);
    EXPECT_EQ(q.closest_point(p, cache, 0.5).squared_distance, q.closest_point(p).squared_distance);
  }
  EXPECT_LT(cache.radius, 0.0);
  EXPECT_TRUE(cache.entries.empty());
  // Near the surface the same cache keeps a short list.
  const Vector3d near(25.3, 0.0, 0.0);
  for (int i = 0; i < 3; ++i) {
    const Vector3d p = near + Vector3d(0, 1e-3 * i, 0);
    EXPECT_EQ(q.closest_point(p, cache, 0.5).squared_distance, q.closest_point(p).squared_distance);
  }
  EXPECT_GE(cache.radius, 0.0);
  EXPECT_FALSE(cache.entries.empty());
  EXPECT_LE(cache.entries.size(), orthosim::spatial::NeighbourhoodCache::kMaxEntries);
}
}  // namespace
