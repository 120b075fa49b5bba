// Open3D lives only here (DESIGN.md: keep heavy headers behind small interfaces).
#include "orthosim/resection/ball_pivoting.hpp"

#include <open3d/geometry/PointCloud.h>
#include <open3d/geometry/TriangleMesh.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <unordered_map>

#include <fmt/format.h>

#include "orthosim/core/error.hpp"
#include "orthosim/mesh/checks.hpp"
#include "orthosim/mesh/measures.hpp"

namespace orthosim::resection {
namespace {

std::uint64_t bpa_half_edge_key(std::int32_t from, std::int32_t to) {
  return (static_cast<std::uint64_t>(static_cast<std::uint32_t>(from)) << 32) | static_cast<std::uint32_t>(to);
}

mesh::TriangleMesh bpa_from_open3d(const open3d::geometry::TriangleMesh& m) {
  mesh::TriangleMesh out;
  out.vertices.assign(m.vertices_.begin(), m.vertices_.end());
  out.triangles.reserve(m.triangles_.size());
  for (const auto& t : m.triangles_) out.triangles.push_back({t.x(), t.y(), t.z()});
  return out;
}

std::shared_ptr<open3d::geometry::TriangleMesh> bpa_to_open3d(const mesh::TriangleMesh& m) {
  auto out = std::make_shared<open3d::geometry::TriangleMesh>();
  out->vertices_.assign(m.vertices.begin(), m.vertices.end());
  out->triangles_.reserve(m.triangles.size());
  for (const auto& t : m.triangles) out->triangles_.emplace_back(t[0], t[1], t[2]);
  return out;
}

/// A vertex whose facets form several fans (a bow-tie, where ball pivoting or a filled loop
/// touches the surface at a single point) becomes one vertex per fan, at the same place: the
/// surface is then a manifold, and smoothing moves the copies apart with their own fans.
std::size_t bpa_split_bowties(mesh::TriangleMesh& m) {
  const std::size_t nv = m.vertices.size();
  std::vector<std::vector<std::uint32_t>> incident(nv);
  for (std::size_t t = 0; t < m.triangles.size(); ++t)
    for (auto v : m.triangles[t]) incident[static_cast<std::size_t>(v)].push_back(static_cast<std::uint32_t>(t));
  std::size_t split = 0;
  for (std::size_t v = 0; v < nv; ++v) {
    const auto& tris = incident[v];
    if (tris.size() < 2) continue;
    // Union–find over the facets around v: two are in one fan when they share an edge (v, w).
    std::vector<std::size_t> parent(tris.size());
    for (std::size_t i = 0; i < parent.size(); ++i) parent[i] = i;
    auto find = [&](std::size_t i) {
      while (parent[i] != i) i = parent[i] = parent[parent[i]];
      return i;
    };
    std::unordered_map<std::int32_t, std::size_t> by_other;  // other endpoint → first facet seen
    for (std::size_t i = 0; i < tris.size(); ++i)
      for (auto w : m.triangles[tris[i]]) {
        if (static_cast<std::size_t>(w) == v) continue;
        const auto [it, fresh] = by_other.emplace(w, i);
        if (!fresh) parent[find(i)] = find(it->second);
      }
    std::unordered_map<std::size_t, std::int32_t> index_of_fan;
    for (std::size_t i = 0; i < tris.size(); ++i) {
      const std::size_t root = find(i);
      auto it = index_of_fan.find(root);
      if (it == index_of_fan.end()) {
        const bool first = index_of_fan.empty();
        std::int32_t idx = static_cast<std::int32_t>(v);
        if (!first) {
          idx = static_cast<std::int32_t>(m.vertices.size());
          m.vertices.push_back(m.vertices[v]);
          ++split;
        }
        it = index_of_fan.emplace(root, idx).first;
      }
      for (auto& c : m.triangles[tris[i]])
        if (static_cast<std::size_t>(c) == v) c = it->second;
    }
  }
  return split;
}

}  // namespace

std::size_t fill_boundary_loops(mesh::TriangleMesh& m, std::vector<double>* perimeters) {
  // Directed half-edges; a boundary half-edge u→v has no twin v→u.
  std::unordered_map<std::uint64_t, std::uint32_t> half;
  half.reserve(m.triangles.size() * 3);
  for (const auto& t : m.triangles)
    for (int k = 0; k < 3; ++k) ++half[bpa_half_edge_key(t[static_cast<std::size_t>(k)], t[static_cast<std::size_t>((k + 1) % 3)])];
  // Outgoing boundary half-edges per vertex, in triangle order (deterministic).
  std::unordered_map<std::int32_t, std::vector<std::int32_t>> out_of;
  std::vector<std::array<std::int32_t, 2>> boundary;
  for (const auto& t : m.triangles)
    for (int k = 0; k < 3; ++k) {
      const std::int32_t u = t[static_cast<std::size_t>(k)], v = t[static_cast<std::size_t>((k + 1) % 3)];
      if (half.count(bpa_half_edge_key(v, u)) == 0) {
        out_of[u].push_back(v);
        boundary.push_back({u, v});
      }
    }
  std::size_t loops = 0;
  // Closes one simple loop whose boundary half-edges run loop[i] → loop[i + 1]: the fill
  // traverses each as loop[i + 1] → loop[i].
  auto fill = [&](const std::vector<std::int32_t>& loop) {
    if (loop.size() < 3) return;
    double perimeter = 0;
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < loop.size(); ++i) {
      const auto& a = m.vertices[static_cast<std::size_t>(loop[i])];
      const auto& b = m.vertices[static_cast<std::size_t>(loop[(i + 1) % loop.size()])];
      perimeter += (b - a).norm();
      centroid += a;
    }
    if (perimeters) perimeters->push_back(perimeter);
    if (loop.size() == 3 && half.count(bpa_half_edge_key(loop[0], loop[2])) == 0 &&
        half.count(bpa_half_edge_key(loop[2], loop[1])) == 0 && half.count(bpa_half_edge_key(loop[1], loop[0])) == 0) {
      m.triangles.push_back({loop[0], loop[2], loop[1]});
    } else {
      const auto c = static_cast<std::int32_t>(m.vertices.size());
      m.vertices.push_back(centroid / static_cast<double>(loop.size()));
      for (std::size_t i = 0; i < loop.size(); ++i) m.triangles.push_back({loop[(i + 1) % loop.size()], loop[i], c});
    }
    ++loops;
  };
  for (const auto& start : boundary) {
    auto& first_list = out_of[start[0]];
    auto it = std::find(first_list.begin(), first_list.end(), start[1]);
    if (it == first_list.end()) continue;  // already walked
    first_list.erase(it);
    // Walk the boundary; a vertex met twice (two holes touching at a point) splits off the
    // simple loop between its two visits, so every fan closes a simple loop.
    std::vector<std::int32_t> loop{start[0]};
    std::unordered_map<std::int32_t, std::size_t> position{{start[0], 0}};
    std::int32_t at = start[1];
    std::size_t guard = 0;
    while (true) {
      const auto seen = position.find(at);
      if (seen != position.end()) {
        // Copied before the erase below, which removes `at` (the first of the sub-loop) too.
        const std::size_t first = seen->second;
        std::vector<std::int32_t> sub(loop.begin() + static_cast<std::ptrdiff_t>(first), loop.end());
        for (auto v : sub) position.erase(v);
        loop.resize(first);
        fill(sub);
        if (at == start[0] && loop.empty()) break;
      }
      position[at] = loop.size();
      loop.push_back(at);
      auto& next = out_of[at];
      if (next.empty() || ++guard > boundary.size()) break;  // an open chain: left for the check to report
      const std::int32_t to = next.front();
      next.erase(next.begin());
      at = to;
    }
  }
  return loops;
}

