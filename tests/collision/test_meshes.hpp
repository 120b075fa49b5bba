#pragma once
// Small analytic meshes for the collision tests (independent of the mesh module's primitives,
// so that these tests check the engine against geometry they fully control).
#include <cmath>
#include <map>
#include <random>
#include <utility>

#include <Eigen/Geometry>

#include "orthosim/mesh/triangle_mesh.hpp"

namespace orthosim::test {

/// Icosphere (outward, counter-clockwise): vertices on the sphere, faces inside it.
inline mesh::TriangleMesh icosphere(const Eigen::Vector3d& centre, double radius, int subdivisions) {
  mesh::TriangleMesh m;
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<Eigen::Vector3d> v = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0}, {0, -1, t}, {0, 1, t},
                                    {0, -1, -t}, {0, 1, -t}, {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  std::vector<std::array<std::int32_t, 3>> f = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                                                {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                                                {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                                                {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  for (auto& p : v) p.normalize();
  for (int s = 0; s < subdivisions; ++s) {
    std::map<std::pair<int, int>, int> mid;
    auto midpoint = [&](int a, int b) {
      const auto key = std::minmax(a, b);
      auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      v.push_back((v[static_cast<std::size_t>(a)] + v[static_cast<std::size_t>(b)]).normalized());
      const int id = static_cast<int>(v.size() - 1);
      mid.emplace(key, id);
      return id;
    };
    std::vector<std::array<std::int32_t, 3>> g;
    for (const auto& tri : f) {
      const int a = midpoint(tri[0], tri[1]), b = midpoint(tri[1], tri[2]), c = midpoint(tri[2], tri[0]);
      g.push_back({tri[0], a, c});
      g.push_back({tri[1], b, a});
      g.push_back({tri[2], c, b});
      g.push_back({a, b, c});
    }
    f.swap(g);
  }
  for (auto& p : v) m.vertices.push_back(centre + radius * p);
  m.triangles = f;
  return m;
}

/// Smallest distance from the centre to any face: the icosphere's radius minus its chord sag.
inline double inner_radius(const mesh::TriangleMesh& m, const Eigen::Vector3d& centre) {
  double r = 1e300;
  for (std::size_t t = 0; t < m.triangle_count(); ++t) {
    const Eigen::Vector3d n = m.scaled_normal(t).normalized();
    r = std::min(r, std::abs(n.dot(m.corner(t, 0) - centre)));
  }
  return r;
}

/// Square grid in the plane z = height, normal +z, side `size`, `cells` × `cells` quads.
inline mesh::TriangleMesh plane_grid(double size, int cells, double height = 0.0) {
  mesh::TriangleMesh m;
  const double h = size / cells;
  for (int j = 0; j <= cells; ++j)
    for (int i = 0; i <= cells; ++i) m.vertices.emplace_back(-size / 2 + i * h, -size / 2 + j * h, height);
  auto id = [&](int i, int j) { return j * (cells + 1) + i; };
  for (int j = 0; j < cells; ++j)
    for (int i = 0; i < cells; ++i) {
      m.triangles.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      m.triangles.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  return m;
}

/// Axis-aligned closed box (outward) from `lo` to `hi`.
inline mesh::TriangleMesh box(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  mesh::TriangleMesh m;
  for (int k = 0; k < 8; ++k)
    m.vertices.emplace_back(k & 1 ? hi.x() : lo.x(), k & 2 ? hi.y() : lo.y(), k & 4 ? hi.z() : lo.z());
  m.triangles = {{0, 2, 3}, {0, 3, 1}, {4, 5, 7}, {4, 7, 6}, {0, 1, 5}, {0, 5, 4},
                 {2, 6, 7}, {2, 7, 3}, {0, 4, 6}, {0, 6, 2}, {1, 3, 7}, {1, 7, 5}};
  return m;
}

inline mesh::TriangleMesh transformed(const mesh::TriangleMesh& m, const Eigen::Isometry3d& a_from_m) {
  mesh::TriangleMesh out = m;
  for (auto& p : out.vertices) p = a_from_m * p;
  return out;
}

/// Icosphere with vertices jittered radially: a lumpy closed surface for brute-force checks.
inline mesh::TriangleMesh lumpy_sphere(std::mt19937_64& rng, const Eigen::Vector3d& centre, double radius,
                                       int subdivisions, double jitter) {
  mesh::TriangleMesh m = icosphere(Eigen::Vector3d::Zero(), 1.0, subdivisions);
  std::uniform_real_distribution<double> u(-jitter, jitter);
  for (auto& p : m.vertices) p = centre + (radius + u(rng)) * p;
  return m;
}

/// A socket: the triangles of an icosphere about the origin whose centroid lies above z = `cut`,
/// reversed so that their normals face inward (towards a head placed inside).
inline mesh::TriangleMesh inward_cup(double radius, int subdivisions, double cut) {
  const mesh::TriangleMesh sphere = icosphere(Eigen::Vector3d::Zero(), radius, subdivisions);
  mesh::TriangleMesh cup;
  cup.vertices = sphere.vertices;
  for (const auto& t : sphere.triangles) {
    const Eigen::Vector3d c = (sphere.vertices[t[0]] + sphere.vertices[t[1]] + sphere.vertices[t[2]]) / 3;
    if (c.z() > cut) cup.triangles.push_back({t[0], t[2], t[1]});
  }
  return cup;
}

inline Eigen::Isometry3d random_pose(std::mt19937_64& rng, double max_angle_rad, double max_shift) {
  std::normal_distribution<double> n(0, 1);
  std::uniform_real_distribution<double> u(-1, 1);
  Eigen::Vector3d axis(n(rng), n(rng), n(rng));
  axis.normalize();
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = Eigen::AngleAxisd(max_angle_rad * u(rng), axis).toRotationMatrix();
  t.translation() = max_shift * Eigen::Vector3d(u(rng), u(rng), u(rng));
  return t;
}

}  // namespace orthosim::test
