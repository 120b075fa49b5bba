#pragma once
// Exact closest point on a triangle mesh (ICP steps 1–2, Fig. 4-1: "the closest triangle facet
// ... the corresponding closest point"): the point on the closest triangle (Voronoi regions,
// Fig. 5-8A), not the nearest vertex. Behind it: a bounding-volume hierarchy, a candidate grid
// for queries near the surface and per-point neighbourhoods (spatial/detail/). Every path gives
// the same answer to the last bit — among triangles at the same computed distance the lowest
// wins by a fixed rule — so hints, caches and thread count never change a result.
//
// Queries are const and thread-safe. Copies share the built index (and its candidate grid).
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

namespace detail {
struct MeshIndex;
}  // namespace detail

struct MeshPointResult {
  Eigen::Vector3d point = Eigen::Vector3d::Zero();  ///< closest point on the surface
  double squared_distance = std::numeric_limits<double>::infinity();
  std::int32_t triangle = -1;  ///< index into the mesh's triangles
  geometry::TriangleFeature feature = geometry::TriangleFeature::F;
};

/// A query point's remembered neighbourhood, for a point that moves little between queries
/// (ICP's points between iterations, and the starts of one trial that settle at the same
/// places): every triangle within `radius` of `centre`. For a query at distance s from the
/// centre whose closest listed triangle is at distance d, that triangle is the exact answer
/// whenever d + s ≤ radius (a closer one would lie within d + s of the centre, hence be
/// listed); otherwise the hierarchy answers, and the list is rebuilt once the point has settled.
/// Owned by the caller, one per tracked point; the query only reads and refills it.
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

/// Which path answers a tracked point (PointMeshQuery::closest_point_tracked). Speed only: every
/// choice gives the same bits.
struct TrackedQueryPolicy {
  /// Answer through the point's NeighbourhoodCache while it settles.
  bool neighbourhood_cache = true;
  /// How far beyond the point's distance a rebuilt neighbourhood reaches (mm).
  double neighbourhood_margin_mm = 0.5;
  /// After this many rebuilds (since the cache's clear()) the point is taken to slide along the
  /// surface rather than come back, and goes on through the grid or the hierarchy.
  int neighbourhood_rebuilds = 2;
  /// Otherwise answer through the candidate grid (closest_point_near) rather than the
  /// hierarchy warm-started from the point's last triangle.
  bool candidate_grid = true;
};

struct PointMeshQueryOptions {
  /// Triangles per leaf at most: leaves are screened cheaply and contiguously, so big leaves
  /// (fewer node loads) pay up to a point (docs/registration.md, "Closest points").
  int leaf_size = 16;
  /// Candidate grid (closest_point_near): cell edge in mm; 0 = the triangles' mean edge length.
  /// The cell grows if the grid over the bounding box would exceed `grid_max_cells`.
  double grid_cell_mm = 0;
  /// Cells whose centre lies within this distance of the surface get a candidate list (mm);
  /// queries elsewhere go through the hierarchy. ICP's points spend almost every iteration
  /// within the digitisation noise (σ ≈ 0.65 mm, eq. 4-1) of the surface.
  double grid_band_mm = 1.5;
  std::size_t grid_max_cells = std::size_t{1} << 21;  ///< 16 bytes each
  /// A cell's list is built on the n-th near query that lands in it (a list costs about as much
  /// as 15 hierarchy queries, and many cells are visited once or twice); the earlier ones go
  /// through the hierarchy, with the same bits. 1 builds every visited cell.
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
  /// Builds the index over every triangle of `mesh`, or only over `triangles` (indices into
  /// the mesh: a region of interest). Throws InputError naming `source` when no triangle is
  /// left, an index is out of range or a vertex is not finite.
  explicit PointMeshQuery(const mesh::TriangleMesh& mesh, std::span<const std::int32_t> triangles = {},
                          const PointMeshQueryOptions& options = {}, const std::string& source = "mesh");

  /// The closest surface point to `p`.
  MeshPointResult closest_point(const Eigen::Vector3d& p) const;

  /// The same, warm-started from a triangle that is probably close (e.g. the previous ICP
  /// iteration's answer). A `hint` of −1 or a triangle not in the index is ignored; the answer
  /// does not depend on the hint.
  MeshPointResult closest_point(const Eigen::Vector3d& p, std::int32_t hint) const;

  /// The same answer, through `cache` (see NeighbourhoodCache). `margin` is how far beyond the
  /// current distance a rebuilt neighbourhood reaches (mm).
  MeshPointResult closest_point(const Eigen::Vector3d& p, NeighbourhoodCache& cache, double margin = 1.0) const;

  /// The same answer, through the candidate grid when `p` lies in a listed cell, else through
  /// the hierarchy warm-started from `hint`. The grid's frame is made on the first call and each
  /// cell's list on its `grid_list_on_visit`-th near query (thread-safe).
  MeshPointResult closest_point_near(const Eigen::Vector3d& p, std::int32_t hint = -1) const;

  /// The same answer for a point tracked over many queries (one `cache` per point): through
  /// its neighbourhood, the candidate grid or the hierarchy as `policy` says, warm-started from
  /// the point's last triangle, which it then records in `cache.last_triangle`.
  MeshPointResult closest_point_tracked(const Eigen::Vector3d& p, NeighbourhoodCache& cache,
                                        const TrackedQueryPolicy& policy) const;

  /// Makes the candidate grid's frame (bounds, cell size, empty cells) if not made yet.
  void prepare_grid() const;
  /// Statistics of the candidate grid (makes its frame if needed).
  CandidateGridStats grid_stats() const;

  std::size_t triangle_count() const;
  std::size_t node_count() const;  ///< nodes of the binary box hierarchy
  /// Whether mesh triangle `t` is part of this query (inside the region of interest).
  bool contains_triangle(std::int32_t t) const;

 private:
  std::shared_ptr<const detail::MeshIndex> index_;
};

}  // namespace orthosim::spatial
