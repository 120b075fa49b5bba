#pragma once
// Private to spatial/ (not installed, not for callers): the data behind PointMeshQuery and the
// search strategies over it. One file per strategy:
//   mesh_index.cpp           building the layout: box hierarchy, coins, wide nodes, prisms
//   hierarchy_search.cpp     descent from the root (four-wide single precision, else double)
//   candidate_grid.cpp       per-cell candidate lists (closest_point_near)
//   neighbourhood_search.cpp per-point remembered neighbourhoods (NeighbourhoodCache)
// The choice among them is made in one place, PointMeshQuery::closest_point_tracked.
//
// Every path gives the same bits: among triangles at the same computed distance the one of the
// lowest slot (leaf order) wins (closer()), and each path considers every triangle that could
// win. So the answer (triangle, point, distance, feature) does not depend on the hint, on the
// path, on which query built a grid cell, or on the thread count.
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <span>
#include <string>
#include <vector>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include <Eigen/Core>

#include "orthosim/geometry/closest_point_triangle.hpp"
#include "orthosim/mesh/triangle_mesh.hpp"
#include "orthosim/spatial/point_mesh_query.hpp"

namespace orthosim::spatial::detail {

// Which of two triangles answers a query: the smaller computed squared distance, and among
// equal ones the lower slot. Every path (hierarchy, candidate grid, neighbourhood cache) picks
// by this rule from a candidate set that holds every triangle that could win, so all of them
// give the same triangle and the same bits, whatever the hint, the cache or the search order.
inline bool closer(double d2, std::int32_t slot, double best_d2, std::int32_t best_slot) {
  return d2 < best_d2 || (d2 == best_d2 && slot < best_slot);
}

// Makes slot's exact answer r the best when closer() says it wins; true when it did.
inline bool take_if_closer(const geometry::ClosestPointResult& r, std::int32_t slot, MeshPointResult& best,
                           std::int32_t& best_slot) {
  if (!closer(r.squared_distance, slot, best.squared_distance, best_slot)) return false;
  best.point = r.point;
  best.squared_distance = r.squared_distance;
  best.feature = r.feature;
  best_slot = slot;
  return true;
}

// a > b ? a : b, and max(x, 0) (0 for NaN), in one instruction where SSE2 has it: GCC 12
// compiles std::max on doubles in these loops into branches, and in a search their outcome
// is a coin toss for the branch predictor (cachegrind, far queries: more than half of the
// search's mispredicted branches once box_distance2 had lost its ternary). The same value
// either way.
inline double greater_of(double a, double b) {
#if defined(__SSE2__)
  return _mm_cvtsd_f64(_mm_max_sd(_mm_set_sd(a), _mm_set_sd(b)));
#else
  return a > b ? a : b;
#endif
}
inline double positive_part(double x) { return greater_of(x, 0.0); }

// Squared distance from p to the box [lo, hi] (0 inside). Without branches: which side of a
// box the point lies on is unpredictable (the ternary form of this line took 42 % of the
// search's mispredicted branches, cachegrind, far queries). At most one of below and above
// is positive, so the maximum is the same value as the ternary's.
inline double box_distance2(const double* lo, const double* hi, const Eigen::Vector3d& p) {
  double d2 = 0;
  for (int k = 0; k < 3; ++k) {
    const double d = positive_part(greater_of(lo[k] - p[k], p[k] - hi[k]));
    d2 += d * d;
  }
  return d2;
}

/// The hierarchy and the triangles in leaf (slot) order, built once; const and thread-safe
/// after construction (the candidate grid fills in lazily behind its own synchronisation).
/// The closest point on each candidate triangle is exact (geometry/closest_point_triangle.hpp,
/// the Voronoi-region method of Fig. 5-8A); every bound below only decides which triangles
/// get that test.
struct MeshIndex {
  /// Validates the input (InputError naming `source`) and builds every layout.
  MeshIndex(const mesh::TriangleMesh& mesh, std::span<const std::int32_t> triangles,
            const PointMeshQueryOptions& options, const std::string& source);
  MeshIndex(const MeshIndex&) = delete;
  MeshIndex& operator=(const MeshIndex&) = delete;

