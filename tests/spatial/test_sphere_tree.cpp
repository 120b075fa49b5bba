// The eq. 5-1 bounding-sphere hierarchy: structure, enclosure, radial intervals, nearest query.
#include <gtest/gtest.h>

#include <cstring>
#include <random>

#include <tbb/global_control.h>

#include "../collision/test_meshes.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/geometry/bounding_sphere.hpp"
#include "orthosim/geometry/closest_point_triangle.hpp"
#include "orthosim/spatial/sphere_tree.hpp"

namespace orthosim::spatial {
namespace {

using V = Eigen::Vector3d;

/// Checks every structural invariant; returns the triangle indices found in leaves.
void check_structure(const SphereTree& tree, const mesh::TriangleMesh& m, std::size_t max_children) {
  const auto& nodes = tree.nodes();
  std::vector<int> parent_count(nodes.size(), 0);
  std::vector<int> leaf_of_triangle(m.triangle_count(), 0);
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    const SphereNode& n = nodes[i];
    const V c = n.centre_d();
    if (n.is_leaf()) {
      ASSERT_LT(n.first, m.triangle_count());
      ++leaf_of_triangle[n.first];
      for (int k = 0; k < 3; ++k) {
        const V& p = m.corner(n.first, k);
        EXPECT_LE((p - c).norm(), n.radius) << "leaf " << i;
      }
      continue;
    }
    if (max_children) {
      EXPECT_LE(n.count, max_children);
    }
    EXPECT_GE(n.count, 2u);
    ASSERT_LE(n.first + n.count, nodes.size());
    EXPECT_GT(n.first, i);  // children after their parent
    for (std::uint32_t k = n.first; k < n.first + n.count; ++k) {
      ++parent_count[k];
      const SphereNode& ch = nodes[k];
      EXPECT_LE((ch.centre_d() - c).norm() + ch.radius, n.radius * (1 + 1e-6) + 1e-6) << "node " << i;
      EXPECT_LE(n.r_min, ch.r_min);
      EXPECT_GE(n.r_max, ch.r_max);
    }
  }
  EXPECT_EQ(parent_count[0], 0);
  for (std::size_t i = 1; i < nodes.size(); ++i) EXPECT_EQ(parent_count[i], 1) << i;
  for (int c : leaf_of_triangle) EXPECT_EQ(c, 1);
}

TEST(SphereTree, StructureAndEnclosureOnASphere) {
  const auto m = test::icosphere(V(1, 2, 3), 30.0, 4);  // 5120 triangles
  for (std::size_t k : {std::size_t{0}, std::size_t{2}, std::size_t{4}, std::size_t{8}}) {
    SphereTreeOptions o;
    o.max_children = k;
    const auto tree = SphereTree::build(m, o);
    check_structure(tree, m, k);
    EXPECT_EQ(tree.leaf_count(), m.triangle_count());
    const auto& levels = tree.nodes_per_level();
    ASSERT_GE(levels.size(), 2u);
    EXPECT_EQ(levels.front(), m.triangle_count());
    EXPECT_EQ(levels.back(), 1u);
    for (std::size_t i = 1; i < levels.size(); ++i) EXPECT_LT(levels[i], levels[i - 1]);
    // Budget of the issue (≤ 48 bytes per facet) for the default fan-out and the flat groups;
    // narrower splits need more inner nodes per facet (k = 2: ~2 nodes per facet, k = 4: 1.37
    // on this sphere, 56 bytes with the 8-byte slabs) and exceed it by design.
    if (k == 0 || k >= 8) {
      EXPECT_LE(tree.memory_bytes(), 48 * m.triangle_count()) << "k = " << k;
    }
    if (k == 0) {
      EXPECT_EQ(tree.intermediate_count(), 0u);
    }
  }
}

TEST(SphereTree, Level1GroupsRespectTheMergingDistance) {
  // Every level-1 group gathers leaves within d0 of its seed (eq. 5-1, i = 0), so the leaf
  // centres under a level-1 node are within 2·d0 of each other — with or without splitting.
  const auto m = test::icosphere(V::Zero(), 40.0, 4);
  for (std::size_t k : {std::size_t{0}, std::size_t{8}}) {
    SphereTreeOptions o;
    o.max_children = k;
    o.d0_mm = 5.0;
    const auto tree = SphereTree::build(m, o);
    const auto& nodes = tree.nodes();
    std::size_t level1 = 0;
    for (std::size_t i = 0; i < nodes.size(); ++i) {
      if (tree.level(i) != 1 || tree.is_intermediate(i)) continue;
      ++level1;
      std::vector<V> leaves;
      std::vector<std::uint32_t> todo{static_cast<std::uint32_t>(i)};
      while (!todo.empty()) {
        const auto& n = nodes[todo.back()];
        todo.pop_back();
        if (n.is_leaf()) {
          leaves.push_back(n.centre_d());
        } else {
          for (std::uint32_t c = n.first; c < n.first + n.count; ++c) todo.push_back(c);
        }
      }
      for (const V& a : leaves)
        for (const V& b : leaves) EXPECT_LE((a - b).norm(), 2 * o.d0_mm + 1e-4);
    }
    // Level 1 holds the merged groups and the leaves that stayed alone.
    EXPECT_GT(level1, 0u);
    EXPECT_LE(level1, tree.nodes_per_level()[1]);
  }
  SphereTreeOptions o;
  o.max_children = 0;
  o.d0_mm = 5.0;
  const auto tree = SphereTree::build(m, o);
  // Larger d0, fewer levels (eq. 5-1 doubles d at every level).
  o.d0_mm = 20.0;
  EXPECT_LE(SphereTree::build(m, o).nodes_per_level().size(), tree.nodes_per_level().size());
}

TEST(SphereTree, Level1CountEqualsTheGreedyGatherByBruteForce) {
  // eq. 5-1 at level 0 by brute force, seeds in triangle order: the number of level-1 nodes
  // (groups and lone leaves) must be the tree's. d0 = 5 mm uses cells of d0; d0 = 0.5 mm asks
  // for more cells than leaves, so the grid coarsens its cells — the count must not change.
  const auto m = test::icosphere(V(3, -2, 1), 40.0, 4);
  std::vector<V> centres;
  for (std::size_t t = 0; t < m.triangle_count(); ++t)
    centres.push_back(geometry::smallest_enclosing_sphere(m.corner(t, 0), m.corner(t, 1), m.corner(t, 2)).centre);
  for (double d0 : {5.0, 0.5}) {
    std::vector<char> merged(centres.size(), 0);
    std::size_t groups = 0;
    for (std::size_t s = 0; s < centres.size(); ++s) {
      if (merged[s]) continue;
      ++groups;
      for (std::size_t q = 0; q < centres.size(); ++q)
        if (!merged[q] && (centres[q] - centres[s]).squaredNorm() <= d0 * d0) merged[q] = 1;
    }
    SphereTreeOptions o;
    o.d0_mm = d0;
    const auto tree = SphereTree::build(m, o);
    EXPECT_EQ(tree.nodes_per_level().at(1), groups) << "d0 = " << d0;
    check_structure(tree, m, o.max_children);
  }
}

TEST(SphereTree, SameTreeWhateverTheThreadCount) {
  std::mt19937_64 rng(3);
  const auto m = test::lumpy_sphere(rng, V(0, 0, 0), 30, 5, 2.0);
  SphereTreeOptions o;
  o.radial_centre = V(1, 1, 1);
  auto build_with = [&](int threads) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(threads));
    return SphereTree::build(m, o);
  };
  const auto one = build_with(1), two = build_with(2);
  ASSERT_EQ(one.nodes().size(), two.nodes().size());
  EXPECT_EQ(0, std::memcmp(one.nodes().data(), two.nodes().data(), one.nodes().size() * sizeof(SphereNode)));
  EXPECT_EQ(one.depth(), two.depth());
}

