#pragma once
// The dissertation's surface fit of the resection point cloud (§5.2 end, Fig. 5-17 B–C): the
// Ball-Pivoting Algorithm (Bernardini et al. 1999, through Open3D's
// TriangleMesh::CreateFromPointCloudBallPivoting) on points with their surface normals, a
// checked closure of what it leaves open, then Taubin smoothing (Taubin 1995: alternating
// positive and negative Laplacian steps, which does not shrink the surface the way plain
// Laplacian smoothing does). Open3D stays inside ball_pivoting.cpp (DESIGN.md: heavy headers
// behind small interfaces).
//
// Closure: ball pivoting leaves a hole wherever no ball of the given radii rests on three points
// without containing another (a sharp crease, a gap in the sampling). Each hole is a loop of
// boundary edges; edges used by more than two facets are removed first (Open3D's
// RemoveNonManifoldEdges), then every loop is closed by a fan to its centroid (a triangle for a
// loop of three), oriented like its neighbours; a vertex where several fans of facets meet at a
// point (a bow-tie) gets one copy per fan. The result is checked — watertight, manifold,
// consistently oriented, positive volume — and reported, never assumed: a surface that cannot be
// closed, or whose holes are larger than the caller allows, is a ComputationError naming why.
#include <cstddef>
#include <vector>

#include <Eigen/Core>

#include "orthosim/mesh/triangle_mesh.hpp"

namespace orthosim::resection {

struct BallPivotingOptions {
  /// Ball radii, increasing (Bernardini et al.: a radius slightly above the sampling spacing,
  /// then larger ones to bridge sparser parts). Must not be empty.
  std::vector<double> radii_mm;
  int smoothing_iterations = 10;  ///< Taubin steps after the closure (0: none)
  /// A hole whose boundary loop is longer than this is not repaired: ComputationError.
  double max_hole_perimeter_mm = 1e9;
};

struct BallPivotingResult {
  mesh::TriangleMesh mesh;  ///< closed, manifold, outward (the points' normals' side), smoothed
  std::size_t points = 0;
  std::size_t bpa_triangles = 0;              ///< as pivoted
  std::size_t bpa_boundary_edges = 0;         ///< holes left by ball pivoting (0: closed as pivoted)
  std::size_t non_manifold_triangles_removed = 0;
  std::size_t holes_filled = 0;
  std::size_t bowtie_vertices_split = 0;      ///< vertices where several fans met, one copy per fan
  std::size_t fill_triangles = 0;
  double largest_hole_perimeter_mm = 0;       ///< of the holes filled
  double fill_area_mm2 = 0;                   ///< area of the fans, before smoothing
  double area_mm2 = 0;                        ///< of the final surface
};

/// Fits, closes and smooths. `points` must be distinct (ball pivoting's vertices are the input
/// points). `normals` (unit, one per point, pointing out of the enclosed
/// volume) come from the surfaces the points were sampled on. InputError for mismatched sizes or
/// empty radii; ComputationError when the surface cannot be closed (see the top of this file).
BallPivotingResult ball_pivoting_surface(const std::vector<Eigen::Vector3d>& points,
                                         const std::vector<Eigen::Vector3d>& normals,
                                         const BallPivotingOptions& options);

/// Boundary loops of an oriented mesh closed by fans to their centroids (in place): the closure
/// step of ball_pivoting_surface, exposed for tests. Returns the number of loops filled;
/// `perimeters` (when given) receives each loop's length.
std::size_t fill_boundary_loops(mesh::TriangleMesh& surface, std::vector<double>* perimeters = nullptr);

}  // namespace orthosim::resection
