#pragma once
// Closest point on a triangle mesh through a bounding-volume hierarchy (ICP step 1–2,
// Fig. 4-1: "the closest triangle facet ... the corresponding closest point"). The hierarchy is
// an axis-aligned box tree stored as one flat array (children adjacent, no pointers), with the
// triangles' corners copied into leaf order so that a leaf is a contiguous run of memory; the
// closest point on each candidate triangle is exact (geometry/closest_point_triangle.hpp, the
// Voronoi-region method of Fig. 5-8A), not the nearest vertex. The search itself runs on a
// four-wide copy of the tree in single precision (WideNode), whose conservative bounds only
// decide which triangles get the exact double-precision test.
//
// Queries are const and thread-safe; they allocate nothing.
//
// For the many queries of ICP (points within a few mm of the surface, 10^5–10^6 per study) the
// query also keeps a candidate grid for closest_point_near: a uniform grid of cells over the
// bounding box, where each cell whose centre lies within a band around the surface lists every
// triangle that can be closest to some point of the cell, sorted by distance from the cell's
// centre. A query tests the list in order and stops as soon as the triangle inequality rules
// out the rest — a handful of exact triangle tests instead of a descent from the root. A
// cell's list is built on the third query that lands in it (a study revisits a few thousand
// cells ~10^5 times, but a third of the cells it visits only once) and depends only on the cell.
//
// Every path gives the same bits: among triangles at the same computed distance the one of the
// lowest slot (leaf order) wins, in the hierarchy, the grid's lists and the neighbourhood cache
// alike, and each path considers every triangle that could win. So the answer (triangle,
// point, distance, feature) does not depend on the hint, on the path, on which query built a
// cell, or on the thread count.
#include <cstdint>
#include <limits>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "orthosim/geometry/closest_point_triangle.hpp"
#include "orthosim/mesh/triangle_mesh.hpp"

namespace orthosim::spatial {

struct MeshPointResult {
  Eigen::Vector3d point = Eigen::Vector3d::Zero();  ///< closest point on the surface
  double squared_distance = std::numeric_limits<double>::infinity();
  std::int32_t triangle = -1;  ///< index into the mesh's triangles
  geometry::TriangleFeature feature = geometry::TriangleFeature::F;
};

/// A neighbourhood remembered between nearby queries (ICP's points move little between
/// iterations, and the starts of one trial settle at the same places): every triangle within
/// `radius` of `centre`. For a new query q at distance s from the centre, the closest
/// candidate at distance d is the exact answer whenever d + s ≤ radius — any closer triangle
/// would lie within d + s of the centre, hence be listed. Otherwise the hierarchy is searched
/// (warm-started from the closer of the last answer and the list's first triangle) and, when
/// the point has settled (moved less than the margin since the previous query), the
/// neighbourhood is rebuilt around q. A point passing through (the first pass of a perturbed
/// start) leaves the list where it is, for the passes that come back to it.
struct NeighbourhoodCache {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double radius = -1;  ///< < 0: no list
  Eigen::Vector3d previous = Eigen::Vector3d::Zero();  ///< the previous query point
  bool has_previous = false;
  struct Entry {
    float lower;         ///< distance from `centre` to the triangle, rounded down
    std::int32_t slot;
  };
  std::vector<Entry> entries;  ///< sorted by `lower` (then slot)
  /// A list longer than this is not kept (ICP's settled points list ≈ 12 on the phantom femur).
  static constexpr std::size_t kMaxEntries = 64;
  std::int32_t last_triangle = -1;
  int rebuilds = 0;  ///< lists built since the last clear()
  /// Forgets everything (keeping the list's storage).
  void clear() {
    radius = -1;
    rebuilds = 0;
    has_previous = false;
    entries.clear();
    last_triangle = -1;
  }
};

struct PointMeshQueryOptions {
  /// Triangles per leaf at most. A leaf's triangles are screened by their coins (cheap,
  /// contiguous), so big leaves (fewer node loads) pay: on the phantom femur's ROI 32 measured
  /// ≈ 15% faster per registration study than 4 (2026-12-14). Since ICP takes Gauss–Newton
  /// steps, the hierarchy mostly answers the far first pass of the perturbed starts, and 16
  /// makes that search take 10% fewer trips beyond L2 than 32 (cachegrind, 1 MB L2, three
  /// one-thread studies: 5.10 M against 5.71 M; 8: more instructions and misses than 16).
  int leaf_size = 16;
  /// Candidate grid (closest_point_near): cell edge in mm; 0 = the triangles' mean edge length.
  /// The cell grows if the grid over the bounding box would exceed `grid_max_cells`.
  double grid_cell_mm = 0;
  /// Cells whose centre lies within this distance of the surface get a candidate list (mm);
  /// queries elsewhere fall back to the hierarchy. ICP's points spend almost every iteration
  /// within the digitisation noise (σ ≈ 0.65 mm, eq. 4-1) of the surface. On the phantom
  /// femur 1.0–2.0 mm measured within noise of each other (1.28–1.44 s CPU per CLI study),
  /// 3 mm slower (far cells are visited too rarely to repay their lists). Measured again with
  /// the coin bounds (2026-12-14, one-thread study): 3 mm and 6 mm make a warm study (lists
  /// already built) 0–20% faster but the first study 30–115% slower.
  double grid_band_mm = 1.5;
  std::size_t grid_max_cells = std::size_t{1} << 21;  ///< 16 bytes each
  /// A cell's list is built on the n-th near query that lands in it; the earlier ones go
  /// through the hierarchy (the same answers, bit for bit). A list costs about as much as 15
  /// hierarchy queries, and in one study a third of the visited cells are visited once and a
  /// sixth twice. 1 builds every visited cell.
  int grid_list_on_visit = 3;
};

/// What the candidate grid holds so far (for benchmarks and tests).
struct CandidateGridStats {
  double cell_mm = 0;
  std::size_t cells = 0;         ///< cells of the dense grid over the bounding box
  std::size_t listed_cells = 0;  ///< cells whose candidate list has been built (inside the band)
  std::size_t entries = 0;       ///< triangles listed over those cells
};

class PointMeshQuery {
 public:
  /// Builds the hierarchy over every triangle of `mesh`, or only over `triangles` (indices into
  /// the mesh: a region of interest). Throws InputError naming `source` when no triangle is
  /// left, an index is out of range or a vertex is not finite.
  explicit PointMeshQuery(const mesh::TriangleMesh& mesh, std::span<const std::int32_t> triangles = {},
                          const PointMeshQueryOptions& options = {}, const std::string& source = "mesh");

