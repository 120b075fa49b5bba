#include "orthosim/mesh/weld.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <unordered_map>

#include <fmt/format.h>

#include "orthosim/core/error.hpp"

namespace orthosim::mesh {
namespace {

std::uint64_t mix(std::uint64_t x) {
  x ^= x >> 33;
  x *= 0xff51afd7ed558ccdull;
  x ^= x >> 33;
  x *= 0xc4ceb9fe1a85ec53ull;
  return x ^ (x >> 33);
}

std::uint64_t bits(double v) {
  if (v == 0.0) v = 0.0;  // −0 and +0 are the same position
  return std::bit_cast<std::uint64_t>(v);
}

/// Open-addressing table of representative vertex indices (−1 empty), sized to a power of two
/// at least twice the element count: the exact weld of an 80k-facet STL in a few milliseconds.
class IndexTable {
 public:
  explicit IndexTable(std::size_t expected) {
    std::size_t size = 16;
    while (size < 2 * expected) size *= 2;
    slots_.assign(size, -1);
    mask_ = size - 1;
  }
  /// Returns the index stored under an equal key, or stores `candidate` and returns it.
  template <typename Equal>
  std::int32_t find_or_insert(std::uint64_t hash, std::int32_t candidate, Equal equal) {
    std::size_t slot = static_cast<std::size_t>(hash) & mask_;
    while (true) {
      const std::int32_t there = slots_[slot];
      if (there < 0) {
        slots_[slot] = candidate;
        return candidate;
      }
      if (equal(there)) return there;
      slot = (slot + 1) & mask_;
    }
  }

 private:
  std::vector<std::int32_t> slots_;
  std::size_t mask_ = 0;
};

/// representative[v] for the exact weld.
std::vector<std::int32_t> exact_representatives(const std::vector<Eigen::Vector3d>& vertices) {
  std::vector<std::int32_t> rep(vertices.size());
  IndexTable table(vertices.size());
  for (std::size_t v = 0; v < vertices.size(); ++v) {
    const Eigen::Vector3d& p = vertices[v];
    const std::uint64_t x = bits(p.x()), y = bits(p.y()), z = bits(p.z());
    const std::uint64_t h = mix(x ^ mix(y ^ mix(z)));
    rep[v] = table.find_or_insert(h, static_cast<std::int32_t>(v), [&](std::int32_t other) {
      const Eigen::Vector3d& q = vertices[static_cast<std::size_t>(other)];
      return bits(q.x()) == x && bits(q.y()) == y && bits(q.z()) == z;
    });
  }
  return rep;
}

/// representative[v] for a weld within `tolerance`: a grid of cells `tolerance` wide holds the
/// kept vertices; a vertex looks in its 27 neighbouring cells for the first kept one in reach.
std::vector<std::int32_t> tolerant_representatives(const std::vector<Eigen::Vector3d>& vertices,
                                                   double tolerance) {
  struct CellHash {
    std::size_t operator()(const std::array<std::int64_t, 3>& c) const {
      return static_cast<std::size_t>(mix(static_cast<std::uint64_t>(c[0]) ^
                                          mix(static_cast<std::uint64_t>(c[1]) ^ mix(static_cast<std::uint64_t>(c[2])))));
    }
  };
  std::unordered_map<std::array<std::int64_t, 3>, std::vector<std::int32_t>, CellHash> grid;
  grid.reserve(vertices.size());
  std::vector<std::int32_t> rep(vertices.size());
  const double tol2 = tolerance * tolerance;
  for (std::size_t v = 0; v < vertices.size(); ++v) {
    const Eigen::Vector3d& p = vertices[v];
    const std::array<std::int64_t, 3> cell = {static_cast<std::int64_t>(std::floor(p.x() / tolerance)),
                                              static_cast<std::int64_t>(std::floor(p.y() / tolerance)),
                                              static_cast<std::int64_t>(std::floor(p.z() / tolerance))};
    std::int32_t best = -1;
    for (int dx = -1; dx <= 1; ++dx) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dz = -1; dz <= 1; ++dz) {
          const auto it = grid.find({cell[0] + dx, cell[1] + dy, cell[2] + dz});
          if (it == grid.end()) continue;
          for (const std::int32_t k : it->second) {
            // The earliest kept vertex in reach wins, whichever cell it lies in.
            if ((best < 0 || k < best) && (vertices[static_cast<std::size_t>(k)] - p).squaredNorm() <= tol2) best = k;
          }
        }
      }
    }
    if (best < 0) {
      best = static_cast<std::int32_t>(v);
      grid[cell].push_back(best);
    }
    rep[v] = best;
  }
  return rep;
}

}  // namespace

