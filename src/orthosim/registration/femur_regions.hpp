#pragma once
// Access regions of FAI arthroscopy on the proximal femur (§4.2, Fig. 4-4) as documented
// geometric rules (docs/registration.md), region-labelled pattern generation, the region of
// interest along the long axis and the default TRE targets.
//
// The rules use the femur's landmarks: the femoral head centre (FHC) and radius r, the neck
// axis n (unit, from the head towards the neck), and the anatomical directions of the
// dissertation's frame (X lateral for a left hip, Y posterior, Z superior). For a surface point
// x, t = (x − FHC)·n is its distance along the neck axis and ψ its clock angle around the neck
// (0° = 12 o'clock superior, 90° = 3 o'clock anterior, on both sides).
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "orthosim/mesh/triangle_mesh.hpp"
#include "orthosim/registration/pattern.hpp"
#include "orthosim/spatial/point_mesh_query.hpp"

namespace orthosim::registration {

struct ProximalFemur {
  Eigen::Vector3d head_centre = Eigen::Vector3d::Zero();
  double head_radius = 24.0;
  Eigen::Vector3d neck_axis = Eigen::Vector3d(1, 0, -1).normalized();  ///< head → neck
  Eigen::Vector3d superior = Eigen::Vector3d::UnitZ();
  Eigen::Vector3d lateral = Eigen::Vector3d::UnitX();
  Eigen::Vector3d anterior = -Eigen::Vector3d::UnitY();

  /// Clock angle ψ (degrees, (−180, 180]) of `x` around the neck axis: 0 superior, 90 anterior.
  double clock_deg(const Eigen::Vector3d& x) const;
  /// Distance of `x` along the neck axis from the head centre (mm).
  double neck_distance(const Eigen::Vector3d& x) const;
};

/// The parameters of the region rules, in multiples of the head radius r and in degrees.
struct RegionRules {
  // direct: the anterosuperior head–neck junction seen through the arthroscope: t ∈
  // [0.55r, 1.3r], ψ ∈ [0°, 90°] (12 to 3 o'clock), the surface facing away from the neck axis.
  double direct_t_min = 0.55, direct_t_max = 1.3, direct_clock_min = 0.0, direct_clock_max = 90.0;
  // intermediate: the zone around it, reached with extra arthroscope manoeuvring:
  // t ∈ [0.25r, 1.8r], ψ ∈ [−45°, 135°] (10:30 to 4:30), not direct, radial distance from the
  // neck axis < 1.25r (head and neck only, not the trochanter).
  double intermediate_t_min = 0.25, intermediate_t_max = 1.8, intermediate_clock_min = -45.0,
         intermediate_clock_max = 135.0, intermediate_radial_max = 1.25;
  // lateral: the lateral face of the proximal femur reached percutaneously: the outward normal
  // within acos(0.6) ≈ 53° of lateral, at least 1.2r lateral of the FHC, between 0.3r and
  // 3.5r below it.
  double lateral_normal_min = 0.6, lateral_offset_min = 1.2, lateral_below_min = 0.3,
         lateral_below_max = 3.5;
};

/// The region of surface point `x` with outward unit normal `normal` (unspecified: none).
Region classify_point(const ProximalFemur& femur, const Eigen::Vector3d& x, const Eigen::Vector3d& normal,
                      const RegionRules& rules = {});

/// Area-weighted outward vertex normals (unit; zero for an unused vertex).
std::vector<Eigen::Vector3d> vertex_normals(const mesh::TriangleMesh& mesh);

/// Region of every vertex.
std::vector<Region> classify_vertices(const mesh::TriangleMesh& mesh, const ProximalFemur& femur,
                                      const RegionRules& rules = {});

/// Estimates the femur landmarks from the mesh and the FHC (docs/registration.md): superior
/// = +z, lateral = ±x towards the bulk of the bone, anterior = −y; r = median distance from the
/// FHC of the vertices within 35° of superior (the head's dome) and within 60 mm; n = direction
/// from the FHC to the centroid of the lateral vertices 1.3r–1.9r from it (the neck).
ProximalFemur estimate_proximal_femur(const mesh::TriangleMesh& mesh, const Eigen::Vector3d& head_centre,
                                      const std::string& source = "femur");

/// A region-labelled pattern of `points` mesh vertices: split evenly between `regions` (in the
/// given order; the first ones get the remainder), spread within each region by farthest-point
/// sampling from a start vertex drawn with `seed`. InputError naming `source` when a region
/// has fewer candidates than points asked of it.
Pattern generate_pattern(const mesh::TriangleMesh& mesh, const ProximalFemur& femur,
                         std::span<const Region> regions, int points, std::uint64_t seed,
                         const RegionRules& rules = {}, const std::string& source = "femur");

/// The default TRE targets: the head–neck junction (on the head surface 40° from the neck axis)
/// at 12:00, 1:30 and 3:00 — the anterosuperior zone where a cam is resected — projected to
/// the surface.
std::vector<Eigen::Vector3d> default_targets(const spatial::PointMeshQuery& surface, const ProximalFemur& femur);

/// Triangles whose centroid lies between `lower` and `upper` along z (the long axis, §4.2).
std::vector<std::int32_t> roi_triangles(const mesh::TriangleMesh& mesh, double lower, double upper);

}  // namespace orthosim::registration
