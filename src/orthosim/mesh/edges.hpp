#pragma once
// The undirected edges of a triangle mesh and how each triangle uses them: the shared structure
// behind the checks (watertight, manifold, orientation), edge statistics and remeshing.
#include <array>
#include <cstdint>
#include <vector>

#include "orthosim/mesh/triangle_mesh.hpp"

namespace orthosim::mesh {

/// Half-edge h = 3·t + k of triangle t runs from corner k to corner (k + 1) mod 3.
struct EdgeTable {
  /// Unique undirected edges, endpoints (lo, hi) with lo < hi, sorted by (lo, hi).
  std::vector<std::array<std::int32_t, 2>> edges;
  /// Number of half-edges using each edge (2 in a closed manifold surface).
  std::vector<std::int32_t> uses;
  /// Number of those that run lo → hi (1 of 2 when the two faces are consistently oriented).
  std::vector<std::int32_t> forward_uses;
  /// The edge of every half-edge (size 3 · triangle_count).
  std::vector<std::int32_t> edge_of_half_edge;
};

/// Builds the table in O(V + F) (a counting sort by the lower endpoint). Triangles whose
/// corners repeat an index contribute their zero-length half-edges as edges (lo == hi is
/// skipped: such half-edges map to −1). Indices must be valid (0 ≤ i < vertex_count).
EdgeTable build_edge_table(const TriangleMesh& mesh);

}  // namespace orthosim::mesh
