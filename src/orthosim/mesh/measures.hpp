#pragma once
// Size measures of a triangle mesh (mm, mm², mm³).
#include <cstddef>

#include <Eigen/Geometry>

#include "orthosim/mesh/triangle_mesh.hpp"

namespace orthosim::mesh {

/// Signed volume enclosed by the surface (divergence theorem: Σ a·(b × c) / 6, taken about the
/// bounding-box centre for accuracy). Positive for a closed, outward-oriented mesh; meaningful
/// only for a closed surface.
double signed_volume(const TriangleMesh& mesh);

/// Total triangle area.
double surface_area(const TriangleMesh& mesh);

/// Axis-aligned bounding box of the vertices (empty box for a mesh without vertices).
Eigen::AlignedBox3d bounding_box(const TriangleMesh& mesh);

struct EdgeLengthStats {
  double min = 0;
  double mean = 0;
  double max = 0;
  std::size_t count = 0;  ///< unique undirected edges measured
};

/// Lengths of the unique undirected edges (an edge shared by two faces counts once).
EdgeLengthStats edge_length_stats(const TriangleMesh& mesh);

}  // namespace orthosim::mesh
