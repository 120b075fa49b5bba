#include "orthosim/resection/carve.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <unordered_map>
#include <vector>

#include <tbb/parallel_for.h>

#include "orthosim/mesh/weld.hpp"

namespace orthosim::resection {
namespace {

std::uint64_t edge_key(std::int32_t a, std::int32_t b) {
  if (a > b) std::swap(a, b);
  return (static_cast<std::uint64_t>(static_cast<std::uint32_t>(a)) << 32) | static_cast<std::uint32_t>(b);
}

struct EdgeMap {
  std::unordered_map<std::uint64_t, std::array<std::int32_t, 2>> map;
  void add(std::int32_t a, std::int32_t b, std::int32_t t) {
    auto [it, fresh] = map.try_emplace(edge_key(a, b), std::array<std::int32_t, 2>{t, -1});
    if (!fresh) it->second[1] = t;
  }
  void replace(std::int32_t a, std::int32_t b, std::int32_t from, std::int32_t to) {
    auto it = map.find(edge_key(a, b));
    if (it == map.end()) return;
    for (auto& x : it->second)
      if (x == from) x = to;
  }
  std::int32_t other(std::int32_t a, std::int32_t b, std::int32_t t) const {
    auto it = map.find(edge_key(a, b));
    if (it == map.end()) return -1;
    return it->second[0] == t ? it->second[1] : it->second[0];
  }
  void erase(std::int32_t a, std::int32_t b) { map.erase(edge_key(a, b)); }
};

}  // namespace

mesh::TriangleMesh carve(const mesh::TriangleMesh& femur_in, const SolidField& solid,
                         const std::function<bool(const Eigen::Vector3d&)>& near,
                         const CarveOptions& options, CarveReport* report) {
  CarveReport rep;
  mesh::TriangleMesh m = femur_in;
  mesh::weld(m, 0.0);
  std::vector<std::uint8_t> vnear(m.vertices.size());
  for (std::size_t i = 0; i < m.vertices.size(); ++i) vnear[i] = near(m.vertices[i]) ? 1 : 0;
  EdgeMap edges;
  for (std::size_t t = 0; t < m.triangles.size(); ++t)
    for (int k = 0; k < 3; ++k)
      edges.add(m.triangles[t][k], m.triangles[t][(k + 1) % 3], static_cast<std::int32_t>(t));
  const std::vector<std::array<std::int32_t, 3>> original = m.triangles;

  auto in_zone = [&](std::int32_t t) {
    const auto& tri = m.triangles[static_cast<std::size_t>(t)];
    return vnear[tri[0]] || vnear[tri[1]] || vnear[tri[2]];
  };
  const double h2 = options.max_edge_mm * options.max_edge_mm;
  std::vector<std::int32_t> queue;
  for (std::size_t t = 0; t < m.triangles.size(); ++t)
    if (in_zone(static_cast<std::int32_t>(t))) queue.push_back(static_cast<std::int32_t>(t));
  // Longest-edge bisection, conforming: the edge is split in both triangles that share it.
  while (!queue.empty()) {
    const std::int32_t t = queue.back();
    queue.pop_back();
    // Triangles outside the zone are split only through the shared edge of a zone neighbour.
    if (!in_zone(t)) continue;
    auto tri = m.triangles[static_cast<std::size_t>(t)];
    int longest = 0;
    double best = -1;
    for (int k = 0; k < 3; ++k) {
      const double l = (m.vertices[tri[(k + 1) % 3]] - m.vertices[tri[k]]).squaredNorm();
      if (l > best) best = l, longest = k;
    }
    if (best <= h2) continue;
    const std::int32_t a = tri[longest], b = tri[(longest + 1) % 3], c = tri[(longest + 2) % 3];
    const std::int32_t t2 = edges.other(a, b, t);
    const auto mid = static_cast<std::int32_t>(m.vertices.size());
    m.vertices.push_back(0.5 * (m.vertices[a] + m.vertices[b]));
    vnear.push_back(near(m.vertices.back()) ? 1 : 0);
    ++rep.refined_splits;
    edges.erase(a, b);
    // t = (a, b, c) → t: (a, mid, c), t1: (mid, b, c)
    const auto t1 = static_cast<std::int32_t>(m.triangles.size());
    m.triangles[static_cast<std::size_t>(t)] = {a, mid, c};
    m.triangles.push_back({mid, b, c});
    edges.replace(b, c, t, t1);
    edges.add(a, mid, t);
    edges.add(mid, c, t);
    edges.add(mid, c, t1);
    edges.add(mid, b, t1);
    queue.push_back(t);
    queue.push_back(t1);
    if (t2 >= 0) {
      // t2 holds the edge as (b, a): rotate it to (b, a, d).
      auto u = m.triangles[static_cast<std::size_t>(t2)];
      while (!(u[0] == b && u[1] == a)) std::rotate(u.begin(), u.begin() + 1, u.end());
      const std::int32_t d = u[2];
      const auto t3 = static_cast<std::int32_t>(m.triangles.size());
      m.triangles[static_cast<std::size_t>(t2)] = {b, mid, d};
      m.triangles.push_back({mid, a, d});
      edges.replace(a, d, t2, t3);
      edges.add(b, mid, t2);
      edges.add(mid, d, t2);
      edges.add(mid, d, t3);
      edges.add(mid, a, t3);
      queue.push_back(t2);
      queue.push_back(t3);
    }
  }

  // Move the vertices that lie inside the solid onto its boundary.
  const std::vector<Eigen::Vector3d> before = m.vertices;
  std::vector<double> residual(m.vertices.size(), 0.0);
  std::vector<std::uint8_t> moved(m.vertices.size(), 0);
  tbb::parallel_for(std::size_t{0}, m.vertices.size(), [&](std::size_t i) {
    if (!vnear[i]) return;
    Eigen::Vector3d p = m.vertices[i];
    Eigen::Vector3d g;
    double u = solid(p, &g);
    if (!(u < 0)) return;
    moved[i] = 1;
    for (int it = 0; it < options.newton_steps && u < -1e-4; ++it) {
      if (!g.allFinite()) break;
      p -= u * g;
      u = solid(p, &g);
    }
    m.vertices[i] = p;
    residual[i] = std::max(0.0, -u);
  });
  for (std::size_t i = 0; i < m.vertices.size(); ++i) {
    rep.moved_vertices += moved[i];
    rep.max_residual_mm = std::max(rep.max_residual_mm, residual[i]);
  }
  for (std::size_t t = 0; t < m.triangles.size(); ++t) {
    const auto& tri = m.triangles[t];
    if (!(moved[tri[0]] || moved[tri[1]] || moved[tri[2]])) continue;
    const Eigen::Vector3d n0 = (before[tri[1]] - before[tri[0]]).cross(before[tri[2]] - before[tri[0]]);
    const Eigen::Vector3d n1 = m.scaled_normal(t);
    if (n0.dot(n1) < 0) ++rep.flipped_triangles;
  }
  (void)original;
  if (report) *report = rep;
  return m;
}

}  // namespace orthosim::resection
