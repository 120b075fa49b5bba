#include "orthosim/spatial/point_mesh_query.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <string>

#include "orthosim/core/error.hpp"

namespace orthosim::spatial {

namespace {
// Squared distance from p to the box [lo, hi] (0 inside).
inline double box_distance2(const double* lo, const double* hi, const Eigen::Vector3d& p) {
  double d2 = 0;
  for (int k = 0; k < 3; ++k) {
    const double below = lo[k] - p[k];
    const double above = p[k] - hi[k];
    const double d = below > 0 ? below : (above > 0 ? above : 0.0);
    d2 += d * d;
  }
  return d2;
}
}  // namespace

PointMeshQuery::PointMeshQuery(const mesh::TriangleMesh& mesh, std::span<const std::int32_t> triangles,
                               const PointMeshQueryOptions& options, const std::string& source) {
  std::vector<std::int32_t> selected;
  if (triangles.empty()) {
    selected.resize(mesh.triangle_count());
    std::iota(selected.begin(), selected.end(), 0);
  } else {
    selected.assign(triangles.begin(), triangles.end());
  }
  if (selected.empty()) throw InputError(source, "no triangles to search (empty mesh or region of interest)");
  slot_of_triangle_.assign(mesh.triangle_count(), -1);
  std::vector<Eigen::Vector3d> centroids;
  centroids.reserve(selected.size());
  for (std::int32_t t : selected) {
    if (t < 0 || static_cast<std::size_t>(t) >= mesh.triangle_count()) {
      throw InputError(source, "triangle index " + std::to_string(t) + " is out of range");
    }
    const auto& tri = mesh.triangles[static_cast<std::size_t>(t)];
    for (int k = 0; k < 3; ++k) {
      const std::int32_t v = tri[static_cast<std::size_t>(k)];
      if (v < 0 || static_cast<std::size_t>(v) >= mesh.vertex_count()) {
        throw InputError(source, "triangle " + std::to_string(t) + " has vertex index " +
                                     std::to_string(v) + " out of range");
      }
      if (!mesh.vertices[static_cast<std::size_t>(v)].allFinite()) {
        throw InputError(source, "triangle " + std::to_string(t) + " has a non-finite vertex");
      }
    }
    centroids.push_back((mesh.corner(static_cast<std::size_t>(t), 0) + mesh.corner(static_cast<std::size_t>(t), 1) +
                         mesh.corner(static_cast<std::size_t>(t), 2)) / 3.0);
  }
  // Work on positions 0..n−1 of `selected`; the build permutes `order`.
  std::vector<std::int32_t> order(selected.size());
  std::iota(order.begin(), order.end(), 0);
  // Corners of each selected triangle, indexed like `selected`.
  std::vector<Corners> by_position(selected.size());
  for (std::size_t i = 0; i < selected.size(); ++i) {
    const std::size_t t = static_cast<std::size_t>(selected[i]);
    by_position[i] = {mesh.corner(t, 0), mesh.corner(t, 1), mesh.corner(t, 2)};
  }
  corners_ = by_position;  // bounds during the build read corners_ by position
  build(order, centroids, std::max(1, options.leaf_size));
  // Lay the triangles out in leaf order.
  corners_.resize(order.size());
  triangle_of_slot_.resize(order.size());
  for (std::size_t s = 0; s < order.size(); ++s) {
    const std::size_t i = static_cast<std::size_t>(order[s]);
    corners_[s] = by_position[i];
    triangle_of_slot_[s] = selected[i];
    slot_of_triangle_[static_cast<std::size_t>(selected[i])] = static_cast<std::int32_t>(s);
  }
}

void PointMeshQuery::build(std::vector<std::int32_t>& order, const std::vector<Eigen::Vector3d>& centroids,
                           int leaf_size) {
  // Top-down median split on the longest axis of the centroids' box. Both children of a node
  // are created together, so they sit side by side in nodes_.
  struct Task {
    std::int32_t node, begin, end;
  };
  nodes_.clear();
  nodes_.reserve(2 * order.size() / static_cast<std::size_t>(leaf_size) + 2);
  nodes_.push_back({});
  std::vector<Task> tasks{{0, 0, static_cast<std::int32_t>(order.size())}};
  while (!tasks.empty()) {
    const Task task = tasks.back();
    tasks.pop_back();
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
    Eigen::Vector3d hi = -lo, clo = lo, chi = hi;
    for (std::int32_t i = task.begin; i < task.end; ++i) {
      const std::size_t k = static_cast<std::size_t>(order[static_cast<std::size_t>(i)]);
      const Corners& c = corners_[k];
      lo = lo.cwiseMin(c.a).cwiseMin(c.b).cwiseMin(c.c);
      hi = hi.cwiseMax(c.a).cwiseMax(c.b).cwiseMax(c.c);
      clo = clo.cwiseMin(centroids[k]);
      chi = chi.cwiseMax(centroids[k]);
    }
    Node node{};
    for (int k = 0; k < 3; ++k) {
      node.lo[k] = lo[k];
      node.hi[k] = hi[k];
    }
    const std::int32_t n = task.end - task.begin;
    if (n <= leaf_size) {
      node.first = task.begin;
      node.count = n;
      nodes_[static_cast<std::size_t>(task.node)] = node;
      continue;
    }
    int axis = 0;
    const Eigen::Vector3d extent = chi - clo;
    extent.maxCoeff(&axis);
    const std::int32_t mid = task.begin + n / 2;
    std::nth_element(order.begin() + task.begin, order.begin() + mid, order.begin() + task.end,
                     [&](std::int32_t x, std::int32_t y) {
                       return centroids[static_cast<std::size_t>(x)][axis] <
                              centroids[static_cast<std::size_t>(y)][axis];
                     });
    const std::int32_t left = static_cast<std::int32_t>(nodes_.size());
    nodes_.push_back({});
    nodes_.push_back({});
    node.first = left;
    node.count = 0;
    nodes_[static_cast<std::size_t>(task.node)] = node;
    tasks.push_back({left + 1, mid, task.end});
    tasks.push_back({left, task.begin, mid});
  }
}

bool PointMeshQuery::contains_triangle(std::int32_t t) const {
  return t >= 0 && static_cast<std::size_t>(t) < slot_of_triangle_.size() &&
         slot_of_triangle_[static_cast<std::size_t>(t)] >= 0;
}

MeshPointResult PointMeshQuery::closest_point(const Eigen::Vector3d& p) const {
  return search(p, MeshPointResult{}, -1);
}

MeshPointResult PointMeshQuery::closest_point(const Eigen::Vector3d& p, std::int32_t hint) const {
  if (!contains_triangle(hint)) return search(p, MeshPointResult{}, -1);
  const std::int32_t slot = slot_of_triangle_[static_cast<std::size_t>(hint)];
  const Corners& c = corners_[static_cast<std::size_t>(slot)];
  const geometry::ClosestPointResult r = geometry::closest_point_on_triangle(p, c.a, c.b, c.c);
  MeshPointResult best{r.point, r.squared_distance, hint, r.feature};
  return search(p, best, slot);
}

MeshPointResult PointMeshQuery::closest_point(const Eigen::Vector3d& p, NeighbourhoodCache& cache,
                                             double margin) const {
  const double moved = cache.has_centre ? (p - cache.centre).norm() : std::numeric_limits<double>::infinity();
  if (cache.radius >= 0 && moved < cache.radius) {
    MeshPointResult best;
    std::int32_t best_slot = -1;
    for (const std::int32_t slot : cache.slots) {
      const Corners& c = corners_[static_cast<std::size_t>(slot)];
      const geometry::ClosestPointResult r = geometry::closest_point_on_triangle(p, c.a, c.b, c.c);
      if (r.squared_distance < best.squared_distance) {
        best.point = r.point;
        best.squared_distance = r.squared_distance;
        best.feature = r.feature;
        best_slot = slot;
      }
    }
    const double d = std::sqrt(best.squared_distance);
    // Exact when d + moved ≤ radius; used only while the list is not much larger than needed.
    if (best_slot >= 0 && d + moved <= cache.radius && cache.radius <= d + 2.0 * margin) {
      best.triangle = triangle_of_slot_[static_cast<std::size_t>(best_slot)];
      cache.last_triangle = best.triangle;
      return best;
    }
  }
  const MeshPointResult r = closest_point(p, cache.last_triangle);
  cache.last_triangle = r.triangle;
  cache.centre = p;
  cache.has_centre = true;
  // A neighbourhood pays off once the point has settled (moves less than the margin per
  // query); while it still travels, the warm-started hierarchy search alone is cheaper.
  if (moved < margin) {
    cache.radius = std::sqrt(r.squared_distance) + margin;
    collect(p, cache.radius * cache.radius, cache.slots);
  } else {
    cache.radius = -1;
  }
  return r;
}

void PointMeshQuery::collect(const Eigen::Vector3d& p, double radius2, std::vector<std::int32_t>& slots) const {
  slots.clear();
  std::int32_t stack[128];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const Node& node = nodes_[static_cast<std::size_t>(stack[--top])];
    if (box_distance2(node.lo, node.hi, p) > radius2) continue;
    if (node.count > 0) {
      for (std::int32_t s = node.first; s < node.first + node.count; ++s) {
        const Corners& c = corners_[static_cast<std::size_t>(s)];
        if (geometry::closest_point_on_triangle(p, c.a, c.b, c.c).squared_distance <= radius2) slots.push_back(s);
      }
      continue;
    }
    stack[top++] = node.first;
    stack[top++] = node.first + 1;
  }
}

