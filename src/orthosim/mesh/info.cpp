#include "orthosim/mesh/info.hpp"

#include "orthosim/mesh/weld.hpp"

namespace orthosim::mesh {

MeshInfo describe_mesh(const TriangleMesh& mesh) {
  MeshInfo info;
  info.facets = mesh.triangle_count();
  info.vertices = mesh.vertex_count();
  TriangleMesh welded = mesh;
  weld(welded, 0.0);
  info.welded_vertices = welded.vertex_count();
  info.welded_facets = welded.triangle_count();
  info.check = check_mesh(welded);
  info.area_mm2 = surface_area(mesh);
  info.bbox_mm = bounding_box(mesh);
  info.edge_mm = edge_length_stats(welded);
  return info;
}

nlohmann::json to_json(const MeshInfo& info) {
  const MeshCheck& c = info.check;
  auto vec = [](const Eigen::Vector3d& v) { return nlohmann::json::array({v.x(), v.y(), v.z()}); };
  nlohmann::json j;
  j["facets"] = info.facets;
  j["vertices"] = info.vertices;
  j["welded_vertices"] = info.welded_vertices;
  j["welded_facets"] = info.welded_facets;
  j["watertight"] = c.watertight();
  j["manifold"] = c.manifold();
  j["consistently_oriented"] = c.consistently_oriented();
  j["outward_oriented"] = c.outward_oriented();
  j["volume_mm3"] = c.signed_volume_mm3;
  j["area_mm2"] = info.area_mm2;
  j["bbox_mm"] = {{"min", vec(info.bbox_mm.min())}, {"max", vec(info.bbox_mm.max())}};
  j["edge_mm"] = {{"min", info.edge_mm.min}, {"mean", info.edge_mm.mean}, {"max", info.edge_mm.max},
                  {"count", info.edge_mm.count}};
  j["boundary_edges"] = c.boundary_edges;
  j["non_manifold_edges"] = c.non_manifold_edges;
  j["non_manifold_vertices"] = c.non_manifold_vertices;
  j["inconsistent_edges"] = c.inconsistent_edges;
  j["degenerate_faces"] = c.degenerate_faces;
  return j;
}

}  // namespace orthosim::mesh
