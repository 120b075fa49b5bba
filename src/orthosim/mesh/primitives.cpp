#include "orthosim/mesh/primitives.hpp"

#include <cmath>
#include <map>
#include <numbers>
#include <utility>

#include <Eigen/Geometry>
#include <fmt/format.h>

#include "orthosim/core/error.hpp"
#include "orthosim/core/units.hpp"

namespace orthosim::mesh {
namespace {

using Tri = std::array<std::int32_t, 3>;

std::int32_t add_vertex(TriangleMesh& mesh, const Eigen::Vector3d& p) {
  mesh.vertices.push_back(p);
  return static_cast<std::int32_t>(mesh.vertices.size() - 1);
}

void require(bool ok, const char* generator, const std::string& what) {
  if (!ok) throw InputError(generator, what);
}

/// Unit direction at polar angle theta from +z and azimuth phi.
Eigen::Vector3d direction(double theta, double phi) {
  return {std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi), std::cos(theta)};
}

/// Adds a latitude–longitude patch of the sphere (centre, radius) for θ from 0 (a pole vertex)
/// down to theta_max over `rings` rings of `slices` vertices (the last ring at theta_max; when
/// theta_max is π the last ring is replaced by the other pole). Returns the indices of the
/// last ring (empty when closed at the south pole). `outward` chooses the winding: true for
/// normals away from the centre.
std::vector<std::int32_t> add_sphere_patch(TriangleMesh& mesh, const Eigen::Vector3d& centre,
                                           double radius, int slices, int rings, double theta_max,
                                           bool outward) {
  const bool closed = theta_max >= std::numbers::pi;
  const std::int32_t north = add_vertex(mesh, centre + radius * Eigen::Vector3d::UnitZ());
  auto emit = [&](std::int32_t a, std::int32_t b, std::int32_t c) {
    if (outward) {
      mesh.triangles.push_back({a, b, c});
    } else {
      mesh.triangles.push_back({a, c, b});
    }
  };
  std::vector<std::int32_t> previous;
  const int vertex_rings = closed ? rings - 1 : rings;
  for (int i = 1; i <= vertex_rings; ++i) {
    const double theta = theta_max * static_cast<double>(i) / static_cast<double>(rings);
    std::vector<std::int32_t> ring(static_cast<std::size_t>(slices));
    for (int j = 0; j < slices; ++j) {
      const double phi = 2.0 * std::numbers::pi * static_cast<double>(j) / static_cast<double>(slices);
      ring[static_cast<std::size_t>(j)] = add_vertex(mesh, centre + radius * direction(theta, phi));
    }
    for (int j = 0; j < slices; ++j) {
      const auto j0 = static_cast<std::size_t>(j);
      const auto j1 = static_cast<std::size_t>((j + 1) % slices);
      // Seen from outside, increasing θ runs "down" and increasing φ runs "right":
      // (upper, lower, lower-right) and (upper, lower-right, upper-right) are counter-clockwise.
      if (i == 1) {
        emit(north, ring[j0], ring[j1]);
      } else {
        emit(previous[j0], ring[j0], ring[j1]);
        emit(previous[j0], ring[j1], previous[j1]);
      }
    }
    previous = std::move(ring);
  }
  if (!closed) return previous;
  // rings ≥ 2 when closed, so `previous` is the last ring above the south pole.
  const std::int32_t south = add_vertex(mesh, centre - radius * Eigen::Vector3d::UnitZ());
  for (int j = 0; j < slices; ++j) {
    const auto j0 = static_cast<std::size_t>(j);
    const auto j1 = static_cast<std::size_t>((j + 1) % slices);
    emit(previous[j0], south, previous[j1]);
  }
  return {};
}

}  // namespace

