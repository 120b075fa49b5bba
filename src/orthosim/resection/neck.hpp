#pragma once
// Femoral neck measures for the resection report: the neck axis, the minimum cross-section area
// of the neck (over-resection weakens the neck and risks a fracture, §1.1) and the clock
// position of a point on the head–neck junction (12 superior, 3 anterior on both sides, as the
// acetabular clock of rom/joint.hpp).
#include <string>
#include <vector>

#include <Eigen/Core>

#include "orthosim/anatomy/frames.hpp"
#include "orthosim/mesh/triangle_mesh.hpp"

namespace orthosim::resection {

struct NeckAxis {
  Eigen::Vector3d head_centre = Eigen::Vector3d::Zero();  ///< femur coordinates
  Eigen::Vector3d axis = Eigen::Vector3d::UnitX();         ///< unit, head centre → neck
  double head_radius_mm = 0;
};

/// The neck axis as the mean direction, from the head centre, of the femur surface (area
/// weighted) in the shell 1.3–1.6 head radii from it: beyond the head and any cam lesion of the
/// junction, short of the trochanters. InputError(source) when the shell holds no surface.
NeckAxis estimate_neck_axis(const mesh::TriangleMesh& femur, const Eigen::Vector3d& head_centre,
                            double head_radius_mm, const std::string& source = "femur");

struct NeckSection {
  double min_area_mm2 = 0;
  double distance_mm = 0;  ///< from the head centre along the axis, where the minimum is
};

/// Cross-section areas of the femur (neck_sections, 360 rays) in planes perpendicular to the
/// axis at 1.0–1.8 head radii from the head centre (0.5 mm apart). The smallest is returned.
/// It does not see a resection at the head–neck junction (0.5–1.0 R): measure_resection
/// (metrics.hpp) scans from the junction.
/// The rays start at `reference` (any direction not along the axis, e.g. the femoral frame's
/// superior axis: 12 o'clock) so that the sampled directions follow the bone, not the file axes.
NeckSection minimum_neck_section(const mesh::TriangleMesh& femur, const NeckAxis& axis,
                                 const Eigen::Vector3d& reference);

/// Sections of the femur by planes perpendicular to the axis at `distances_mm` from the head
/// centre: in each, the rays from the axis point to their first crossing of the section (the
/// neck is star-shaped about its axis; other pieces the plane cuts, e.g. a trochanter, are not
/// counted; only facets with a corner within 2 head radii of the axis point are cut).
struct NeckSections {
  std::vector<double> distance_mm;
  /// ½∮ρ(φ)² dφ over the rays; NaN when some ray meets no wall (the plane leaves the bone).
  std::vector<double> area_mm2;
  int rays = 360;
  /// rho_mm[plane · rays + k]: ray k at angle 2πk/rays from `up` towards `front` (infinity: no
  /// wall). With up = 12 o'clock and front = 3 o'clock, ray k is at clock angle 360k/rays.
  std::vector<float> rho_mm;
};

/// `up` and `front`: orthonormal, perpendicular to the axis. The planes run in parallel.
NeckSections neck_sections(const mesh::TriangleMesh& femur, const NeckAxis& axis, const Eigen::Vector3d& up,
                           const Eigen::Vector3d& front, const std::vector<double>& distances_mm, int rays = 360);

/// Clock hours (12 superior, 3 anterior, both sides) of a point about the neck axis, with the
/// femoral frame giving superior (z) and anterior (−y on a left hip, +y on a right hip).
double neck_clock_hours(const Eigen::Vector3d& p_femur, const NeckAxis& axis,
                        const anatomy::HipFrames& frames);

}  // namespace orthosim::resection