BallPivotingResult ball_pivoting_surface(const std::vector<Eigen::Vector3d>& points,
                                         const std::vector<Eigen::Vector3d>& normals,
                                         const BallPivotingOptions& options) {
  if (points.size() != normals.size())
    throw InputError("ball pivoting", fmt::format("{} points but {} normals", points.size(), normals.size()));
  if (options.radii_mm.empty() || !(options.radii_mm.front() > 0))
    throw InputError("ball pivoting", "needs at least one positive ball radius");
  BallPivotingResult out;
  out.points = points.size();
  if (points.size() < 4) throw ComputationError(fmt::format("ball pivoting: {} points cannot enclose a volume", points.size()));
  open3d::geometry::PointCloud pcd;
  pcd.points_ = points;
  pcd.normals_ = normals;
  auto o3 = open3d::geometry::TriangleMesh::CreateFromPointCloudBallPivoting(pcd, options.radii_mm);
  out.bpa_triangles = o3->triangles_.size();
  if (o3->triangles_.empty()) throw ComputationError(fmt::format("ball pivoting: no facet from {} points", points.size()));
  o3->RemoveDuplicatedTriangles();
  o3->RemoveDegenerateTriangles();
  {
    const std::size_t before = o3->triangles_.size();
    o3->RemoveNonManifoldEdges();
    out.non_manifold_triangles_removed = before - o3->triangles_.size();
  }
  // Ball pivoting's vertices are the input points, in order (the caller's points are distinct):
  // keep the used ones.
  mesh::TriangleMesh surface;
  {
    std::vector<std::int32_t> index(points.size(), -1);
    for (const auto& t : o3->triangles_)
      for (int k = 0; k < 3; ++k) {
        auto& idx = index[static_cast<std::size_t>(t(k))];
        if (idx < 0) {
          idx = static_cast<std::int32_t>(surface.vertices.size());
          surface.vertices.push_back(points[static_cast<std::size_t>(t(k))]);
        }
      }
    for (const auto& t : o3->triangles_)
      surface.triangles.push_back({index[static_cast<std::size_t>(t.x())], index[static_cast<std::size_t>(t.y())],
                                   index[static_cast<std::size_t>(t.z())]});
  }
  out.bpa_boundary_edges = mesh::check_mesh(surface).boundary_edges;

  // Fill; where a fan made an edge non-manifold (ball pivoting left an edge used twice in one
  // direction), drop the facets on such edges and fill again — a few rounds at most.
  std::vector<double> perimeters;
  for (int round = 0; round < 4; ++round) {
    const std::size_t before_fill = surface.triangles.size();
    out.holes_filled += fill_boundary_loops(surface, &perimeters);
    out.fill_triangles += surface.triangles.size() - before_fill;
    for (std::size_t t = before_fill; t < surface.triangles.size(); ++t) out.fill_area_mm2 += 0.5 * surface.scaled_normal(t).norm();
    if (mesh::check_mesh(surface).non_manifold_edges == 0) break;
    auto o3fix = bpa_to_open3d(surface);
    const std::size_t before = o3fix->triangles_.size();
    o3fix->RemoveNonManifoldEdges();
    out.non_manifold_triangles_removed += before - o3fix->triangles_.size();
    surface = bpa_from_open3d(*o3fix);
  }
  for (double p : perimeters) out.largest_hole_perimeter_mm = std::max(out.largest_hole_perimeter_mm, p);
  out.bowtie_vertices_split = bpa_split_bowties(surface);
  if (out.largest_hole_perimeter_mm > options.max_hole_perimeter_mm)
    throw ComputationError(fmt::format("ball pivoting: a hole of {:.1f} mm perimeter (more than {:.1f} mm) is not "
                                       "repaired; the point cloud does not describe a closed volume",
                                       out.largest_hole_perimeter_mm, options.max_hole_perimeter_mm));

  if (options.smoothing_iterations > 0) {
    auto smoothed = bpa_to_open3d(surface)->FilterSmoothTaubin(options.smoothing_iterations);
    surface = bpa_from_open3d(*smoothed);
  }
  auto check = mesh::check_mesh(surface);
  if (check.watertight() && check.consistently_oriented() && check.signed_volume_mm3 < 0) {
    // Facets follow the points' normals; an inward result means the normals were inward.
    for (auto& t : surface.triangles) std::swap(t[1], t[2]);
    check = mesh::check_mesh(surface);
  }
  if (!check.watertight() || !check.manifold() || !check.consistently_oriented() || !(check.signed_volume_mm3 > 0))
    throw ComputationError(fmt::format(
        "ball pivoting: the surface could not be closed ({} boundary edges, {} non-manifold edges, {} non-manifold "
        "vertices, {} inconsistent edges, volume {:.3f} mm3 after filling {} holes)",
        check.boundary_edges, check.non_manifold_edges, check.non_manifold_vertices, check.inconsistent_edges,
        check.signed_volume_mm3, out.holes_filled));
  out.area_mm2 = mesh::surface_area(surface);
  out.mesh = std::move(surface);
  return out;
}

}  // namespace orthosim::resection
