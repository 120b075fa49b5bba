// The candidate grid behind PointMeshQuery::closest_point_near: the same closest distance as a
// linear scan over every triangle — for points near the surface (inside the grid's band, the
// ICP case), inside, outside and far away (the hierarchy fallback), for several cell sizes and
// bands, on a region of interest, on a flat surface full of exact ties, on cell boundaries, and
// when many threads trigger the lazy build at once; and every path (hierarchy, grid before and
// after a cell's list is built, neighbourhood cache) gives the same bits, ties included.
#include <gtest/gtest.h>

#include <tbb/parallel_for.h>

#include <atomic>
#include <cmath>

#include "orthosim/core/random.hpp"
#include "orthosim/spatial/point_mesh_query.hpp"
#include "spatial/analytic_surfaces.hpp"

using Eigen::Vector3d;
using orthosim::spatial::MeshPointResult;
using orthosim::spatial::PointMeshQuery;
using orthosim::spatial::PointMeshQueryOptions;

namespace {

double scan_distance2(const orthosim::mesh::TriangleMesh& m, const Vector3d& p,
                      const std::vector<std::int32_t>* subset = nullptr) {
  double best = std::numeric_limits<double>::infinity();
  auto consider = [&](std::size_t t) {
    best = std::min(best, orthosim::geometry::closest_point_on_triangle(p, m.corner(t, 0), m.corner(t, 1), m.corner(t, 2))
                              .squared_distance);
  };
  if (subset) {
    for (auto t : *subset) consider(static_cast<std::size_t>(t));
  } else {
    for (std::size_t t = 0; t < m.triangle_count(); ++t) consider(t);
  }
  return best;
}

Vector3d gaussian(std::mt19937_64& rng, double sigma) {
  return sigma * Vector3d(orthosim::standard_normal(rng), orthosim::standard_normal(rng), orthosim::standard_normal(rng));
}

// The answer is exact and self-consistent: the reported triangle holds the reported point at
// the reported distance, and no triangle of the mesh is closer.
void expect_exact(const orthosim::mesh::TriangleMesh& m, const MeshPointResult& a, const Vector3d& p,
                  const std::vector<std::int32_t>* subset = nullptr) {
  ASSERT_GE(a.triangle, 0);
  EXPECT_EQ(a.squared_distance, scan_distance2(m, p, subset)) << p.transpose();
  const auto t = static_cast<std::size_t>(a.triangle);
  const auto r = orthosim::geometry::closest_point_on_triangle(p, m.corner(t, 0), m.corner(t, 1), m.corner(t, 2));
  EXPECT_EQ(r.squared_distance, a.squared_distance);
  EXPECT_EQ(r.point, a.point);
}

TEST(CandidateGrid, EqualsLinearScanNearAndFar) {
  const auto m = orthosim::test::make_bumpy_sphere(25.0, 56, 34);
  const PointMeshQuery plain(m);
  for (double cell : {0.0, 0.7, 3.0}) {
    for (double band : {0.0, 2.0, 6.0}) {
      PointMeshQueryOptions o;
      o.grid_cell_mm = cell;
      o.grid_band_mm = band;
      o.grid_list_on_visit = 1;  // every visited cell in the band gets its list
      const PointMeshQuery q(m, {}, o);
      EXPECT_EQ(q.grid_stats().listed_cells, 0u);  // lists are built on demand
      auto rng = orthosim::make_stream_rng(11, static_cast<std::uint64_t>(10 * cell + band));
      for (int i = 0; i < 600; ++i) {
        Vector3d p;
        if (i % 4 == 0) {
          p = gaussian(rng, 200.0);  // far away: outside the grid
        } else if (i % 4 == 1) {
          p = gaussian(rng, 8.0);  // deep inside the bone
        } else {
          // Near the surface: a surface point plus noise of the ICP's size and beyond.
          const Vector3d s = plain.closest_point(gaussian(rng, 30.0)).point;
          p = s + gaussian(rng, i % 4 == 2 ? 0.7 : 3.0);
        }
        expect_exact(m, q.closest_point_near(p), p);
        expect_exact(m, q.closest_point_near(p, static_cast<std::int32_t>(i) % 50), p);
      }
      const auto stats = q.grid_stats();
      if (band > 0) {
        EXPECT_GT(stats.listed_cells, 0u);
      }
      EXPECT_GE(stats.entries, stats.listed_cells);
    }
  }
}

TEST(CandidateGrid, SurfaceVerticesAndCellBoundaries) {
  const auto m = orthosim::test::make_bumpy_sphere(20.0, 40, 24);
  PointMeshQueryOptions o;
  o.grid_cell_mm = 1.0;
  const PointMeshQuery q(m, {}, o);
  for (const auto& v : m.vertices) {
    const MeshPointResult a = q.closest_point_near(v);
    EXPECT_EQ(a.squared_distance, 0.0);
    expect_exact(m, a, v);
  }
  // Points on the planes between cells, and on cell corners, near the surface. The grid's
  // origin is the triangles' lower bound less (band + cell) (point_mesh_query.cpp).
  Vector3d lo = m.vertices.front();
  for (const auto& v : m.vertices) lo = lo.cwiseMin(v);
  const Vector3d origin = lo - Vector3d::Constant(o.grid_band_mm + o.grid_cell_mm);
  const PointMeshQuery plain(m);
  auto rng = orthosim::make_stream_rng(12, 0);
  for (int i = 0; i < 400; ++i) {
    Vector3d p = plain.closest_point(gaussian(rng, 30.0)).point + gaussian(rng, 0.5);
    for (int k = 0; k <= i % 3; ++k) {
      p[k] = origin[k] + std::round(p[k] - origin[k]) * o.grid_cell_mm;
      if (i % 2) p[k] = std::nextafter(p[k], -1e9);  // just below the boundary
    }
    expect_exact(m, q.closest_point_near(p), p);
  }
}

TEST(CandidateGrid, RegionOfInterestSubset) {
  const auto m = orthosim::test::make_bumpy_sphere(25.0, 48, 30);
  std::vector<std::int32_t> upper;
  for (std::size_t t = 0; t < m.triangle_count(); ++t) {
    if (m.corner(t, 0).z() > 5.0) upper.push_back(static_cast<std::int32_t>(t));
  }
  const PointMeshQuery q(m, upper);
  auto rng = orthosim::make_stream_rng(13, 0);
  for (int i = 0; i < 500; ++i) {
    const Vector3d p = gaussian(rng, i % 2 ? 26.0 : 15.0);
    const MeshPointResult a = q.closest_point_near(p);
    EXPECT_TRUE(q.contains_triangle(a.triangle));
    expect_exact(m, a, p, &upper);
  }
}

TEST(CandidateGrid, FlatSurfaceWithTies) {
  // A plane: every point's distance is |z| exactly, and points above shared edges and
  // vertices have several equally close triangles.
  const auto m = orthosim::test::make_height_field([](double, double) { return 0.0; }, -10, 10, -10, 10, 20);
  PointMeshQueryOptions o;
  o.grid_cell_mm = 0.8;
  const PointMeshQuery q(m, {}, o);
  auto rng = orthosim::make_stream_rng(14, 0);
  for (int i = 0; i < 500; ++i) {
    Vector3d p(-9.5 + 19.0 * orthosim::uniform01(rng), -9.5 + 19.0 * orthosim::uniform01(rng),
               1.5 * orthosim::standard_normal(rng));
    if (i % 3 == 0) {
      p.x() = std::round(p.x());  // above a shared edge
    }
    if (i % 5 == 0) {
      p.y() = std::round(p.y());  // above a vertex when both
    }
    const MeshPointResult a = q.closest_point_near(p);
    EXPECT_NEAR(a.squared_distance, p.z() * p.z(), 1e-12);
    expect_exact(m, a, p);
  }
}

TEST(CandidateGrid, HintOnlyBoundsTheScan) {
  // In a listed cell the hint's distance only prunes the list: the answer — triangle, point and
  // feature to the last bit, ties between equally close triangles included — is the one
  // without a hint, for good hints (a neighbour), poor ones (far away) and invalid ones.
  const auto m = orthosim::test::make_height_field([](double x, double y) { return 0.1 * std::round(x) + 0.05 * y * y; },
                                                   -8, 8, -8, 8, 16);
  PointMeshQueryOptions o;
  o.grid_band_mm = 3.0;  // every point below is in a listed cell
  const PointMeshQuery q(m, {}, o);
  auto rng = orthosim::make_stream_rng(18, 0);
  const auto n = static_cast<std::int32_t>(m.triangle_count());
  for (int i = 0; i < 1500; ++i) {
    Vector3d p(-7 + 14.0 * orthosim::uniform01(rng), -7 + 14.0 * orthosim::uniform01(rng), 0.0);
    if (i % 4 == 0) p.x() = std::round(p.x());  // above shared edges: ties
    if (i % 8 == 0) p.y() = std::round(p.y());  // above shared vertices
    p.z() = 0.1 * std::round(p.x()) + 0.05 * p.y() * p.y() + 0.8 * orthosim::standard_normal(rng) / 3.0;
    const MeshPointResult plain = q.closest_point_near(p);
    const std::int32_t near_hint = plain.triangle;
    const std::int32_t far_hint = static_cast<std::int32_t>(orthosim::uniform01(rng) * n) % n;
    for (std::int32_t hint : {near_hint, far_hint, std::int32_t{-1}, n + 5}) {
      const MeshPointResult h = q.closest_point_near(p, hint);
      EXPECT_EQ(h.triangle, plain.triangle) << i << " hint " << hint;
      EXPECT_EQ(h.point, plain.point) << i;
      EXPECT_EQ(h.squared_distance, plain.squared_distance) << i;
      EXPECT_EQ(h.feature, plain.feature) << i;
    }
    expect_exact(m, plain, p);
  }
}

TEST(CandidateGrid, DegenerateTrianglesKeepTheBoundsExact) {
  // Zero-area triangles (collinear corners, a repeated corner) have no normal: their coin
  // bound falls back to the ball, which must still never exceed the true distance.
  auto m = orthosim::test::make_bumpy_sphere(20.0, 24, 16);
  const auto v0 = static_cast<std::int32_t>(m.vertices.size());
  m.vertices.push_back(Vector3d(30, 0, 0));
  m.vertices.push_back(Vector3d(32, 1, 0));
  m.vertices.push_back(Vector3d(34, 2, 0));  // collinear with the two before
  m.vertices.push_back(Vector3d(0, 30, 1));
  m.triangles.push_back({v0, v0 + 1, v0 + 2});
  m.triangles.push_back({v0 + 3, v0 + 3, v0});
  m.triangles.push_back({v0 + 3, v0 + 3, v0 + 3});
  const PointMeshQuery q(m);
  auto rng = orthosim::make_stream_rng(19, 0);
  for (int i = 0; i < 600; ++i) {
    const Vector3d p = (i % 2 ? Vector3d(32, 1, 0) : Vector3d(0, 30, 1)) + gaussian(rng, 2.0);
    expect_exact(m, q.closest_point(p), p);
    expect_exact(m, q.closest_point_near(p), p);
  }
}

TEST(CandidateGrid, CellGrowsToTheCellBudget) {
  const auto m = orthosim::test::make_bumpy_sphere(25.0, 24, 16);
  PointMeshQueryOptions o;
  o.grid_cell_mm = 0.1;
  o.grid_max_cells = 20000;
  const PointMeshQuery q(m, {}, o);
  const auto s = q.grid_stats();
  EXPECT_LE(s.cells, 20000u);
  EXPECT_GT(s.cell_mm, 0.1);
  auto rng = orthosim::make_stream_rng(15, 0);
  for (int i = 0; i < 200; ++i) {
    const Vector3d p = gaussian(rng, 25.0);
    expect_exact(m, q.closest_point_near(p), p);
  }
}

TEST(CandidateGrid, AnswersDoNotDependOnTheOrderOfQueries) {
  // Lists are built on demand; the answer (triangle and point to the last bit, ties included)
  // must not depend on which query built a cell — the condition for thread-count independence.
  const auto m = orthosim::test::make_height_field([](double x, double y) { return 0.1 * std::round(x) + 0.05 * y * y; },
                                                   -8, 8, -8, 8, 16);
  const PointMeshQuery forward(m), backward(m);
  std::vector<Vector3d> pts;
  auto rng = orthosim::make_stream_rng(17, 0);
  for (int i = 0; i < 1500; ++i) {
    Vector3d p(-7.5 + 15.0 * orthosim::uniform01(rng), -7.5 + 15.0 * orthosim::uniform01(rng), 1.2 * orthosim::standard_normal(rng));
    if (i % 4 == 0) p.x() = std::round(p.x());  // above shared edges: ties
    pts.push_back(p);
  }
  std::vector<MeshPointResult> a(pts.size()), b(pts.size());
  for (std::size_t i = 0; i < pts.size(); ++i) a[i] = forward.closest_point_near(pts[i]);
  for (std::size_t i = pts.size(); i-- > 0;) b[i] = backward.closest_point_near(pts[i]);
  for (std::size_t i = 0; i < pts.size(); ++i) {
    EXPECT_EQ(a[i].triangle, b[i].triangle) << i;
    EXPECT_EQ(a[i].point, b[i].point) << i;
  }
}

TEST(CandidateGrid, EveryPathGivesTheSameBits) {
  // Ties are broken the same way everywhere (the lower slot among equal computed distances),
  // so the hierarchy with or without a hint, the neighbourhood cache and the grid — before a
  // cell's list exists and after — return the same triangle, point, distance and feature to
  // the last bit. That is what lets a cell's first queries go through the hierarchy while
  // another thread's query may be the one that builds the list. On a plane (exact ties above
  // every shared edge and vertex) and on a creased, curved height field.
  const orthosim::mesh::TriangleMesh meshes[2] = {
      orthosim::test::make_height_field([](double, double) { return 0.0; }, -8, 8, -8, 8, 16),
      orthosim::test::make_height_field([](double x, double y) { return 0.1 * std::round(x) + 0.05 * y * y; }, -8, 8,
                                        -8, 8, 16)};
  for (int k = 0; k < 2; ++k) {
    const auto& m = meshes[k];
    PointMeshQueryOptions eager, lazy;
    eager.grid_list_on_visit = 1;
    lazy.grid_list_on_visit = 3;
    const PointMeshQuery hierarchy(m), grid_eager(m, {}, eager), grid_lazy(m, {}, lazy);
    orthosim::spatial::NeighbourhoodCache cache;
    auto rng = orthosim::make_stream_rng(21, static_cast<std::uint64_t>(k));
    const auto n = static_cast<std::int32_t>(m.triangle_count());
    int ties = 0;
    for (int i = 0; i < 1500; ++i) {
      Vector3d p(-7 + 14.0 * orthosim::uniform01(rng), -7 + 14.0 * orthosim::uniform01(rng), 0.0);
      if (i % 3 == 0) p.x() = std::round(p.x());  // above shared edges (and the creases)
      if (i % 6 == 0) p.y() = std::round(p.y());  // above shared vertices
      p.z() = (k == 0 ? 0.0 : 0.1 * std::round(p.x()) + 0.05 * p.y() * p.y()) +
              (i % 2 ? 0.3 : 1.5) * orthosim::standard_normal(rng);
      const MeshPointResult reference = hierarchy.closest_point(p);
      expect_exact(m, reference, p);
      // How many triangles are exactly as close (to count the ties this test exercises).
      int equal = 0;
      for (std::size_t t = 0; t < m.triangle_count(); ++t) {
        equal += orthosim::geometry::closest_point_on_triangle(p, m.corner(t, 0), m.corner(t, 1), m.corner(t, 2))
                         .squared_distance == reference.squared_distance;
      }
      ties += equal > 1;
      const std::int32_t far_hint = static_cast<std::int32_t>(orthosim::uniform01(rng) * n) % n;
      std::vector<MeshPointResult> answers;
      // The lazy grid answers a cell's first two visits through the hierarchy and later ones
      // through its list: the four hints visit each point's cell four times.
      for (std::int32_t hint : {std::int32_t{-1}, reference.triangle, far_hint, (reference.triangle + 1) % n}) {
        answers.push_back(hierarchy.closest_point(p, hint));
        answers.push_back(grid_lazy.closest_point_near(p, hint));
        answers.push_back(grid_eager.closest_point_near(p, hint));
      }
      answers.push_back(hierarchy.closest_point(p, cache, 0.5));
      for (const MeshPointResult& a : answers) {
        EXPECT_EQ(a.triangle, reference.triangle) << k << " " << i;
        EXPECT_EQ(a.point, reference.point) << k << " " << i;
        EXPECT_EQ(a.squared_distance, reference.squared_distance) << k << " " << i;
        EXPECT_EQ(a.feature, reference.feature) << k << " " << i;
      }
    }
    EXPECT_GT(ties, k == 0 ? 300 : 20);  // the rule is exercised, not assumed
    EXPECT_GT(grid_lazy.grid_stats().listed_cells, 0u);
  }
}

TEST(CandidateGrid, ListsAreBuiltOnTheNthVisit) {
  const auto m = orthosim::test::make_bumpy_sphere(25.0, 40, 24);
  const PointMeshQuery plain(m);
  for (int n : {1, 2, 3, 5}) {
    PointMeshQueryOptions o;
    o.grid_list_on_visit = n;
    const PointMeshQuery q(m, {}, o);
    const Vector3d p = plain.closest_point(Vector3d(3, 4, 30)).point + Vector3d(0.1, -0.2, 0.3);
    for (int visit = 1; visit <= 6; ++visit) {
      expect_exact(m, q.closest_point_near(p), p);
      EXPECT_EQ(q.grid_stats().listed_cells, visit >= n ? 1u : 0u) << "n " << n << " visit " << visit;
    }
  }
  // 0 and negative values mean the first visit.
  PointMeshQueryOptions o;
  o.grid_list_on_visit = 0;
  const PointMeshQuery q(m, {}, o);
  const Vector3d p = plain.closest_point(Vector3d(0, 0, 30)).point;
  (void)q.closest_point_near(p);
  EXPECT_EQ(q.grid_stats().listed_cells, 1u);
}

TEST(CandidateGrid, ConcurrentFirstUseAndCopies) {
  const auto m = orthosim::test::make_bumpy_sphere(25.0, 64, 40);
  const PointMeshQuery q(m);
  std::vector<Vector3d> pts;
  auto rng = orthosim::make_stream_rng(16, 0);
  for (int i = 0; i < 2000; ++i) pts.push_back(gaussian(rng, 22.0));
  std::vector<double> d2(pts.size());
  // Many tasks reach the lazy build at the same time; all must see the one finished grid.
  tbb::parallel_for(std::size_t{0}, pts.size(), [&](std::size_t i) { d2[i] = q.closest_point_near(pts[i]).squared_distance; });
  const PointMeshQuery copy = q;  // shares the built grid
  for (std::size_t i = 0; i < pts.size(); ++i) {
    EXPECT_EQ(d2[i], scan_distance2(m, pts[i]));
    EXPECT_EQ(copy.closest_point_near(pts[i]).squared_distance, d2[i]);
  }
}

}  // namespace
