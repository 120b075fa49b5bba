#pragma once
// The dissertation's resection volume (§5.2 end, §5.3, Figs. 5-14 to 5-17), `--method seed`:
// the bone the pelvis occupies between the pathologic angle θp and the angle to restore θt,
// described by points on its boundary and fitted by ball pivoting (ball_pivoting.hpp).
//
//  1. Contacts at `step_deg` increments from the first impinging step to θt (Fig. 5-14, 5-16):
//     the triangle pairs of the two bones that touch at each increment.
//  2. The boundary of the volume, sampled on the meshes at one spacing (no point sampled twice):
//     the lid is the femur surface that lies inside the pelvis at some increment (the femur
//     triangles in contact, and their neighbours while they stay inside); the bottom is the
//     pelvis surface at the end pose θt that lies inside the femur (the dissertation's
//     projection of the collision points onto the cone's hollow side, Fig. 5-15B — every pelvis
//     triangle placed there once, rather than the same vertex once per increment). Normals
//     are the meshes' outward face normals: the femur's on the lid, the pelvis's on the bottom
//     (both point out of femur ∩ pelvis).
//  3. Ball pivoting on those points, a checked closure, Taubin smoothing (Fig. 5-17 B–C).
//  4. The closed surface dilated by the touching threshold plus the reconstruction error (the
//     largest distance by which a sampled boundary point lies outside the fitted surface), so
//     that the removed solid contains every sample grown by the threshold the closed loop tests.
//  5. The solid's signed distance for the planner's level-set carve (carve.hpp), and its level
//     set clipped by the femur, S = max(solid, F), for regions and the resection mesh.
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "orthosim/anatomy/frames.hpp"
#include "orthosim/collision/collision.hpp"
#include "orthosim/mesh/triangle_mesh.hpp"
#include "orthosim/resection/carve.hpp"
#include "orthosim/resection/swept_volume.hpp"
#include "orthosim/rom/motion.hpp"

namespace orthosim::resection {

/// One target motion of the seed method: collision points from the first impinging 1° step
/// (the dissertation's pathologic angle θp) to the target θt.
struct SeedSweep {
  rom::Motion motion;
  double first_deg = 0;   ///< first impinging step of the ROM search
  double target_deg = 0;
};

struct SeedOptions {
  double step_deg = 1.0;       ///< the dissertation's increment
  double threshold_mm = 0.1;   ///< touching threshold of the collision test (and of the closed loop)
  int smoothing_iterations = 10;  ///< Taubin smoothing of the ball-pivoting surface (Fig. 5-17C)
  double voxel_mm = 0.25;      ///< level-set voxel of the resection field
  /// Spacing of the boundary samples, the same on both bones. Ball radii are 1.25, 2 and 3 times
  /// it (every surface point lies within ≈ 1.1 spacings of a sample, see seed_method.cpp).
  double sample_spacing_mm = 0.3;
  /// Holes of the ball-pivoting surface longer than this many spacings around are not repaired
  /// (ComputationError): the cloud did not describe a closed volume there.
  double max_hole_spacings = 200;
};

struct SeedDetails {
  std::size_t collision_points = 0;   ///< femur and pelvis point of every contact, stacked over the increments (Fig. 5-14)
  std::size_t projected_points = 0;   ///< bottom samples: pelvis surface at the end pose inside the femur (Fig. 5-15B)
  std::size_t lid_points = 0;         ///< lid samples: femur surface inside the pelvis at some increment
  std::size_t cloud_points = 0;       ///< both, fed to ball pivoting
  std::size_t lid_triangles = 0;      ///< femur triangles sampled (each once)
  std::size_t bottom_triangles = 0;   ///< pelvis triangles sampled at the end pose (each once)
  double sample_spacing_mm = 0;
  std::vector<double> ball_radii_mm;
  std::size_t bpa_triangles = 0;       ///< as pivoted
  std::size_t bpa_boundary_edges = 0;  ///< holes left by ball pivoting (0: closed as pivoted)
  std::size_t non_manifold_triangles_removed = 0;
  std::size_t holes_filled = 0;        ///< boundary loops closed by fans (ball_pivoting.hpp)
  double largest_hole_perimeter_mm = 0;
  double fill_area_mm2 = 0;            ///< area of the fans closing the holes
  double surface_area_mm2 = 0;         ///< of the closed, smoothed surface
  bool closed = false;                 ///< the surface is watertight, manifold and outward (checked)
  std::string closure;                 ///< "closed as pivoted" or "repaired: N holes filled"
  double surface_volume_mm3 = 0;       ///< enclosed by the closed surface, before dilation
  std::size_t validation_points = 0;   ///< samples plus the pelvis inside the femur half-way between increments
  double reconstruction_error_mm = 0;  ///< largest distance of a validation point outside the closed surface
  double dilation_mm = 0;              ///< threshold + reconstruction error
  double closure_voxel_mm = 0;         ///< voxel of the resection field
  mesh::TriangleMesh bpa_surface;      ///< the closed, smoothed surface, before dilation
};

/// The seed method's resection: its level set (regions, the meshed resection), the solid's
/// signed distance (negative inside, femur coordinates, exact, with gradient) for carving the
/// femur, and the details.
struct SeedResection {
  SeedDetails details;
  std::vector<std::size_t> poses;     ///< increments per sweep
  std::optional<SweptField> field;    ///< S = max(solid, F); unset when no bone is in contact
  SolidField solid;                   ///< the dilated closed surface (unset with `field`)
};

/// §5.2 end, Figs. 5-14 to 5-17, as described at the top of this file. InputError for bad
/// options; ComputationError when ball pivoting gives no closable surface (ball_pivoting.hpp).
SeedResection seed_resection(const collision::Body& pelvis, const collision::Body& femur,
                             const anatomy::HipFrames& frames, const std::vector<SeedSweep>& sweeps,
                             const SeedOptions& options);

}  // namespace orthosim::resection