TEST(SphereTree, RadialIntervalsBoundEveryPoint) {
  std::mt19937_64 rng(5);
  const auto m = test::lumpy_sphere(rng, V(0, 0, 0), 20, 3, 2.0);
  const V centre(3, -1, 2);
  SphereTreeOptions o;
  o.radial_centre = centre;
  const auto tree = SphereTree::build(m, o);
  ASSERT_TRUE(tree.has_radial_intervals());
  std::uniform_real_distribution<double> u(0, 1);
  for (const auto& n : tree.nodes()) {
    if (!n.is_leaf()) continue;
    for (int s = 0; s < 20; ++s) {
      double a = u(rng), b = u(rng);
      if (a + b > 1) a = 1 - a, b = 1 - b;
      const V p = m.corner(n.first, 0) + a * (m.corner(n.first, 1) - m.corner(n.first, 0)) +
                  b * (m.corner(n.first, 2) - m.corner(n.first, 0));
      const double r = (p - centre).norm();
      EXPECT_LE(n.r_min, r + 1e-9);
      EXPECT_GE(n.r_max, r - 1e-9);
    }
  }
  // Without a centre the interval never prunes.
  const auto plain = SphereTree::build(m);
  EXPECT_EQ(plain.root().r_min, 0.0f);
  EXPECT_TRUE(std::isinf(plain.root().r_max));
}

