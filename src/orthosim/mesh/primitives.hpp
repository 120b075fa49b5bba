#pragma once
// Closed test shapes with known volume and area: watertight, indexed (shared vertices),
// triangles counter-clockwise seen from outside the solid (outward normals, DESIGN.md).
// Everyone's tests and benchmarks build their fixtures from these; the spherical shell is the
// ball-and-socket fixture of the collision engine. Lengths in mm. Invalid arguments (a
// non-positive radius, too few segments, a non-unit axis ...) throw InputError naming the
// generator.
#include <Eigen/Core>

#include "orthosim/mesh/triangle_mesh.hpp"

namespace orthosim::mesh {

/// Icosahedron subdivided `subdivisions` times (0..9), vertices on the sphere:
/// 20·4^s triangles (s = 6 → 81,920, the size of the dissertation's pelvis, Table 5-1).
TriangleMesh make_icosphere(const Eigen::Vector3d& centre, double radius, int subdivisions);

/// Latitude–longitude sphere: `slices` ≥ 3 around the z axis, `stacks` ≥ 2 from pole (+z) to
/// pole (−z); 2·slices·(stacks − 1) triangles.
TriangleMesh make_uv_sphere(const Eigen::Vector3d& centre, double radius, int slices, int stacks);

/// Axis-aligned box between `min` and `max` (each component of max > min): 8 vertices, 12
/// triangles.
TriangleMesh make_box(const Eigen::Vector3d& min, const Eigen::Vector3d& max);

/// Capped cylinder from `base_centre` along `axis_unit` (unit length) for `height`, `segments`
/// ≥ 3 around: the caps are fans about a centre vertex; 4·segments triangles.
TriangleMesh make_cylinder(const Eigen::Vector3d& base_centre, const Eigen::Vector3d& axis_unit,
                           double radius, double height, int segments);

/// The solid between two concentric spheres (0 < inner_radius < outer_radius), kept for polar
/// angles θ ∈ [0, max_polar_angle_deg] measured from +z (0 < max ≤ 180). At 180 it is a hollow
/// ball (two closed surfaces); below 180 it is a cap whose outer and inner surfaces are joined
/// by a rim at θ = max (a flat annulus in the plane z = 0 at 90°: a hemispherical cup opening
/// towards −z). Normals point out of the solid, so the inner surface faces the centre.
/// `resolution` ≥ 3 is the number of segments around z; the polar direction gets
/// ⌈resolution/2 · max/180⌉ (at least 1) rings of quads on each surface.
TriangleMesh make_spherical_shell(const Eigen::Vector3d& centre, double inner_radius,
                                  double outer_radius, int resolution,
                                  double max_polar_angle_deg = 180.0);

}  // namespace orthosim::mesh
