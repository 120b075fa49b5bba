#pragma once
// The dissertation's surface fit of the resection point cloud (§5.2 end, Fig. 5-17): ball
// pivoting (Bernardini et al. 1999; Open3D's TriangleMesh::CreateFromPointCloudBallPivoting)
// with radii from the point spacing, then smoothing (Taubin, which does not shrink the surface
// the way plain Laplacian smoothing does). Open3D stays inside seed_method.cpp.
#include <vector>

#include <Eigen/Core>

#include "orthosim/mesh/triangle_mesh.hpp"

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

}  // namespace orthosim::resection