TriangleMesh make_icosphere(const Eigen::Vector3d& centre, double radius, int subdivisions) {
  require(radius > 0 && std::isfinite(radius), "make_icosphere", "radius must be positive");
  require(subdivisions >= 0 && subdivisions <= 9, "make_icosphere", "subdivisions must be 0..9");
  require(centre.allFinite(), "make_icosphere", "centre must be finite");
  // The regular icosahedron: vertices (0, ±1, ±φ) and their cyclic permutations.
  const double phi = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<Eigen::Vector3d> unit = {
      {-1, phi, 0}, {1, phi, 0},  {-1, -phi, 0}, {1, -phi, 0}, {0, -1, phi}, {0, 1, phi},
      {0, -1, -phi}, {0, 1, -phi}, {phi, 0, -1}, {phi, 0, 1},  {-phi, 0, -1}, {-phi, 0, 1}};
  for (auto& v : unit) v.normalize();
  std::vector<Tri> tris = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                           {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                           {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                           {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  for (int s = 0; s < subdivisions; ++s) {
    // Each edge's midpoint is created once (keyed by its sorted endpoints), so the result stays
    // watertight.
    std::map<std::pair<std::int32_t, std::int32_t>, std::int32_t> midpoint;
    auto mid = [&](std::int32_t a, std::int32_t b) {
      const auto key = std::minmax(a, b);
      const auto it = midpoint.find(key);
      if (it != midpoint.end()) return it->second;
      unit.push_back((unit[static_cast<std::size_t>(a)] + unit[static_cast<std::size_t>(b)]).normalized());
      const auto index = static_cast<std::int32_t>(unit.size() - 1);
      midpoint.emplace(key, index);
      return index;
    };
    std::vector<Tri> next;
    next.reserve(tris.size() * 4);
    for (const Tri& t : tris) {
      const std::int32_t ab = mid(t[0], t[1]), bc = mid(t[1], t[2]), ca = mid(t[2], t[0]);
      next.push_back({t[0], ab, ca});
      next.push_back({t[1], bc, ab});
      next.push_back({t[2], ca, bc});
      next.push_back({ab, bc, ca});
    }
    tris = std::move(next);
  }
  TriangleMesh mesh;
  mesh.vertices.reserve(unit.size());
  for (const auto& v : unit) mesh.vertices.push_back(centre + radius * v);
  mesh.triangles = std::move(tris);
  return mesh;
}

TriangleMesh make_uv_sphere(const Eigen::Vector3d& centre, double radius, int slices, int stacks) {
  require(radius > 0 && std::isfinite(radius), "make_uv_sphere", "radius must be positive");
  require(slices >= 3, "make_uv_sphere", "slices must be at least 3");
  require(stacks >= 2, "make_uv_sphere", "stacks must be at least 2");
  require(centre.allFinite(), "make_uv_sphere", "centre must be finite");
  TriangleMesh mesh;
  add_sphere_patch(mesh, centre, radius, slices, stacks, std::numbers::pi, true);
  return mesh;
}

TriangleMesh make_box(const Eigen::Vector3d& min, const Eigen::Vector3d& max) {
  require(min.allFinite() && max.allFinite(), "make_box", "corners must be finite");
  require((max.array() > min.array()).all(), "make_box", "max must exceed min in x, y and z");
  TriangleMesh mesh;
  for (int i = 0; i < 8; ++i) {
    // Vertex i has x from bit 0, y from bit 1, z from bit 2.
    mesh.vertices.emplace_back((i & 1) ? max.x() : min.x(), (i & 2) ? max.y() : min.y(),
                               (i & 4) ? max.z() : min.z());
  }
  // Two triangles per face, counter-clockwise seen from outside.
  mesh.triangles = {{0, 2, 3}, {0, 3, 1},   // z = min (normal −z)
                    {4, 5, 7}, {4, 7, 6},   // z = max (+z)
                    {0, 1, 5}, {0, 5, 4},   // y = min (−y)
                    {2, 6, 7}, {2, 7, 3},   // y = max (+y)
                    {0, 4, 6}, {0, 6, 2},   // x = min (−x)
                    {1, 3, 7}, {1, 7, 5}};  // x = max (+x)
  return mesh;
}

TriangleMesh make_cylinder(const Eigen::Vector3d& base_centre, const Eigen::Vector3d& axis_unit,
                           double radius, double height, int segments) {
  require(radius > 0 && std::isfinite(radius), "make_cylinder", "radius must be positive");
  require(height > 0 && std::isfinite(height), "make_cylinder", "height must be positive");
  require(segments >= 3, "make_cylinder", "segments must be at least 3");
  require(base_centre.allFinite(), "make_cylinder", "base centre must be finite");
  require(std::abs(axis_unit.norm() - 1.0) < 1e-9, "make_cylinder", "axis must be a unit vector");
  // A right-handed frame (u, v, axis) so that increasing angle runs counter-clockwise about axis.
  const Eigen::Vector3d helper =
      std::abs(axis_unit.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  const Eigen::Vector3d u = axis_unit.cross(helper).normalized();
  const Eigen::Vector3d v = axis_unit.cross(u);
  TriangleMesh mesh;
  const Eigen::Vector3d top_centre = base_centre + height * axis_unit;
  const std::int32_t bottom = add_vertex(mesh, base_centre);
  const std::int32_t top = add_vertex(mesh, top_centre);
  for (int j = 0; j < segments; ++j) {
    const double a = 2.0 * std::numbers::pi * static_cast<double>(j) / static_cast<double>(segments);
    const Eigen::Vector3d offset = radius * (std::cos(a) * u + std::sin(a) * v);
    add_vertex(mesh, base_centre + offset);  // 2 + 2j
    add_vertex(mesh, top_centre + offset);   // 3 + 2j
  }
  for (int j = 0; j < segments; ++j) {
    const int k = (j + 1) % segments;
    const std::int32_t b0 = 2 + 2 * j, t0 = 3 + 2 * j, b1 = 2 + 2 * k, t1 = 3 + 2 * k;
    mesh.triangles.push_back({bottom, b1, b0});  // normal −axis
    mesh.triangles.push_back({top, t0, t1});     // normal +axis
    mesh.triangles.push_back({b0, b1, t1});      // side, normal radial
    mesh.triangles.push_back({b0, t1, t0});
  }
  return mesh;
}

TriangleMesh make_spherical_shell(const Eigen::Vector3d& centre, double inner_radius,
                                  double outer_radius, int resolution, double max_polar_angle_deg) {
  require(inner_radius > 0 && std::isfinite(inner_radius), "make_spherical_shell",
          "inner radius must be positive");
  require(outer_radius > inner_radius && std::isfinite(outer_radius), "make_spherical_shell",
          "outer radius must exceed the inner radius");
  require(resolution >= 3, "make_spherical_shell", "resolution must be at least 3");
  require(max_polar_angle_deg > 0 && max_polar_angle_deg <= 180, "make_spherical_shell",
          "max polar angle must be in (0, 180] degrees");
  require(centre.allFinite(), "make_spherical_shell", "centre must be finite");
  const double theta_max = deg_to_rad(max_polar_angle_deg);
  const bool closed = max_polar_angle_deg >= 180.0;
  int rings = static_cast<int>(std::ceil(resolution / 2.0 * max_polar_angle_deg / 180.0));
  rings = std::max(rings, closed ? 2 : 1);
  TriangleMesh mesh;
  const std::vector<std::int32_t> outer_rim =
      add_sphere_patch(mesh, centre, outer_radius, resolution, rings, closed ? std::numbers::pi : theta_max, true);
  const std::vector<std::int32_t> inner_rim =
      add_sphere_patch(mesh, centre, inner_radius, resolution, rings, closed ? std::numbers::pi : theta_max, false);
  if (!closed) {
    // The rim joins the two last rings at θ = θmax (normal towards increasing θ). Each rim edge
    // on a ring runs opposite to the same edge in the adjacent patch: outer j1 → j0 (the outer
    // patch has j0 → j1), inner j0 → j1 (the inner patch, wound inward, has j1 → j0).
    for (int j = 0; j < resolution; ++j) {
      const auto j0 = static_cast<std::size_t>(j);
      const auto j1 = static_cast<std::size_t>((j + 1) % resolution);
      mesh.triangles.push_back({outer_rim[j0], inner_rim[j0], inner_rim[j1]});
      mesh.triangles.push_back({outer_rim[j0], inner_rim[j1], outer_rim[j1]});
    }
  }
  return mesh;
}

}  // namespace orthosim::mesh
