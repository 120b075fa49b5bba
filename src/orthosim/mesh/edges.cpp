#include "orthosim/mesh/edges.hpp"

#include <algorithm>

namespace orthosim::mesh {

EdgeTable build_edge_table(const TriangleMesh& mesh) {
  const std::size_t n = mesh.vertices.size();
  const std::size_t half_edges = 3 * mesh.triangles.size();
  // Bucket every half-edge by its lower endpoint: start[lo] .. start[lo + 1].
  std::vector<std::int32_t> start(n + 1, 0);
  for (const auto& tri : mesh.triangles) {
    for (int k = 0; k < 3; ++k) {
      const std::int32_t a = tri[static_cast<std::size_t>(k)], b = tri[static_cast<std::size_t>((k + 1) % 3)];
      if (a != b) ++start[static_cast<std::size_t>(std::min(a, b)) + 1];
    }
  }
  for (std::size_t v = 0; v < n; ++v) start[v + 1] += start[v];
  struct Entry {
    std::int32_t hi;
    std::int32_t half_edge;  // sign bit unused; direction recovered from the triangle
  };
  std::vector<Entry> entries(static_cast<std::size_t>(start[n]));
  std::vector<std::int32_t> fill(start.begin(), start.end() - 1);
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    const auto& tri = mesh.triangles[t];
    for (int k = 0; k < 3; ++k) {
      const std::int32_t a = tri[static_cast<std::size_t>(k)], b = tri[static_cast<std::size_t>((k + 1) % 3)];
      if (a == b) continue;
      const auto lo = static_cast<std::size_t>(std::min(a, b));
      entries[static_cast<std::size_t>(fill[lo]++)] = {std::max(a, b), static_cast<std::int32_t>(3 * t + static_cast<std::size_t>(k))};
    }
  }
  EdgeTable table;
  table.edge_of_half_edge.assign(half_edges, -1);
  table.edges.reserve(half_edges / 2 + 1);
  table.uses.reserve(half_edges / 2 + 1);
  table.forward_uses.reserve(half_edges / 2 + 1);
  for (std::size_t lo = 0; lo < n; ++lo) {
    const auto first = entries.begin() + start[lo];
    const auto last = entries.begin() + start[lo + 1];
    // Buckets hold a vertex's few neighbours: insertion sort beats std::sort here.
    for (auto i = first; i != last; ++i) {
      for (auto j = i; j != first && (j - 1)->hi > j->hi; --j) std::iter_swap(j, j - 1);
    }
    for (auto i = first; i != last;) {
      const std::int32_t hi = i->hi;
      const auto id = static_cast<std::int32_t>(table.edges.size());
      std::int32_t uses = 0, forward = 0;
      for (; i != last && i->hi == hi; ++i) {
        ++uses;
        const auto h = static_cast<std::size_t>(i->half_edge);
        if (mesh.triangles[h / 3][h % 3] == static_cast<std::int32_t>(lo)) ++forward;
        table.edge_of_half_edge[h] = id;
      }
      table.edges.push_back({static_cast<std::int32_t>(lo), hi});
      table.uses.push_back(uses);
      table.forward_uses.push_back(forward);
    }
  }
  return table;
}

}  // namespace orthosim::mesh
