#pragma once
// Removing a solid from the femur surface without re-sampling the rest of it: the femur minus
// the resection volume, as a mesh that keeps every original facet away from the cut.
//
// Triangles near the solid are refined by conforming longest-edge bisection (mesh/remesh.hpp:
// the neighbour across a split edge is split at the same midpoint, so no T-junction appears)
// down to `max_edge_mm`;
// then every vertex inside the solid is moved along the gradient of the solid's signed distance
// onto its boundary (a few Newton steps p ← p − u(p)·∇u(p)). The topology does not change, so a
// closed manifold femur stays closed and manifold; facets away from the cut are untouched, so
// the closed loop's "after" simulation differs from "before" only where bone was removed.
// Known limit: a straight edge between a vertex on the cut floor and one outside can cut the
// corner of the solid by up to ≈ max_edge/2 at the rim — the safety margin absorbs it, and the
// closed loop measures whatever is left.
#include <cstddef>
#include <functional>

#include <Eigen/Core>

#include "orthosim/mesh/triangle_mesh.hpp"

namespace orthosim::resection {

/// Signed distance of the solid to remove (negative inside); writes the unit gradient when
/// `gradient` is not null.
using SolidField = std::function<double(const Eigen::Vector3d& p, Eigen::Vector3d* gradient)>;

struct CarveOptions {
  double max_edge_mm = 0.35;  ///< edge length of the refined facets near the cut
  int newton_steps = 6;
};

struct CarveReport {
  std::size_t refined_splits = 0;     ///< edges bisected
  std::size_t moved_vertices = 0;     ///< vertices moved onto the cut surface
  std::size_t flipped_triangles = 0;  ///< facets whose normal turned by more than 90° (folds)
  double max_residual_mm = 0;         ///< largest −u left at a moved vertex (0 when converged)
};

/// `near(p)`: a cheap conservative test "p may be within a few voxels of the solid" selecting
/// the zone to refine; `solid` gives the exact field. The femur is welded first (STL soups).
mesh::TriangleMesh carve(const mesh::TriangleMesh& femur, const SolidField& solid,
                         const std::function<bool(const Eigen::Vector3d&)>& near,
                         const CarveOptions& options = {}, CarveReport* report = nullptr);

}  // namespace orthosim::resection
