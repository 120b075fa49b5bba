#pragma once
// Analytic test surfaces for point-to-mesh and ICP tests (shared by tests/registration):
// a closed, asymmetric "bumpy sphere" (so that registration is well-posed) and an open height
// field with two hills (to build an ICP local minimum). Triangles counter-clockwise from outside.
#include <cmath>
#include <functional>
#include <numbers>

#include "orthosim/mesh/triangle_mesh.hpp"

namespace orthosim::test {

/// r(θ, φ) = radius · (1 + 0.12 sin 3θ cos 2φ + 0.08 cos 5φ sin θ + 0.05 cos θ) on a
/// latitude–longitude grid; about 2·slices·stacks triangles.
inline mesh::TriangleMesh make_bumpy_sphere(double radius, int slices, int stacks,
                                            const Eigen::Vector3d& centre = Eigen::Vector3d::Zero()) {
  mesh::TriangleMesh m;
  auto r_of = [&](double theta, double phi) {
    return radius * (1 + 0.12 * std::sin(3 * theta) * std::cos(2 * phi) +
                     0.08 * std::cos(5 * phi) * std::sin(theta) + 0.05 * std::cos(theta));
  };
  const double pi = std::numbers::pi;
  m.vertices.push_back(centre + Eigen::Vector3d(0, 0, r_of(0, 0)));
  for (int i = 1; i < stacks; ++i) {
    const double theta = pi * i / stacks;
    for (int j = 0; j < slices; ++j) {
      const double phi = 2 * pi * j / slices;
      const double r = r_of(theta, phi);
      m.vertices.push_back(centre + r * Eigen::Vector3d(std::sin(theta) * std::cos(phi),
                                                        std::sin(theta) * std::sin(phi), std::cos(theta)));
    }
  }
  m.vertices.push_back(centre + Eigen::Vector3d(0, 0, -r_of(pi, 0)));
  const int south = static_cast<int>(m.vertices.size()) - 1;
  auto ring = [&](int i, int j) { return 1 + (i - 1) * slices + ((j % slices) + slices) % slices; };
  for (int j = 0; j < slices; ++j) m.triangles.push_back({0, ring(1, j), ring(1, j + 1)});
  for (int i = 1; i < stacks - 1; ++i) {
    for (int j = 0; j < slices; ++j) {
      m.triangles.push_back({ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)});
      m.triangles.push_back({ring(i, j), ring(i + 1, j + 1), ring(i, j + 1)});
    }
  }
  for (int j = 0; j < slices; ++j) m.triangles.push_back({south, ring(stacks - 1, j + 1), ring(stacks - 1, j)});
  return m;
}

/// Height field z = h(x, y) over [x0, x1] × [y0, y1] with n × n cells (open surface, normals +z).
inline mesh::TriangleMesh make_height_field(const std::function<double(double, double)>& h, double x0,
                                            double x1, double y0, double y1, int n) {
  mesh::TriangleMesh m;
  for (int i = 0; i <= n; ++i) {
    for (int j = 0; j <= n; ++j) {
      const double x = x0 + (x1 - x0) * i / n, y = y0 + (y1 - y0) * j / n;
      m.vertices.emplace_back(x, y, h(x, y));
    }
  }
  auto id = [&](int i, int j) { return i * (n + 1) + j; };
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      m.triangles.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      m.triangles.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  }
  return m;
}

}  // namespace orthosim::test
