#pragma once
// The surface model every module shares: vertex positions (mm) and triangles as indices into
// them, counter-clockwise seen from outside (outward normals, DESIGN.md: Mesh orientation).
#include <array>
#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>  // cross() in scaled_normal

namespace orthosim::mesh {

struct TriangleMesh {
  std::vector<Eigen::Vector3d> vertices;
  std::vector<std::array<std::int32_t, 3>> triangles;

  std::size_t vertex_count() const { return vertices.size(); }
  std::size_t triangle_count() const { return triangles.size(); }

  /// Corner `corner` (0..2) of triangle `t`.
  const Eigen::Vector3d& corner(std::size_t t, int corner) const {
    return vertices[static_cast<std::size_t>(triangles[t][static_cast<std::size_t>(corner)])];
  }
  /// Unnormalised normal (b − a) × (c − a); its length is twice the area.
  Eigen::Vector3d scaled_normal(std::size_t t) const {
    const Eigen::Vector3d& a = corner(t, 0);
    return (corner(t, 1) - a).cross(corner(t, 2) - a);
  }
};

}  // namespace orthosim::mesh
