#pragma once
// The intersection of a triangle mesh with a plane: the contour as segments in plane
// coordinates, rays from the plane's origin against it, and (for closed meshes) the enclosed
// area and its centroid. Used by the alpha angle (radial planes about the neck axis), the neck
// and shaft axes (cross-section centroids) and the phantom's CE angle.
#include <array>
#include <optional>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <utility>

#include "orthosim/mesh/triangle_mesh.hpp"

namespace orthosim::mesh {

/// Contour segments in plane coordinates (u along e1, v along e2, origin at `origin`). Each
/// segment is oriented so that the solid lies on its left (counter-clockwise outer loops, seen
/// from e1 × e2) when the mesh is closed and outward-oriented.
struct PlaneSection {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  Eigen::Vector3d e1 = Eigen::Vector3d::UnitX();
  Eigen::Vector3d e2 = Eigen::Vector3d::UnitY();
  std::vector<std::array<Eigen::Vector2d, 2>> segments;

  /// Distances from the origin at which the ray of direction (cos a, sin a) crosses the
  /// contour, ascending.
  std::vector<double> ray_crossings(double angle_rad) const;
  /// The smallest crossing distance, or nullopt when the ray crosses nothing.
  std::optional<double> first_crossing(double angle_rad) const;
  /// The point of plane coordinates `uv` in mesh coordinates.
  Eigen::Vector3d to_3d(const Eigen::Vector2d& uv) const { return origin + uv.x() * e1 + uv.y() * e2; }
};

/// Where a triangle crosses a plane: corners p[k] (any common origin) at signed heights d[k]
/// above the plane, whose unit normal is `normal`. Writes the crossing segment's ends to q,
/// oriented so that the solid of an outward-oriented mesh lies on its left seen against
/// `normal` (the face normal, projected into the plane, points to the segment's right), and
/// returns true; false when the triangle does not cross. A corner on the plane counts as above
/// it, so a crossing through a shared edge or corner is found once. Inline: sections of a whole
/// mesh call it per triangle.
inline bool triangle_plane_segment(const Eigen::Vector3d (&p)[3], const double (&d)[3], const Eigen::Vector3d& normal,
                                   Eigen::Vector3d (&q)[2]) {
  const bool pos[3] = {d[0] >= 0.0, d[1] >= 0.0, d[2] >= 0.0};
  if (pos[0] == pos[1] && pos[1] == pos[2]) return false;
  int k = 0;
  for (int i = 0; i < 3 && k < 2; ++i) {
    const int j = (i + 1) % 3;
    if (pos[i] != pos[j]) q[k++] = p[i] + d[i] / (d[i] - d[j]) * (p[j] - p[i]);
  }
  if (k != 2) return false;
  const Eigen::Vector3d face = (p[1] - p[0]).cross(p[2] - p[0]);
  if ((q[1] - q[0]).cross(normal).dot(face) < 0.0) std::swap(q[0], q[1]);
  return true;
}

/// Section of `mesh` by the plane through `origin` spanned by orthonormal e1, e2. Only triangles
/// with a vertex within `max_radius` of `origin` are used (0: all).
PlaneSection section_mesh(const TriangleMesh& mesh, const Eigen::Vector3d& origin,
                          const Eigen::Vector3d& e1, const Eigen::Vector3d& e2,
                          double max_radius = 0.0);

/// Area enclosed by the oriented contour (Green's theorem over the segments: holes such as a
/// medullary canal subtract) and its centroid in plane coordinates. Exact for the section of a
/// closed, outward-oriented mesh; `area_mm2` ≤ 0 means no enclosed solid (an open cut).
struct SectionArea {
  double area_mm2 = 0.0;
  Eigen::Vector2d centroid = Eigen::Vector2d::Zero();
};
SectionArea section_area(const PlaneSection& section);

/// An orthonormal pair (e1, e2) perpendicular to the unit `axis`, with e1 × e2 = axis.
std::pair<Eigen::Vector3d, Eigen::Vector3d> plane_basis(const Eigen::Vector3d& axis);

}  // namespace orthosim::mesh
