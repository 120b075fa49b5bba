#pragma once
// Remeshing so that no edge exceeds a limit (§5.2: 4 mm, so that the bounding spheres of the
// sphere tree are of similar size), by conforming longest-edge bisection: the surface is kept
// exactly (new vertices are edge midpoints; nothing moves, nothing is smoothed).
#include <cstddef>

#include "orthosim/mesh/triangle_mesh.hpp"

namespace orthosim::mesh {

struct RemeshReport {
  std::size_t triangles_before = 0;
  std::size_t triangles_after = 0;
  std::size_t vertices_before = 0;
  std::size_t vertices_after = 0;
  std::size_t passes = 0;         ///< bisection rounds
  double max_edge_after_mm = 0;   ///< longest edge of the result (≤ the limit)
};

/// Splits edges in place until every edge is ≤ max_edge_mm. Each round marks the edges longer
/// than the limit, then (Rivara's closure) the longest edge of every triangle with a marked
/// edge, so a triangle is always bisected through its longest edge first; every marked edge
/// gets one midpoint shared by both its faces (no T-junctions), and each triangle is split into
/// 2, 3 or 4 keeping its orientation. Needs a welded mesh to stay conforming (weld.hpp).
/// InputError when max_edge_mm is not positive and finite, or when the result would exceed
/// 50 million triangles.
RemeshReport remesh_max_edge(TriangleMesh& mesh, double max_edge_mm);

}  // namespace orthosim::mesh
