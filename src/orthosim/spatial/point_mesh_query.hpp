#pragma once
// Closest point on a triangle mesh through a bounding-volume hierarchy (ICP step 1–2,
// Fig. 4-1: "the closest triangle facet ... the corresponding closest point"). The hierarchy is
// an axis-aligned box tree stored as one flat array (children adjacent, no pointers), with the
// triangles' corners copied into leaf order so that a leaf is a contiguous run of memory; the
// closest point on each candidate triangle is exact (geometry/closest_point_triangle.hpp, the
// Voronoi-region method of Fig. 5-8A), not the nearest vertex.
//
// Queries are const and thread-safe; they allocate nothing.
#include <cstdint>
#include <limits>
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
/// iterations): every triangle within `radius` of `centre`. For a new query q at distance s
/// from the centre, the closest candidate at distance d is the exact answer whenever
/// d + s ≤ radius — any closer triangle would lie within d + s of the centre, hence be listed.
/// Otherwise the hierarchy is searched (warm-started from the last triangle) and, once the
/// point has settled, the neighbourhood rebuilt around q.
struct NeighbourhoodCache {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double radius = -1;  ///< < 0: no list
  bool has_centre = false;  ///< `centre` holds the previous query point
  std::vector<std::int32_t> slots;
  std::int32_t last_triangle = -1;
};

struct PointMeshQueryOptions {
  int leaf_size = 4;  ///< triangles per leaf at most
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
  /// on the hint (up to ties between equally close triangles).
  MeshPointResult closest_point(const Eigen::Vector3d& p, std::int32_t hint) const;

  /// The same answer as closest_point(p), through `cache` (see NeighbourhoodCache). `margin`
  /// is how far beyond the current distance a rebuilt neighbourhood reaches (mm).
  MeshPointResult closest_point(const Eigen::Vector3d& p, NeighbourhoodCache& cache, double margin = 1.0) const;

  std::size_t triangle_count() const { return corners_.size(); }
  std::size_t node_count() const { return nodes_.size(); }
  /// Whether mesh triangle `t` is part of this query (inside the region of interest).
  bool contains_triangle(std::int32_t t) const;

 private:
  struct Node {
    double lo[3];
    double hi[3];
    std::int32_t first;  ///< leaf: first slot; inner: index of the left child (right = first + 1)
    std::int32_t count;  ///< leaf: number of triangles (> 0); inner: 0
  };
  struct Corners {
    Eigen::Vector3d a, b, c;
  };

  void build(std::vector<std::int32_t>& order, const std::vector<Eigen::Vector3d>& centroids,
             int leaf_size);
  MeshPointResult search(const Eigen::Vector3d& p, MeshPointResult best, std::int32_t skip_slot) const;
  void collect(const Eigen::Vector3d& p, double radius2, std::vector<std::int32_t>& slots) const;

  std::vector<Node> nodes_;
  std::vector<Corners> corners_;            ///< in leaf (slot) order
  std::vector<std::int32_t> triangle_of_slot_;
  std::vector<std::int32_t> slot_of_triangle_;  ///< −1 when the triangle is not in the query
};

}  // namespace orthosim::spatial