  struct Corners {
    Eigen::Vector3d a, b, c;
  };
  /// A cheap lower bound on the distance to a slot's triangle, tested before the exact
  /// Voronoi-region test (most candidates of a query are rejected by it). The triangle lies in
  /// the "coin" {s + α·n + w : w ⊥ n, |α| ≤ t, |w| ≤ r} (s its centroid, n its unit normal,
  /// r the largest corner distance from s, t the rounding-level thickness; both grown by the
  /// slack), so the distance from p to the coin, sqrt(max(0, |α_p| − t)² + max(0, |w_p| − r)²),
  /// never exceeds the distance to the triangle. A rejected triangle is strictly farther than
  /// the current best, so it could not have won: the answers (and, among equally close
  /// triangles, which one wins) are those of testing every candidate.
  struct alignas(64) SlotBound {
    double s[3];
    double n[3];  ///< zero for a degenerate triangle: the coin is then the ball of radius r
    double r, t;
  };
  /// A node of the box hierarchy with the coin of its triangles (see SlotBound). The coin
  /// sits in the cache line after the box: a search reads a child's box when its parent is
  /// opened and the child's coin when the child is popped. The search prefetches the coin
  /// with the box, and the two lines of an aligned 128-byte block often arrive together anyway
  /// (the L2's adjacent-line prefetch).
  struct alignas(128) Node {
    double lo[3];
    double hi[3];
    std::int32_t first;  ///< leaf: first slot; inner: index of the left child (right = first + 1)
    std::int32_t count;  ///< leaf: number of triangles (> 0); inner: 0
    SlotBound coin;
  };
  /// Four nodes of the box hierarchy side by side (its levels taken two at a time), in single
  /// precision, lane k of each array for child k: the search opens one such node and bounds
  /// all four children at once (SSE), reading one contiguous 256-byte block instead of a
  /// dependent load per child. The boxes and coins are the binary nodes', relative to
  /// `wide_origin_` and grown by a margin that exceeds every rounding of the single-precision
  /// bound for a query within `wide_reach_` of the origin, so a pruned child is strictly
  /// farther than the best: the answers are those of the double-precision search, to the bit.
  struct alignas(64) WideNode {
    float lo[3][4];
    float hi[3][4];
    float s[3][4];  ///< coin centre
    float n[3][4];  ///< coin normal (zero: a ball)
    float r[4];     ///< coin radius
    float t[4];     ///< coin half-thickness
    std::int32_t first[4];  ///< leaf: first slot; inner: index into wide_
    std::int32_t count[4];  ///< leaf: triangles (> 0); inner: 0; no child: −1
  };
  /// The prism bounds of four consecutive slots (4k .. 4k+3) in single precision, relative to
  /// `wide_origin_`, lane k for slot 4k + k. A triangle lies in its plane {x : n·x = h} and on
  /// the inner side of the three planes through its edges perpendicular to it
  /// {x : m_i·x ≤ c_i}, so for n, m_i unit and orthogonal, Pythagoras gives, with
  /// o_i = max(0, m_i·p − c_i),
  ///   d(p, triangle)² ≥ (n·p − h)² + o_1² + max(o_0, o_2)².
  /// Edge i runs from corner i to corner i + 1 and edge 1 is the longest, so corners 1 and 2
  /// (where edges 0, 1 and 1, 2 meet) are at most right angles: a point beyond both edges
  /// that meet at such a corner is in the corner's normal cone, at least √(o² + o²) from it
  /// in the plane. The bound is the exact distance wherever the closest point lies on the face
  /// or inside an edge, and a little short of it near a corner: a far tighter screen than a
  /// coin, so that fewer slots but the winner reach the exact test. The edge offsets c_i are
  /// grown by the margin (see build_wide); a degenerate triangle has n = m_i = 0 and bound 0.
  struct alignas(64) SlotQuad {
    float n[3][4];     ///< unit normal
    float h[4];        ///< plane offset n·a
    float m[3][3][4];  ///< m[i][axis]: unit normal of the plane through edge i, pointing out
    float c[3][4];     ///< edge offsets max over corners of m_i·corner, plus the margin
  };
  // --- building (mesh_index.cpp)
  static SlotBound coin_of(const Corners* run, std::size_t count, double slack);
  /// The binary box hierarchy by median splits; permutes `order` into leaf order.
  void build(std::vector<std::int32_t>& order, const std::vector<Eigen::Vector3d>& centroids,
             int leaf_size);
  /// Makes wide_ from the binary nodes (boxes and coins) and quads_ from the slots' corners,
  /// their bounds grown by `margin` (mm), which is kept in wide_margin_.
  void build_wide(double margin);

  // --- bounds shared by every strategy (inline below)
  static bool farther_than(const SlotBound& b, const Eigen::Vector3d& p, double best_d, double best2);
  /// The coin's lower bound on the squared distance from p (its ball included), without branches.
  static double coin_distance2(const SlotBound& b, const Eigen::Vector3d& p);
  /// The coin part of farther_than (without its ball), for v = p − s with |v|² = v2.
  static bool coin_farther_than(const SlotBound& b, double vx, double vy, double vz, double v2, double best2);

  // --- descent from the root (hierarchy_search.cpp)
  MeshPointResult closest_point(const Eigen::Vector3d& p) const;
  MeshPointResult closest_point(const Eigen::Vector3d& p, std::int32_t hint) const;
  MeshPointResult search(const Eigen::Vector3d& p, MeshPointResult best, std::int32_t skip_slot) const;
  /// search() through the wide nodes; false (best untouched) when p is beyond their reach.
  bool search_wide(const Eigen::Vector3d& p, MeshPointResult& best, std::int32_t& best_slot,
                   std::int32_t skip_slot) const;
  /// The exact tests of one leaf's slots (first..first+count) that their single-precision
  /// prism bounds admit; q is p − wide_origin_ in float.
  void scan_leaf_wide(const Eigen::Vector3d& p, const float* q, std::int32_t first, std::int32_t count,
                      MeshPointResult& best, std::int32_t& best_slot, std::int32_t skip_slot) const;
  /// search() through the binary nodes in double precision (queries beyond the wide reach).
  void search_binary(const Eigen::Vector3d& p, MeshPointResult& best, std::int32_t& best_slot,
                     std::int32_t skip_slot) const;
  /// The exact tests of one leaf's slots (first..first+count) that their coins admit.
  void scan_leaf(const Eigen::Vector3d& p, std::int32_t first, std::int32_t count, MeshPointResult& best,
                 std::int32_t& best_slot, std::int32_t skip_slot) const;
  /// Every triangle within sqrt(radius2) of p, sorted by distance (then slot), each distance
  /// rounded down to float.
  void collect(const Eigen::Vector3d& p, double radius2, std::vector<NeighbourhoodCache::Entry>& entries) const;

