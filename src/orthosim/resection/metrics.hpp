#pragma once
// What a resection does to the femur, measured on the resected mesh against the original (issue
// 22: figures that respond to the resection, and say so when they cannot).
//
//  - Alpha angle per clock position (Nötzli et al. 2002, dissertation §2.2, Fig. 2-8), 24
//    positions half an hour apart, before and after, both in the PRE-operative head sphere and
//    neck axis (anatomy::AlphaAngleOptions::frame): a resection on one side of the neck would
//    otherwise tilt the fitted axis and move every clock plane. Plus the maximum of the fine
//    clock sweep, before and after.
//  - Head–neck offset and offset ratio per clock position (Eijer et al. 2001, J Orthop Trauma
//    15:475): offset = head radius − the neck's radius in that direction at its waist, i.e. the
//    smallest distance from the neck axis to the surface along that clock hand over the planes
//    beyond the head–neck junction; ratio = offset / head diameter (Eijer: about 0.21 on normal
//    hips, 0.13 on impinging ones). 3 o'clock is anterior on both sides.
//  - Neck cross-sections in planes perpendicular to the neck axis from 0.5 to 1.8 head radii
//    (0.5 mm apart), before and after, so that a resection at the junction (0.5–1.0 R) is seen:
//    the section at the junction, the smallest beyond it, and the section through each
//    resection region's centroid. Areas as in minimum_neck_section (neck.hpp): the region seen
//    from the axis point, ½∮ρ² over 360 rays. The junction is where the head's sphere meets a
//    neck of the pre-operative waist's mean radius r_w: √(R² − r_w²) from the head centre.
//  - A depth map: every vertex of the resected femur, its distance to the original surface
//    (0 where untouched: below 1 µm), and the largest.
//  - What cannot change by construction: a figure whose plane, ray or clock no removed or added
//    surface crosses (both meshes compared vertex by vertex with the other's surface), or, for
//    the alpha angle, whose clock plane was cut only beyond radius + max(threshold, lesion
//    height), where point A cannot move (the shelf at 26.5 mm on a 24-mm head).
//
// One frame for every figure: the head sphere and the neck axis that anatomy::measure_head_neck
// fits on the ORIGINAL femur (a robust sphere on the articular cap; the axis through the centre
// of the neck's narrowest section, which a cam at the junction does not move), the same that
// `orthosim anatomy alpha` measures in. The resection's NeckAxis (neck.hpp: the mean direction
// of the surface 1.3–1.6 R out) leans towards a cam: on the cam phantom it made the cam side's
// offset larger than the healthy femur's.
#include <array>
#include <filesystem>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "orthosim/anatomy/frames.hpp"
#include "orthosim/mesh/triangle_mesh.hpp"
#include "orthosim/resection/neck.hpp"

namespace orthosim::resection {

struct ResectionMetricsInput {
  const mesh::TriangleMesh* before = nullptr;  ///< the original femur (femur coordinates)
  const mesh::TriangleMesh* after = nullptr;   ///< the resected femur, same coordinates
  anatomy::HipFrames frames;                   ///< femoral frame: superior, anterior, side
  std::vector<Eigen::Vector3d> region_centroids_mm;  ///< one section through each
  std::string source = "femur";                ///< names the inputs in errors
};

/// A figure before and after (NaN where it could not be measured).
struct BeforeAfter {
  double before = std::numeric_limits<double>::quiet_NaN();
  double after = std::numeric_limits<double>::quiet_NaN();
};

struct ClockMetrics {
  double clock_h = 0;   ///< 0 (12 o'clock), 0.5, …, 11.5
  BeforeAfter alpha_deg;
  BeforeAfter offset_mm;
  BeforeAfter offset_ratio;
  BeforeAfter waist_distance_mm;  ///< along the neck axis, where the offset's waist is
  bool alpha_unchanged = false;   ///< cannot change by construction (unchanged_by_construction)
  bool offset_unchanged = false;
};

struct SectionPlane {
  double distance_mm = 0;  ///< from the head centre along the neck axis
  BeforeAfter area_mm2;
  bool unchanged = false;  ///< no surface changed in this plane
};

struct ResectionMetrics {
  // The pre-operative frame of every figure.
  Eigen::Vector3d head_centre_mm = Eigen::Vector3d::Zero();
  double head_radius_mm = 0;
  Eigen::Vector3d neck_axis = Eigen::Vector3d::UnitX();  ///< unit, head centre → neck

