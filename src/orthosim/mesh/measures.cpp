#include "orthosim/mesh/measures.hpp"

#include <algorithm>
#include <limits>

#include "orthosim/mesh/edges.hpp"

namespace orthosim::mesh {

Eigen::AlignedBox3d bounding_box(const TriangleMesh& mesh) {
  Eigen::AlignedBox3d box;
  for (const Eigen::Vector3d& v : mesh.vertices) box.extend(v);
  return box;
}

double signed_volume(const TriangleMesh& mesh) {
  if (mesh.triangles.empty()) return 0.0;
  // About the box centre: the terms stay small for a mesh far from the origin.
  const Eigen::Vector3d origin = bounding_box(mesh).center();
  double six_volume = 0.0;
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    const Eigen::Vector3d a = mesh.corner(t, 0) - origin;
    const Eigen::Vector3d b = mesh.corner(t, 1) - origin;
    const Eigen::Vector3d c = mesh.corner(t, 2) - origin;
    six_volume += a.dot(b.cross(c));
  }
  return six_volume / 6.0;
}

double surface_area(const TriangleMesh& mesh) {
  double twice = 0.0;
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) twice += mesh.scaled_normal(t).norm();
  return twice / 2.0;
}

EdgeLengthStats edge_length_stats(const TriangleMesh& mesh) {
  const EdgeTable table = build_edge_table(mesh);
  EdgeLengthStats stats;
  if (table.edges.empty()) return stats;
  stats.min = std::numeric_limits<double>::infinity();
  double sum = 0.0;
  for (const auto& e : table.edges) {
    const double length = (mesh.vertices[static_cast<std::size_t>(e[0])] - mesh.vertices[static_cast<std::size_t>(e[1])]).norm();
    stats.min = std::min(stats.min, length);
    stats.max = std::max(stats.max, length);
    sum += length;
  }
  stats.count = table.edges.size();
  stats.mean = sum / static_cast<double>(stats.count);
  return stats;
}

}  // namespace orthosim::mesh
