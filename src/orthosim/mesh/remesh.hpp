#pragma once
// Remeshing so that no edge exceeds a limit (§5.2: 4 mm, so that the bounding spheres of the
// sphere tree are of similar size), by conforming longest-edge bisection: the surface is kept
// exactly (new vertices are edge midpoints; nothing moves, nothing is smoothed).
#include <cstddef>
#include <functional>

#include <Eigen/Core>

#include "orthosim/mesh/triangle_mesh.hpp"

namespace orthosim::mesh {

struct RemeshReport {
  std::size_t triangles_before = 0;
  std::size_t triangles_after = 0;
  std::size_t vertices_before = 0;
  std::size_t vertices_after = 0;
  std::size_t passes = 0;         ///< bisection rounds
  double max_edge_after_mm = 0;   ///< longest edge of the result in the zone (≤ the limit)
};

/// Splits edges in place until every edge is ≤ max_edge_mm. Each round marks the edges longer
/// than the limit, then (Rivara's closure) the longest edge of every triangle with a marked
/// edge, so a triangle is always bisected through its longest edge first; every marked edge
/// gets one midpoint shared by both its faces (no T-junctions), and each triangle is split into
/// 2, 3 or 4 keeping its orientation. Needs a welded mesh to stay conforming (weld.hpp).
/// InputError(kRemeshMaxEdgeParameter, …) when max_edge_mm is not positive and finite, or when
/// the result would exceed 50 million triangles.
RemeshReport remesh_max_edge(TriangleMesh& mesh, double max_edge_mm);

/// The source its InputErrors name: the parameter, for a caller to map to its own option.
inline constexpr const char* kRemeshMaxEdgeParameter = "mesh::remesh_max_edge(max_edge_mm)";

/// A vertex predicate selecting where to refine.
using VertexZone = std::function<bool(const Eigen::Vector3d&)>;

/// The same, but only edges of triangles with a corner in `zone` start long enough to split;
/// the closure still splits neighbours outside the zone so the mesh stays conforming. Used to
/// refine the femur around a resection without touching the rest (resection/carve.hpp).
RemeshReport remesh_max_edge(TriangleMesh& mesh, double max_edge_mm, const VertexZone& zone);

}  // namespace orthosim::mesh
