#pragma once
// Bounding spheres for the dissertation's hierarchy (§5.2, Fig. 5-4/5-5): the tight (smallest)
// sphere of a triangle for the leaves, and an enclosing sphere of a set of spheres for the
// merged nodes.
#include <span>

#include <Eigen/Geometry>

namespace orthosim::geometry {

struct Sphere {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double radius = 0;
};

/// The smallest sphere enclosing the triangle (a, b, c): the circumsphere when the triangle is
/// acute, otherwise the sphere on its longest edge as diameter (also exact for degenerate,
/// collinear or coincident corners). Every corner is within `radius` (to rounding).
Sphere smallest_enclosing_sphere(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                 const Eigen::Vector3d& c);

/// The smallest sphere enclosing two spheres (exact).
Sphere enclosing_sphere(const Sphere& s, const Sphere& t);

/// A sphere enclosing every sphere of `spheres` (non-empty). Exact for one or two spheres and
/// when one sphere contains all others; otherwise the smaller of a Ritter-style growth and a
/// Bădoiu–Clarkson iteration, typically within a few per cent of the smallest. The returned
/// radius is computed from the returned centre, so enclosure is guaranteed (to rounding).
Sphere enclosing_sphere(std::span<const Sphere> spheres);

/// True when `inner` lies inside `outer` up to `tolerance` (mm).
bool contains(const Sphere& outer, const Sphere& inner, double tolerance = 1e-9);

}  // namespace orthosim::geometry
