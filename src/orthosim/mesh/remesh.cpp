#include "orthosim/mesh/remesh.hpp"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "orthosim/core/error.hpp"
#include "orthosim/mesh/edges.hpp"

namespace orthosim::mesh {
namespace {

constexpr double kMaxTriangles = 50e6;

double squared_length(const TriangleMesh& mesh, const std::array<std::int32_t, 2>& e) {
  return (mesh.vertices[static_cast<std::size_t>(e[0])] - mesh.vertices[static_cast<std::size_t>(e[1])]).squaredNorm();
}

}  // namespace

RemeshReport remesh_max_edge(TriangleMesh& mesh, double max_edge_mm) { return remesh_max_edge(mesh, max_edge_mm, {}); }

RemeshReport remesh_max_edge(TriangleMesh& mesh, double max_edge_mm, const VertexZone& zone) {
  if (!(max_edge_mm > 0) || !std::isfinite(max_edge_mm)) {
    throw InputError(kRemeshMaxEdgeParameter, fmt::format("must be a positive length in mm, got {}", max_edge_mm));
  }
  RemeshReport report;
  report.triangles_before = mesh.triangles.size();
  report.vertices_before = mesh.vertices.size();
  const double limit2 = max_edge_mm * max_edge_mm;
  const auto n = static_cast<std::int32_t>(mesh.vertices.size());
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    const auto& tri = mesh.triangles[t];
    for (const std::int32_t i : tri) {
      if (i < 0 || i >= n) throw InputError("mesh", fmt::format("face {} has vertex index {} out of range", t + 1, i));
    }
    // A repeated corner has no edge to split consistently with its neighbours: weld first.
    if (tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2]) {
      throw InputError("mesh", fmt::format("face {} repeats a corner; weld the mesh before remeshing", t + 1));
    }
  }

  // Which vertices lie in the zone (all of them without one); midpoints are tested as they
  // appear.
  std::vector<std::uint8_t> in_zone(mesh.vertices.size(), 1);
  if (zone)
    for (std::size_t i = 0; i < mesh.vertices.size(); ++i) in_zone[i] = zone(mesh.vertices[i]) ? 1 : 0;
  auto triangle_in_zone = [&](std::size_t t) {
    const auto& tri = mesh.triangles[t];
    return in_zone[static_cast<std::size_t>(tri[0])] || in_zone[static_cast<std::size_t>(tri[1])] ||
           in_zone[static_cast<std::size_t>(tri[2])];
  };

  // Refuse before working when the result would be absurdly large: bisection to the limit
  // makes about 2·(L/limit)² triangles out of one whose longest edge is L.
  double predicted = 0;
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    if (!triangle_in_zone(t)) {
      predicted += 1;
      continue;
    }
    double longest2 = 0;
    for (int k = 0; k < 3; ++k) longest2 = std::max(longest2, (mesh.corner(t, k) - mesh.corner(t, (k + 1) % 3)).squaredNorm());
    if (!std::isfinite(longest2)) throw InputError("mesh", fmt::format("triangle {} has a non-finite corner", t + 1));
    predicted += std::max(1.0, 2.0 * longest2 / limit2);
  }
  if (predicted > kMaxTriangles) {
    throw InputError(kRemeshMaxEdgeParameter, fmt::format("{} mm would make about {:.3g} triangles (limit {:.3g}); "
                                                  "choose a larger limit",
                                                  max_edge_mm, predicted, kMaxTriangles));
  }

  while (true) {
    const EdgeTable table = build_edge_table(mesh);
    std::vector<char> marked(table.edges.size(), 0);
    std::size_t count = 0;
    if (zone) {
      for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
        if (!triangle_in_zone(t)) continue;
        for (std::size_t k = 0; k < 3; ++k) {
          const auto e = static_cast<std::size_t>(table.edge_of_half_edge[3 * t + k]);
          if (!marked[e] && squared_length(mesh, table.edges[e]) > limit2) {
            marked[e] = 1;
            ++count;
          }
        }
      }
    } else {
      for (std::size_t e = 0; e < table.edges.size(); ++e) {
        if (squared_length(mesh, table.edges[e]) > limit2) {
          marked[e] = 1;
          ++count;
        }
      }
    }
    if (count == 0) break;
    // Each round halves the long edges: more rounds than a double has exponent bits to spare
    // means midpoints no longer shorten anything (coordinates too large for the limit).
    if (++report.passes > 200) {
      throw ComputationError(fmt::format("remesh: edges do not shrink below {} mm after 200 rounds", max_edge_mm));
    }
    // Local index (0..2) of each triangle's longest edge; ties go to the lowest local index so
    // the choice is deterministic.
    const std::size_t nt = mesh.triangles.size();
    std::vector<std::uint8_t> longest(nt, 0);
    for (std::size_t t = 0; t < nt; ++t) {
      double best = -1;
      for (int k = 0; k < 3; ++k) {
        const double l2 = (mesh.corner(t, k) - mesh.corner(t, (k + 1) % 3)).squaredNorm();
        if (l2 > best) {
          best = l2;
          longest[t] = static_cast<std::uint8_t>(k);
        }
      }
    }
    auto edge = [&](std::size_t t, int k) {
      return static_cast<std::size_t>(table.edge_of_half_edge[3 * t + static_cast<std::size_t>(k)]);
    };
    // Closure: a triangle with any marked edge must have its longest edge marked too. Marks only
    // grow, so the sweeps end.
    for (bool changed = true; changed;) {
      changed = false;
      for (std::size_t t = 0; t < nt; ++t) {
        const std::size_t l = edge(t, longest[t]);
        if (marked[l]) continue;
        if (marked[edge(t, 0)] || marked[edge(t, 1)] || marked[edge(t, 2)]) {
          marked[l] = 1;
          changed = true;
        }
      }
    }
    // One midpoint per marked edge.
    std::vector<std::int32_t> midpoint(table.edges.size(), -1);
    for (std::size_t e = 0; e < table.edges.size(); ++e) {
      if (!marked[e]) continue;
      const auto& [a, b] = table.edges[e];
      midpoint[e] = static_cast<std::int32_t>(mesh.vertices.size());
      mesh.vertices.push_back(0.5 * (mesh.vertices[static_cast<std::size_t>(a)] + mesh.vertices[static_cast<std::size_t>(b)]));
      in_zone.push_back(zone ? (zone(mesh.vertices.back()) ? 1 : 0) : 1);
    }
    std::vector<std::array<std::int32_t, 3>> next;
    next.reserve(nt * 2);
    for (std::size_t t = 0; t < nt; ++t) {
      const int L = longest[t];
      if (!marked[edge(t, L)]) {
        next.push_back(mesh.triangles[t]);
        continue;
      }
      // Rotate so that the longest edge is a → b and c the opposite corner.
      const auto& tri = mesh.triangles[t];
      const std::int32_t a = tri[static_cast<std::size_t>(L)];
      const std::int32_t b = tri[static_cast<std::size_t>((L + 1) % 3)];
      const std::int32_t c = tri[static_cast<std::size_t>((L + 2) % 3)];
      const std::int32_t m = midpoint[edge(t, L)];
      const std::int32_t m_bc = midpoint[edge(t, (L + 1) % 3)];  // −1 when b–c is not split
      const std::int32_t m_ca = midpoint[edge(t, (L + 2) % 3)];
      // Bisect through the longest edge: (a, m, c) and (m, b, c), both keeping the orientation;
      // then split each half again through a marked edge of its own.
      if (m_ca >= 0) {
        next.push_back({a, m, m_ca});
        next.push_back({m, c, m_ca});
      } else {
        next.push_back({a, m, c});
      }
      if (m_bc >= 0) {
        next.push_back({m, b, m_bc});
        next.push_back({m, m_bc, c});
      } else {
        next.push_back({m, b, c});
      }
    }
    mesh.triangles = std::move(next);
  }
  report.triangles_after = mesh.triangles.size();
  report.vertices_after = mesh.vertices.size();
  double max2 = 0;
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    if (!triangle_in_zone(t)) continue;
    for (int k = 0; k < 3; ++k) max2 = std::max(max2, (mesh.corner(t, k) - mesh.corner(t, (k + 1) % 3)).squaredNorm());
  }
  report.max_edge_after_mm = std::sqrt(max2);
  return report;
}

}  // namespace orthosim::mesh
