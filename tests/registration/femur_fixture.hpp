#pragma once
// A crude proximal femur for registration tests, independent of the phantom: a head sphere
// (r = 24 mm at the origin), a neck cylinder along the neck axis (neck-shaft angle 130°,
// anteversion 12°, left hip frame: X lateral, Y posterior, Z superior) and a shaft cylinder.
// Built as the union of primitive surfaces with the parts inside another primitive removed
// (seams are approximate; registration only needs a surface, not a solid).
#include <array>
#include <cmath>
#include <functional>
#include <vector>

#include "orthosim/core/units.hpp"
#include "orthosim/mesh/primitives.hpp"
#include "orthosim/registration/femur_regions.hpp"

namespace orthosim::test {

struct FemurFixture {
  mesh::TriangleMesh mesh;
  registration::ProximalFemur femur;
};

inline FemurFixture make_femur_fixture(int resolution = 64) {
  using Eigen::Vector3d;
  const double r = 24.0;
  const double tilt = deg_to_rad(40.0), ante = deg_to_rad(12.0);
  const Vector3d n(std::cos(tilt) * std::cos(ante), -std::cos(tilt) * std::sin(ante), -std::sin(tilt));
  const double neck_len = 58.0, neck_r = 15.5;
  const Vector3d neck_end = neck_len * n;
  const Vector3d shaft_base(neck_end.x(), neck_end.y(), -140.0);
  const double shaft_r = 17.0, shaft_h = 140.0 + neck_end.z() + 12.0;
  struct Part {
    mesh::TriangleMesh m;
    std::function<bool(const Vector3d&)> inside;
  };
  auto in_cyl = [](Vector3d base, Vector3d axis, double rad, double h) {
    return [=](const Vector3d& p) {
      const double t = (p - base).dot(axis);
      return t > 1e-6 && t < h - 1e-6 && ((p - base) - t * axis).norm() < rad - 1e-6;
    };
  };
  std::vector<Part> parts;
  parts.push_back({mesh::make_icosphere(Vector3d::Zero(), r, resolution >= 64 ? 5 : 4),
                   [=](const Vector3d& p) { return p.norm() < r - 1e-6; }});
  parts.push_back({mesh::make_cylinder(Vector3d::Zero(), n, neck_r, neck_len, resolution),
                   in_cyl(Vector3d::Zero(), n, neck_r, neck_len)});
  parts.push_back({mesh::make_cylinder(shaft_base, Vector3d::UnitZ(), shaft_r, shaft_h, resolution),
                   in_cyl(shaft_base, Vector3d::UnitZ(), shaft_r, shaft_h)});
  FemurFixture f;
  for (std::size_t i = 0; i < parts.size(); ++i) {
    const auto& m = parts[i].m;
    const auto offset = static_cast<std::int32_t>(f.mesh.vertices.size());
    f.mesh.vertices.insert(f.mesh.vertices.end(), m.vertices.begin(), m.vertices.end());
    for (std::size_t t = 0; t < m.triangle_count(); ++t) {
      // Drop a triangle whose centroid is inside another part.
      const Vector3d c = (m.corner(t, 0) + m.corner(t, 1) + m.corner(t, 2)) / 3.0;
      bool hidden = false;
      for (std::size_t j = 0; j < parts.size(); ++j) hidden = hidden || (j != i && parts[j].inside(c));
      if (hidden) continue;
      const auto& tri = m.triangles[t];
      f.mesh.triangles.push_back({tri[0] + offset, tri[1] + offset, tri[2] + offset});
    }
  }
  // Split long cylinder facets (longest-edge bisection, 3 mm) so that vertices sample the
  // surface densely and the hierarchy's boxes stay small; T-junctions do not matter here.
  mesh::TriangleMesh fine;
  fine.vertices = f.mesh.vertices;
  std::vector<std::array<std::int32_t, 3>> work = f.mesh.triangles;
  while (!work.empty()) {
    auto tri = work.back();
    work.pop_back();
    int longest = 0;
    double len = -1;
    for (int e = 0; e < 3; ++e) {
      const double l = (fine.vertices[(std::size_t)tri[(std::size_t)e]] - fine.vertices[(std::size_t)tri[(std::size_t)((e + 1) % 3)]]).norm();
      if (l > len) { len = l; longest = e; }
    }
    if (len <= 3.0) { fine.triangles.push_back(tri); continue; }
    const auto a = tri[(std::size_t)longest], b = tri[(std::size_t)((longest + 1) % 3)], c = tri[(std::size_t)((longest + 2) % 3)];
    fine.vertices.push_back(0.5 * (fine.vertices[(std::size_t)a] + fine.vertices[(std::size_t)b]));
    const auto m = static_cast<std::int32_t>(fine.vertices.size() - 1);
    work.push_back({a, m, c});
    work.push_back({m, b, c});
  }
  f.mesh = std::move(fine);
  f.femur.head_centre = Vector3d::Zero();
  f.femur.head_radius = r;
  f.femur.neck_axis = n;
  return f;
}

}  // namespace orthosim::test