TEST(SphereTree, NearestTriangleEqualsBruteForce) {
  std::mt19937_64 rng(9);
  const auto m = test::lumpy_sphere(rng, V(0, 0, 0), 15, 3, 1.5);
  for (bool radial : {false, true}) {
    SphereTreeOptions o;
    if (radial) o.radial_centre = V(1, 1, 1);
    const auto tree = SphereTree::build(m, o);
    std::uniform_real_distribution<double> u(-30, 30);
    for (int q = 0; q < 300; ++q) {
      const V p(u(rng), u(rng), u(rng));
      double brute = 1e300;
      for (std::size_t t = 0; t < m.triangle_count(); ++t)
        brute = std::min(brute, geometry::closest_point_on_triangle(p, m.corner(t, 0), m.corner(t, 1), m.corner(t, 2))
                                    .squared_distance);
      const auto r = nearest_triangle(tree, m, p);
      ASSERT_GE(r.triangle, 0);
      EXPECT_NEAR(r.distance, std::sqrt(brute), 1e-9);
      // A bound below the true distance finds nothing.
      EXPECT_LT(nearest_triangle(tree, m, p, std::sqrt(brute) * 0.99).triangle, 0);
    }
  }
}

// Every node's slab (NodeCoin) holds every corner of its subtree, exactly as decoded: the
// collision broad phase prunes by it, so a corner outside would lose a contact. The stored
// normal is just short of unit length (|n| ≤ 1 is what makes |n·(x − y)| a distance bound),
// a leaf's slab is its triangle's plane (thin), and the caps of a sphere are far thinner than
// their spheres (what the slabs are for). A degenerate triangle gets the ball.
TEST(SphereTree, SlabsHoldEveryCornerOfTheirSubtree) {
  std::mt19937_64 rng(31);
  auto lumpy = test::lumpy_sphere(rng, V(3, -2, 1), 12, 3, 0.7);
  lumpy.triangles.push_back({0, 0, 1});  // degenerate: zero area
  for (const auto* m : {&lumpy}) {
    for (std::size_t k : {std::size_t{0}, std::size_t{4}, std::size_t{8}}) {
      SphereTreeOptions o;
      o.max_children = k;
      o.d0_mm = 2.0;
      const auto tree = SphereTree::build(*m, o);
      const auto& nodes = tree.nodes();
      double inner_ratio_sum = 0;
      int inner = 0;
      for (std::size_t i = 0; i < nodes.size(); ++i) {
        const SphereNode& nd = nodes[i];
        const NodeCoin& coin = tree.coin(i);
        const V n = SphereTree::coin_normal(coin);
        const double t = SphereTree::coin_thickness(coin, nd);
        const bool ball = n.isZero(0.0);
        if (ball) {
          EXPECT_GE(t, nd.radius) << i;
        } else {
          EXPECT_LE(n.norm(), 1.0) << i;
          EXPECT_GE(n.norm(), 1.0 - 3e-4) << i;
        }
        std::vector<std::uint32_t> todo{static_cast<std::uint32_t>(i)};
        while (!todo.empty()) {
          const SphereNode& x = nodes[todo.back()];
          todo.pop_back();
          if (!x.is_leaf()) {
            for (std::uint32_t c = x.first; c < x.first + x.count; ++c) todo.push_back(c);
            continue;
          }
          for (int v = 0; v < 3; ++v) {
            const V d = m->corner(x.first, v) - nd.centre_d();
            EXPECT_LE(std::abs(n.dot(d)), t) << "node " << i;
          }
        }
        if (nd.is_leaf()) {
          if (nd.first + 1 == m->triangle_count()) {
            EXPECT_TRUE(ball) << "the degenerate triangle";
          } else {
            EXPECT_LT(t, 1e-3 * nd.radius + 1e-6) << "leaf " << i;
          }
        } else if (!ball) {
          inner_ratio_sum += t / nd.radius;
          ++inner;
        }
      }
      ASSERT_GT(inner, 0);
      EXPECT_LT(inner_ratio_sum / inner, 0.5) << "k = " << k;
    }
  }
}

TEST(SphereTree, BadInputIsAnInputError) {
  mesh::TriangleMesh empty;
  EXPECT_THROW(SphereTree::build(empty), InputError);
  auto m = test::icosphere(V::Zero(), 1, 0);
  SphereTreeOptions o;
  o.d0_mm = 0;
  EXPECT_THROW(SphereTree::build(m, o), InputError);
  m.triangles[0][1] = 999;
  EXPECT_THROW(SphereTree::build(m), InputError);
  m = test::icosphere(V::Zero(), 1, 0);
  m.vertices[0].x() = std::nan("");
  EXPECT_THROW(SphereTree::build(m), InputError);
}

}  // namespace
}  // namespace orthosim::spatial