  // Alpha angle.
  BeforeAfter alpha_threshold_mm;  ///< radius + this is where the contour "leaves the head"
  BeforeAfter alpha_max_deg;       ///< over the fine clock sweep
  BeforeAfter alpha_max_clock_h;
  std::vector<std::string> alpha_warnings;  ///< from the measurements, prefixed before/after

  std::vector<ClockMetrics> clocks;  ///< 24 positions, 12:00 first
  ClockMetrics anterior;             ///< 3 o'clock (a copy of clocks[6])

  // Neck sections.
  double section_step_mm = 0.5;
  double junction_mm = 0;        ///< √(R² − r_w²)
  double waist_radius_mm = 0;    ///< r_w = √(A/π) of the pre-operative narrowest section
  std::vector<SectionPlane> sections;  ///< 0.5–1.8 R
  SectionPlane at_junction;
  SectionPlane min_before;  ///< the smallest before, at or beyond the junction
  SectionPlane min_after;   ///< the smallest after, at or beyond the junction
  std::vector<SectionPlane> at_regions;  ///< through each region centroid, in input order

  // Depth map (one value per vertex of `after`).
  std::vector<float> depth_mm;
  double max_depth_mm = 0;
  Eigen::Vector3d max_depth_at_mm = Eigen::Vector3d::Zero();
  std::size_t changed_vertices_after = 0;   ///< deeper than 1 µm
  std::size_t changed_vertices_before = 0;  ///< original vertices farther than 1 µm from `after`

  std::vector<std::string> unchanged_by_construction;
  double time_ms = 0;
};

/// Measures everything above. InputError(input.source, …) when a mesh is missing or empty, or
/// the original femur's head, neck or a closed neck section cannot be found; an alpha angle the
/// resected femur does not give is NaN with a warning.
ResectionMetrics measure_resection(const ResectionMetricsInput& input);

/// For every vertex of `resected`, its distance to the surface of `original` (mm), 0 below
/// 1 µm (untouched: carve's refined facets lie on the original ones). In parallel.
std::vector<float> resection_depth_map(const mesh::TriangleMesh& original, const mesh::TriangleMesh& resected);

/// The figures as resection.json's "metrics" object (NaN as null; the depth map itself is not
/// included, only its maximum and counts: it goes to a mesh file, write_depth_ply).
nlohmann::json metrics_to_json(const ResectionMetrics& metrics);

/// The colour of a depth on the depth map (also used by the report): untouched bone is bone
/// coloured, removed bone from yellow (just below the surface) to dark red (at `max_depth_mm`).
std::array<float, 3> depth_colour(double depth_mm, double max_depth_mm);

/// Writes `mesh` with its depth map as binary little-endian PLY: per vertex float x, y, z,
/// float depth_mm and uchar red, green, blue (depth_colour); faces as uchar/int lists. Viewers
/// that read only the standard properties (ParaView, 3D Slicer, MeshLab) show the colours;
/// depth_mm is the scalar for scripts (plyfile, Open3D, trimesh). Atomic; InputError when the
/// sizes differ or the directory does not exist.
void write_depth_ply(const std::filesystem::path& path, const mesh::TriangleMesh& mesh,
                     const std::vector<float>& depth_mm);

struct DepthMesh {
  mesh::TriangleMesh mesh;
  std::vector<float> depth_mm;
};
/// Reads a file written by write_depth_ply (the header must list exactly its properties).
/// InputError naming the path for anything else or any inconsistency.
DepthMesh read_depth_ply(const std::filesystem::path& path);

}  // namespace orthosim::resection