WeldReport weld(TriangleMesh& mesh, double tolerance) {
  if (!(tolerance >= 0.0) || !std::isfinite(tolerance)) {
    throw InputError("weld tolerance", fmt::format("must be a finite number ≥ 0, got {}", tolerance));
  }
  WeldReport report;
  report.vertices_before = mesh.vertices.size();
  report.triangles_before = mesh.triangles.size();
  const auto n = static_cast<std::int32_t>(mesh.vertices.size());
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    for (const std::int32_t i : mesh.triangles[t]) {
      if (i < 0 || i >= n) throw InputError("mesh", fmt::format("face {} has vertex index {} out of range", t + 1, i));
    }
  }
  const std::vector<std::int32_t> rep = tolerance > 0.0 ? tolerant_representatives(mesh.vertices, tolerance)
                                                        : exact_representatives(mesh.vertices);
  for (std::size_t v = 0; v < rep.size(); ++v) report.merged_vertices += rep[v] != static_cast<std::int32_t>(v);

  // Reindex; drop faces with a repeated corner; drop repeats of a vertex set.
  IndexTable seen(mesh.triangles.size());
  std::vector<std::array<std::int32_t, 3>> kept;
  kept.reserve(mesh.triangles.size());
  std::vector<std::array<std::int32_t, 3>> sorted_keys;
  sorted_keys.reserve(mesh.triangles.size());
  for (const auto& tri : mesh.triangles) {
    const std::array<std::int32_t, 3> t = {rep[static_cast<std::size_t>(tri[0])], rep[static_cast<std::size_t>(tri[1])],
                                           rep[static_cast<std::size_t>(tri[2])]};
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) {
      ++report.degenerate_faces_removed;
      continue;
    }
    std::array<std::int32_t, 3> key = t;
    std::sort(key.begin(), key.end());
    const auto candidate = static_cast<std::int32_t>(sorted_keys.size());
    sorted_keys.push_back(key);
    const std::uint64_t h = mix(static_cast<std::uint64_t>(static_cast<std::uint32_t>(key[0])) |
                                (static_cast<std::uint64_t>(static_cast<std::uint32_t>(key[1])) << 32)) ^
                            mix(static_cast<std::uint64_t>(static_cast<std::uint32_t>(key[2])));
    const std::int32_t found = seen.find_or_insert(
        h, candidate, [&](std::int32_t other) { return sorted_keys[static_cast<std::size_t>(other)] == key; });
    if (found != candidate) {
      sorted_keys.pop_back();
      ++report.duplicate_faces_removed;
      continue;
    }
    kept.push_back(t);
  }

  // Compact: keep used vertices in their original order.
  std::vector<std::int32_t> new_index(mesh.vertices.size(), -1);
  for (const auto& t : kept) {
    for (const std::int32_t i : t) new_index[static_cast<std::size_t>(i)] = 0;
  }
  std::vector<Eigen::Vector3d> vertices;
  std::size_t distinct = 0;
  for (std::size_t v = 0; v < mesh.vertices.size(); ++v) {
    if (rep[v] == static_cast<std::int32_t>(v)) ++distinct;
    if (new_index[v] == 0) {
      new_index[v] = static_cast<std::int32_t>(vertices.size());
      vertices.push_back(mesh.vertices[v]);
    }
  }
  for (auto& t : kept) {
    for (auto& i : t) i = new_index[static_cast<std::size_t>(i)];
  }
  report.unused_vertices_removed = distinct - vertices.size();
  mesh.vertices = std::move(vertices);
  mesh.triangles = std::move(kept);
  report.vertices_after = mesh.vertices.size();
  report.triangles_after = mesh.triangles.size();
  return report;
}

}  // namespace orthosim::mesh
