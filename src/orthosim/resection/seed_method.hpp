#pragma once
// The dissertation's surface fit of the resection point cloud (§5.2 end, Fig. 5-17): ball
// pivoting (Bernardini et al. 1999; Open3D's TriangleMesh::CreateFromPointCloudBallPivoting)
// with radii from the point spacing, then smoothing (Taubin, which does not shrink the surface
// the way plain Laplacian smoothing does). Open3D stays inside seed_method.cpp.
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "orthosim/anatomy/frames.hpp"
#include "orthosim/collision/collision.hpp"
#include "orthosim/mesh/triangle_mesh.hpp"
#include "orthosim/resection/carve.hpp"
#include "orthosim/resection/swept_volume.hpp"
#include "orthosim/rom/motion.hpp"

namespace orthosim::resection {

struct BallPivotingOptions {
  double downsample_mm = 0.3;   ///< voxel down-sampling of the cloud before fitting
  int smoothing_iterations = 10;
};

struct BallPivotingResult {
  mesh::TriangleMesh mesh;      ///< welded, normals outward (away from the cloud's centroid)
  std::vector<double> radii_mm;
  std::size_t points = 0;       ///< after down-sampling
  double spacing_mm = 0;        ///< mean nearest-neighbour distance
};

BallPivotingResult ball_pivoting_surface(const std::vector<Eigen::Vector3d>& cloud,
                                         const BallPivotingOptions& options = {});

/// Generalised winding number of a (possibly open) triangle surface at p (Jacobson et al.
/// 2013): ≈ 1 inside a closed outward surface, 0 outside, in between near holes.
double winding_number(const mesh::TriangleMesh& surface, const Eigen::Vector3d& p);

/// One target motion of the seed method: collision points from the first impinging 1° step
/// (the dissertation's pathologic angle θp) to the target θt.
struct SeedSweep {
  rom::Motion motion;
  double first_deg = 0;   ///< first impinging step of the ROM search
  double target_deg = 0;
};

struct SeedOptions {
  double step_deg = 1.0;       ///< the dissertation's increment
  double threshold_mm = 0.1;   ///< touching threshold of the collision test
  int smoothing_iterations = 10;
  double voxel_mm = 0.25;      ///< level-set voxel of the plan
};

struct SeedDetails {
  std::size_t collision_points = 0;   ///< femur and pelvis point of every contact, stacked over the 1° increments (Fig. 5-14)
  std::size_t projected_points = 0;   ///< pelvis points placed at the end pose (Fig. 5-15B)
  std::size_t cloud_points = 0;       ///< after down-sampling, fed to ball pivoting
  std::vector<double> ball_radii_mm;
  std::size_t bpa_triangles = 0;
  std::size_t bpa_boundary_edges = 0;  ///< holes left by ball pivoting (0: closed)
  double closure_voxel_mm = 0;
  mesh::TriangleMesh bpa_surface;      ///< smoothed ball-pivoting surface, as fitted
};

/// The seed method's resection: its level set (regions, the meshed resection), the solid's
/// signed distance (negative inside, femur coordinates) for carving the femur, and the details.
struct SeedResection {
  SeedDetails details;
  std::vector<std::size_t> poses;     ///< increments per sweep
  std::optional<SweptField> field;    ///< unset when ball pivoting gave no surface
  SolidField solid;
  /// Set when the femur minus the solid is re-sampled here rather than carved by the planner.
  std::optional<mesh::TriangleMesh> femur_resected;
};

/// §5.2 end, Figs. 5-14 to 5-17: collision points at `step_deg` increments over every sweep,
/// closed at the end pose, fitted by ball pivoting, closed as a level set.
SeedResection seed_resection(const collision::Body& pelvis, const collision::Body& femur,
                             const anatomy::HipFrames& frames, const std::vector<SeedSweep>& sweeps,
                             const SeedOptions& options);

}  // namespace orthosim::resection