MeshPointResult PointMeshQuery::search(const Eigen::Vector3d& p, MeshPointResult best,
                                       std::int32_t skip_slot) const {
  struct Entry {
    std::int32_t node;
    double d2;
  };
  Entry stack[128];  // depth ≤ log2(n) + 1 with median splits; 128 is far beyond any mesh
  int top = 0;
  std::int32_t best_slot = skip_slot;
  stack[top++] = {0, box_distance2(nodes_[0].lo, nodes_[0].hi, p)};
  while (top > 0) {
    const Entry e = stack[--top];
    if (e.d2 >= best.squared_distance) continue;
    const Node& node = nodes_[static_cast<std::size_t>(e.node)];
    if (node.count > 0) {
      for (std::int32_t s = node.first; s < node.first + node.count; ++s) {
        if (s == skip_slot) continue;
        const Corners& c = corners_[static_cast<std::size_t>(s)];
        const geometry::ClosestPointResult r = geometry::closest_point_on_triangle(p, c.a, c.b, c.c);
        if (r.squared_distance < best.squared_distance) {
          best.point = r.point;
          best.squared_distance = r.squared_distance;
          best.feature = r.feature;
          best_slot = s;
        }
      }
      continue;
    }
    const std::int32_t l = node.first, r = node.first + 1;
    const Node& ln = nodes_[static_cast<std::size_t>(l)];
    const Node& rn = nodes_[static_cast<std::size_t>(r)];
    const double dl = box_distance2(ln.lo, ln.hi, p);
    const double dr = box_distance2(rn.lo, rn.hi, p);
    // Nearer child on top of the stack: it is searched first and tightens the bound.
    if (dl <= dr) {
      if (dr < best.squared_distance) stack[top++] = {r, dr};
      if (dl < best.squared_distance) stack[top++] = {l, dl};
    } else {
      if (dl < best.squared_distance) stack[top++] = {l, dl};
      if (dr < best.squared_distance) stack[top++] = {r, dr};
    }
  }
  if (best_slot >= 0) best.triangle = triangle_of_slot_[static_cast<std::size_t>(best_slot)];
  return best;
}

}  // namespace orthosim::spatial
