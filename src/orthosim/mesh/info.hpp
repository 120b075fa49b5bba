#pragma once
// What `orthosim mesh info` reports about a mesh, also for reports and other commands: counts
// as stored, counts after exact welding (the checks need shared edges, so they run on the
// welded copy — an STL triangle soup is judged as the surface it describes), and measures.
#include <cstddef>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "orthosim/mesh/checks.hpp"
#include "orthosim/mesh/measures.hpp"
#include "orthosim/mesh/triangle_mesh.hpp"

namespace orthosim::mesh {

struct MeshInfo {
  std::size_t facets = 0;           ///< triangles as stored
  std::size_t vertices = 0;         ///< vertices as stored (3 per facet in an STL)
  std::size_t welded_vertices = 0;  ///< after exact welding (Table 5-1 "post-compression")
  std::size_t welded_facets = 0;    ///< after dropping degenerate and duplicate faces
  MeshCheck check;                  ///< of the welded copy
  double area_mm2 = 0;
  Eigen::AlignedBox3d bbox_mm;
  EdgeLengthStats edge_mm;          ///< unique edges of the welded copy
};

MeshInfo describe_mesh(const TriangleMesh& mesh);

/// {facets, vertices, welded_vertices, welded_facets, watertight, manifold,
///  consistently_oriented, outward_oriented, volume_mm3, area_mm2, bbox_mm{min,max},
///  edge_mm{min,mean,max,count}, boundary_edges, non_manifold_edges, non_manifold_vertices,
///  inconsistent_edges, degenerate_faces}.
nlohmann::json to_json(const MeshInfo& info);

}  // namespace orthosim::mesh