  /// The closest surface point to `p`.
  MeshPointResult closest_point(const Eigen::Vector3d& p) const;

  /// The same, warm-started from a triangle that is probably close (e.g. the previous ICP
  /// iteration's answer): its distance is the first bound, so far branches are pruned at once.
  /// A `hint` of −1 or a triangle not in the hierarchy is ignored. The answer does not depend
  /// on the hint, to the last bit (ties go to the lower slot).
  MeshPointResult closest_point(const Eigen::Vector3d& p, std::int32_t hint) const;

  /// The same answer as closest_point(p), through `cache` (see NeighbourhoodCache). `margin`
  /// is how far beyond the current distance a rebuilt neighbourhood reaches (mm).
  MeshPointResult closest_point(const Eigen::Vector3d& p, NeighbourhoodCache& cache, double margin = 1.0) const;

  /// The same answer as closest_point(p, hint), to the last bit, through the candidate grid
  /// when `p` lies in a listed cell, else through the hierarchy. The grid's frame is made on
  /// the first call and each cell's list on its `grid_list_on_visit`-th near query
  /// (thread-safe; shared by copies of this object). In a listed cell `hint` only bounds the
  /// search (its distance prunes the list); the hierarchy is warm-started from it.
  MeshPointResult closest_point_near(const Eigen::Vector3d& p, std::int32_t hint = -1) const;

  /// Makes the candidate grid's frame (bounds, cell size, empty cells) if not made yet.
  void prepare_grid() const;
  /// Statistics of the candidate grid (makes its frame if needed).
  CandidateGridStats grid_stats() const;

  std::size_t triangle_count() const { return corners_.size(); }
  std::size_t node_count() const { return nodes_.size(); }
  /// Whether mesh triangle `t` is part of this query (inside the region of interest).
  bool contains_triangle(std::int32_t t) const;

 private:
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
  static SlotBound coin_of(const Corners* run, std::size_t count, double slack);
  static bool farther_than(const SlotBound& b, const Eigen::Vector3d& p, double best_d, double best2);
  /// The coin's lower bound on the squared distance from p (its ball included), without branches.
  static double coin_distance2(const SlotBound& b, const Eigen::Vector3d& p);
  /// The coin part of farther_than (without its ball), for v = p − s with |v|² = v2.
  static bool coin_farther_than(const SlotBound& b, double vx, double vy, double vz, double v2, double best2);

  void build(std::vector<std::int32_t>& order, const std::vector<Eigen::Vector3d>& centroids,
             int leaf_size);
  MeshPointResult search(const Eigen::Vector3d& p, MeshPointResult best, std::int32_t skip_slot) const;
  /// search() through the wide nodes; false (best untouched) when p is beyond their reach.
  bool search_wide(const Eigen::Vector3d& p, MeshPointResult& best, std::int32_t& best_slot,
                   std::int32_t skip_slot) const;
  /// Makes wide_ from the binary nodes (boxes and coins) and quads_ from the slots' corners,
  /// their bounds grown by `margin` (mm), which is kept in wide_margin_.
  void build_wide(double margin);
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
  void collect(const Eigen::Vector3d& p, double radius2, std::vector<NeighbourhoodCache::Entry>& entries) const;
  struct Grid;
  struct GridState;
  const Grid& grid() const;
  std::unique_ptr<Grid> build_grid() const;
  struct GridEntry;
  const GridEntry* build_cell(const Grid& g, const Eigen::Vector3d& centre, std::uint32_t& count) const;
  MeshPointResult scan_cell(const Eigen::Vector3d& p, const Eigen::Vector3d& centre, const GridEntry* list,
                            std::uint32_t count, double slack, std::int32_t hint) const;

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

}  // namespace orthosim::spatial
