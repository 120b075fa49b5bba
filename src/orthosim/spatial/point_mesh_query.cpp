// PointMeshQuery: the public face of spatial/detail/ (MeshIndex and its search strategies),
// and the one place that chooses which strategy answers a tracked point.
#include "orthosim/spatial/point_mesh_query.hpp"

#include "orthosim/spatial/detail/mesh_index.hpp"

namespace orthosim::spatial {

PointMeshQuery::PointMeshQuery(const mesh::TriangleMesh& mesh, std::span<const std::int32_t> triangles,
                               const PointMeshQueryOptions& options, const std::string& source)
    : index_(std::make_shared<const detail::MeshIndex>(mesh, triangles, options, source)) {}

MeshPointResult PointMeshQuery::closest_point(const Eigen::Vector3d& p) const { return index_->closest_point(p); }

MeshPointResult PointMeshQuery::closest_point(const Eigen::Vector3d& p, std::int32_t hint) const {
  return index_->closest_point(p, hint);
}

MeshPointResult PointMeshQuery::closest_point(const Eigen::Vector3d& p, NeighbourhoodCache& cache,
                                              double margin) const {
  return index_->closest_point(p, cache, margin);
}

MeshPointResult PointMeshQuery::closest_point_near(const Eigen::Vector3d& p, std::int32_t hint) const {
  return index_->closest_point_near(p, hint);
}

MeshPointResult PointMeshQuery::closest_point_tracked(const Eigen::Vector3d& p, NeighbourhoodCache& cache,
                                                      const TrackedQueryPolicy& policy) const {
  // A point that keeps rebuilding its neighbourhood slides rather than comes back: the grid's
  // lists, shared by every point and query, answer it better from then on.
  const bool through_cache = policy.neighbourhood_cache && cache.rebuilds < policy.neighbourhood_rebuilds;
  const MeshPointResult r = through_cache         ? index_->closest_point(p, cache, policy.neighbourhood_margin_mm)
                            : policy.candidate_grid ? index_->closest_point_near(p, cache.last_triangle)
                                                    : index_->closest_point(p, cache.last_triangle);
  cache.last_triangle = r.triangle;
  return r;
}

void PointMeshQuery::prepare_grid() const { (void)index_->grid(); }

CandidateGridStats PointMeshQuery::grid_stats() const { return index_->grid_stats(); }

std::size_t PointMeshQuery::triangle_count() const { return index_->corners_.size(); }

std::size_t PointMeshQuery::node_count() const { return index_->nodes_.size(); }

bool PointMeshQuery::contains_triangle(std::int32_t t) const { return index_->contains_triangle(t); }

}  // namespace orthosim::spatial