  // --- remembered neighbourhoods (neighbourhood_search.cpp)
  MeshPointResult closest_point(const Eigen::Vector3d& p, NeighbourhoodCache& cache, double margin) const;

  // --- candidate grid (candidate_grid.cpp)
  struct Grid;
  struct GridState;
  struct GridEntry;
  static std::shared_ptr<GridState> make_grid_state();
  const Grid& grid() const;
  std::unique_ptr<Grid> build_grid() const;
  const GridEntry* build_cell(const Grid& g, const Eigen::Vector3d& centre, std::uint32_t& count) const;
  MeshPointResult scan_cell(const Eigen::Vector3d& p, const Eigen::Vector3d& centre, const GridEntry* list,
                            std::uint32_t count, double slack, std::int32_t hint) const;
  MeshPointResult closest_point_near(const Eigen::Vector3d& p, std::int32_t hint) const;
  CandidateGridStats grid_stats() const;

  /// Whether mesh triangle `t` is part of this index (inside the region of interest).
  bool contains_triangle(std::int32_t t) const {
    return t >= 0 && static_cast<std::size_t>(t) < slot_of_triangle_.size() &&
           slot_of_triangle_[static_cast<std::size_t>(t)] >= 0;
  }

  PointMeshQueryOptions options_;
  std::shared_ptr<GridState> grid_state_;  ///< built lazily; immutable once built

  std::vector<Node> nodes_;
  std::vector<Corners> corners_;            ///< in leaf (slot) order
  std::vector<SlotBound> bounds_;           ///< in slot order
  std::vector<std::int32_t> triangle_of_slot_;
  std::vector<std::int32_t> slot_of_triangle_;  ///< −1 when the triangle is not in the query
  std::vector<WideNode> wide_;   ///< wide_[0] holds the root's children (see WideNode)
  std::vector<SlotQuad> quads_;  ///< quads_[k] holds slots 4k .. 4k+3
  Eigen::Vector3d wide_origin_ = Eigen::Vector3d::Zero();
  double wide_reach_ = 0;  ///< the wide nodes answer queries with |p − origin|∞ ≤ this
  float wide_margin_ = 0;  ///< the margin of the wide bounds (mm), rounded up
};

inline bool MeshIndex::farther_than(const SlotBound& b, const Eigen::Vector3d& p, double best_d, double best2) {
  const double vx = p.x() - b.s[0], vy = p.y() - b.s[1], vz = p.z() - b.s[2];
  const double v2 = vx * vx + vy * vy + vz * vz;
  // The ball of radius r about s (no square root): |v| − r > best.
  const double reach = best_d + b.r;
  if (v2 > reach * reach) return true;
  return coin_farther_than(b, vx, vy, vz, v2, best2);
}

// The coin's lower bound, squared, without branches (the sum is the same as in
// coin_farther_than, except that the rim term is max(0, √w² − r), which can exceed the
// branch's zero by an ulp when w² ≤ r²: far inside the slack, so still a lower bound).
inline double MeshIndex::coin_distance2(const SlotBound& b, const Eigen::Vector3d& p) {
  const double vx = p.x() - b.s[0], vy = p.y() - b.s[1], vz = p.z() - b.s[2];
  const double v2 = vx * vx + vy * vy + vz * vz;
  const double alpha = vx * b.n[0] + vy * b.n[1] + vz * b.n[2];
  const double off_face = positive_part(std::abs(alpha) - b.t);
  const double off_rim = positive_part(std::sqrt(positive_part(v2 - alpha * alpha)) - b.r);
  return off_face * off_face + off_rim * off_rim;
}

inline bool MeshIndex::coin_farther_than(const SlotBound& b, double vx, double vy, double vz, double v2,
                                              double best2) {
  // The coin: off its faces by |α| − t, off its rim by |w| − r.
  const double alpha = vx * b.n[0] + vy * b.n[1] + vz * b.n[2];
  const double off_face = std::max(0.0, std::abs(alpha) - b.t);
  const double w2 = std::max(0.0, v2 - alpha * alpha);
  double lb2 = off_face * off_face;
  if (w2 > b.r * b.r) {
    const double off_rim = std::sqrt(w2) - b.r;
    lb2 += off_rim * off_rim;
  }
  return lb2 > best2;
}

}  // namespace orthosim::spatial::detail
