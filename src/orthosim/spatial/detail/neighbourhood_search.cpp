// Closest points through a point's remembered neighbourhood (NeighbourhoodCache): the list
// answers exactly whenever d + s ≤ radius; otherwise the hierarchy does, warm-started.
#include "orthosim/spatial/detail/mesh_index.hpp"

#include <cmath>
#include <limits>

namespace orthosim::spatial::detail {

[[gnu::flatten]] MeshPointResult MeshIndex::closest_point(const Eigen::Vector3d& p, NeighbourhoodCache& cache,
                                                          double margin) const {
  // The closest listed triangle, when the list was scanned: the search's first bound on a miss.
  MeshPointResult start;
  std::int32_t start_slot = -1;
  if (cache.radius >= 0) {
    const double s = (p - cache.centre).norm();
    if (s < cache.radius) {
      // In order of distance from the centre: once |c − T| − s exceeds the best distance, this
      // triangle and every later one are farther from p than the best (triangle inequality).
      const double slack = 1e-9 * (1.0 + p.cwiseAbs().maxCoeff());
      MeshPointResult& best = start;
      std::int32_t& best_slot = start_slot;
      double bound = std::numeric_limits<double>::infinity();
      for (const NeighbourhoodCache::Entry& e : cache.entries) {
        if (static_cast<double>(e.lower) - s > bound + slack) break;
        const Corners& c = corners_[static_cast<std::size_t>(e.slot)];
        if (take_if_closer(geometry::closest_point_on_triangle(p, c.a, c.b, c.c), e.slot, best, best_slot)) {
          bound = std::sqrt(best.squared_distance);
        }
      }
      // Exact when d + s ≤ radius (with room for the rounding of d and s).
      if (best_slot >= 0 && bound + s + slack <= cache.radius) {
        best.triangle = triangle_of_slot_[static_cast<std::size_t>(best_slot)];
        cache.last_triangle = best.triangle;
        cache.previous = p;
        cache.has_previous = true;
        return best;
      }
    }
  }
  const double moved = cache.has_previous ? (p - cache.previous).norm() : std::numeric_limits<double>::infinity();
  // Warm-started from the closest of: the listed triangles scanned above (a point coming back
  // near its list, on the pass after a perturbed start's first, far one), the previous answer
  // and, when the list was not scanned, the triangle the point settled on (its first entry).
  auto consider = [&](std::int32_t slot) {
    if (slot == start_slot) return;
    const Corners& c = corners_[static_cast<std::size_t>(slot)];
    take_if_closer(geometry::closest_point_on_triangle(p, c.a, c.b, c.c), slot, start, start_slot);
  };
  const bool scanned = start_slot >= 0;
  if (contains_triangle(cache.last_triangle)) {
    consider(slot_of_triangle_[static_cast<std::size_t>(cache.last_triangle)]);
  }
  if (!scanned && cache.radius >= 0 && !cache.entries.empty()) consider(cache.entries.front().slot);
  if (start_slot >= 0) start.triangle = triangle_of_slot_[static_cast<std::size_t>(start_slot)];
  const MeshPointResult r = search(p, start, start_slot);
  cache.last_triangle = r.triangle;
  cache.previous = p;
  cache.has_previous = true;
  // A neighbourhood pays off once the point has settled (moves less than the margin per
  // query); while it travels, the warm-started hierarchy search alone is cheaper, and the
  // list it settled in before is kept for when it comes back.
  if (moved < margin) {
    cache.centre = p;
    cache.radius = std::sqrt(r.squared_distance) + margin;
    collect(p, cache.radius * cache.radius, cache.entries);
    ++cache.rebuilds;
    // A point that settles far off the surface would get a shell of hundreds of triangles,
    // nearly all of which every later query would test: the hierarchy answers it better.
    if (cache.entries.size() > NeighbourhoodCache::kMaxEntries) {
      cache.radius = -1;
      cache.entries.clear();
    }
  }
  return r;
}

}  // namespace orthosim::spatial::detail
