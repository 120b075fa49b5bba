#pragma once
// Welding — the "data compression" of §5.2 / Table 5-1: an STL stores every facet's three
// corners separately (243,600 vertices for the 81,200-facet pelvis); merging coincident
// vertices and reindexing the triangles leaves ≈ N/2 vertices for N facets of a closed surface
// (40,600), and gives the mesh the shared edges every check and query relies on.
#include <cstddef>

#include "orthosim/mesh/triangle_mesh.hpp"

namespace orthosim::mesh {

struct WeldReport {
  std::size_t vertices_before = 0;
  std::size_t vertices_after = 0;
  std::size_t triangles_before = 0;
  std::size_t triangles_after = 0;
  std::size_t merged_vertices = 0;           ///< vertices replaced by an earlier coincident one
  std::size_t degenerate_faces_removed = 0;  ///< faces with a repeated corner after merging
  std::size_t duplicate_faces_removed = 0;   ///< faces on the same three vertices as an earlier one
  std::size_t unused_vertices_removed = 0;   ///< distinct vertices no face uses
};

/// Merges vertices in place and reindexes. tolerance == 0: bit-identical positions merge
/// (+0 and −0 alike). tolerance > 0: a vertex merges into the first earlier kept vertex within
/// `tolerance` (Euclidean, mm) — greedy in file order, so the result is deterministic; kept
/// vertices keep their positions, so the surface moves by at most `tolerance`. Then removes
/// faces with a repeated corner and faces on the same vertex set as an earlier face (in either
/// orientation; the first is kept), and vertices no face uses. Vertex and face order otherwise
/// follow the input. InputError when tolerance is negative or not finite, or an index is out
/// of range.
WeldReport weld(TriangleMesh& mesh, double tolerance = 0.0);

}  // namespace orthosim::mesh
