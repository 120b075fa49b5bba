#include "orthosim/resection/carve.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include <tbb/parallel_for.h>

#include "orthosim/mesh/remesh.hpp"
#include "orthosim/mesh/weld.hpp"

namespace orthosim::resection {

mesh::TriangleMesh carve(const mesh::TriangleMesh& femur_in, const SolidField& solid,
                         const std::function<bool(const Eigen::Vector3d&)>& near,
                         const CarveOptions& options, CarveReport* report) {
  CarveReport rep;
  mesh::TriangleMesh m = femur_in;
  mesh::weld(m, 0.0);
  // Conforming refinement of the zone near the cut (Rivara's longest-edge closure, the same
  // routine `mesh prepare` uses): every split edge gets one midpoint shared by both faces.
  const auto remesh = mesh::remesh_max_edge(m, options.max_edge_mm, near);
  rep.refined_splits = remesh.vertices_after - remesh.vertices_before;  // one midpoint per split
  std::vector<std::uint8_t> vnear(m.vertices.size());
  tbb::parallel_for(std::size_t{0}, m.vertices.size(), [&](std::size_t i) { vnear[i] = near(m.vertices[i]) ? 1 : 0; });

  // Move the vertices that lie inside the solid onto its boundary.
  const std::vector<Eigen::Vector3d> before = m.vertices;
  std::vector<double> residual(m.vertices.size(), 0.0);
  std::vector<std::uint8_t> moved(m.vertices.size(), 0);
  tbb::parallel_for(std::size_t{0}, m.vertices.size(), [&](std::size_t i) {
    if (!vnear[i]) return;
    Eigen::Vector3d p = m.vertices[i];
    Eigen::Vector3d g;
    double u = solid(p, &g);
    if (!(u < 0)) return;
    moved[i] = 1;
    for (int it = 0; it < options.newton_steps && u < -1e-4; ++it) {
      if (!g.allFinite()) break;
      p -= u * g;
      u = solid(p, &g);
    }
    m.vertices[i] = p;
    residual[i] = std::max(0.0, -u);
  });
  for (std::size_t i = 0; i < m.vertices.size(); ++i) {
    rep.moved_vertices += moved[i];
    rep.max_residual_mm = std::max(rep.max_residual_mm, residual[i]);
  }
  for (std::size_t t = 0; t < m.triangles.size(); ++t) {
    const auto& tri = m.triangles[t];
    if (!(moved[tri[0]] || moved[tri[1]] || moved[tri[2]])) continue;
    const Eigen::Vector3d n0 = (before[tri[1]] - before[tri[0]]).cross(before[tri[2]] - before[tri[0]]);
    const Eigen::Vector3d n1 = m.scaled_normal(t);
    if (n0.dot(n1) < 0) ++rep.flipped_triangles;
  }
  if (report) *report = rep;
  return m;
}

}  // namespace orthosim::resection
