// Bounding spheres (§5.2): leaves of the hierarchy are the tight sphere of each triangle, merged
// nodes enclose their children's spheres.
#include "orthosim/geometry/bounding_sphere.hpp"

#include <algorithm>
#include <cmath>

namespace orthosim::geometry {

Sphere smallest_enclosing_sphere(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                 const Eigen::Vector3d& c) {
  // The smallest sphere of three points has either two of them on a diameter (the longest edge,
  // when the opposite corner falls inside that sphere: right, obtuse or degenerate triangles)
  // or all three on its boundary (the circumsphere of an acute triangle).
  const double lab = (b - a).squaredNorm();
  const double lbc = (c - b).squaredNorm();
  const double lca = (a - c).squaredNorm();
  const Eigen::Vector3d* p = &a;
  const Eigen::Vector3d* q = &b;
  const Eigen::Vector3d* o = &c;
  if (lbc >= lab && lbc >= lca) {
    p = &b, q = &c, o = &a;
  } else if (lca >= lab && lca >= lbc) {
    p = &c, q = &a, o = &b;
  }
  Sphere s;
  s.centre = 0.5 * (*p + *q);
  s.radius = 0.5 * (*q - *p).norm();
  if ((*o - s.centre).norm() <= s.radius) return s;

  // Circumcentre relative to a: ((|ac|² (ab × ac) × ab) + (|ab|² ac × (ab × ac))) / (2 |ab × ac|²).
  const Eigen::Vector3d ab = b - a;
  const Eigen::Vector3d ac = c - a;
  const Eigen::Vector3d n = ab.cross(ac);
  const double n2 = n.squaredNorm();
  if (!(n2 > 0)) return s;  // unreachable for finite input: collinear points are covered above
  const Eigen::Vector3d offset = (ac.squaredNorm() * n.cross(ab) + ab.squaredNorm() * ac.cross(n)) / (2.0 * n2);
  s.centre = a + offset;
  // The largest of the three distances, so that rounding never leaves a corner outside.
  s.radius = std::max({(a - s.centre).norm(), (b - s.centre).norm(), (c - s.centre).norm()});
  return s;
}

Sphere enclosing_sphere(const Sphere& s, const Sphere& t) {
  const Eigen::Vector3d d = t.centre - s.centre;
  const double dist = d.norm();
  if (dist + t.radius <= s.radius) return s;
  if (dist + s.radius <= t.radius) return t;
  Sphere out;
  out.radius = 0.5 * (dist + s.radius + t.radius);
  // dist > 0 here: equal centres would have made one sphere contain the other.
  out.centre = s.centre + d * ((out.radius - s.radius) / dist);
  return out;
}

namespace {
double radius_about(const Eigen::Vector3d& c, std::span<const Sphere> spheres) {
  double r = 0;
  for (const Sphere& s : spheres) r = std::max(r, (s.centre - c).norm() + s.radius);
  return r;
}
}  // namespace

Sphere enclosing_sphere(std::span<const Sphere> spheres) {
  if (spheres.empty()) return {};
  if (spheres.size() == 1) return spheres[0];
  if (spheres.size() == 2) return enclosing_sphere(spheres[0], spheres[1]);

  // Largest sphere: when it contains every other one it is the answer (common in the upper
  // levels of the hierarchy, where one big child dwarfs the rest).
  const Sphere* largest = &spheres[0];
  for (const Sphere& s : spheres)
    if (s.radius > largest->radius) largest = &s;
  bool all_inside = true;
  for (const Sphere& s : spheres) {
    if ((s.centre - largest->centre).norm() + s.radius > largest->radius) {
      all_inside = false;
      break;
    }
  }
  if (all_inside) return *largest;

  // Ritter-style growth: start from the two spheres farthest apart (found from the first one),
  // then enclose any sphere left outside, twice over.
  auto farthest_from = [&](const Eigen::Vector3d& p) {
    const Sphere* best = &spheres[0];
    double best_d = -1;
    for (const Sphere& s : spheres) {
      const double d = (s.centre - p).norm() + s.radius;
      if (d > best_d) best_d = d, best = &s;
    }
    return best;
  };
  const Sphere* s1 = farthest_from(spheres[0].centre);
  const Sphere* s2 = farthest_from(s1->centre);
  Sphere ritter = enclosing_sphere(*s1, *s2);
  for (int pass = 0; pass < 2; ++pass)
    for (const Sphere& s : spheres) ritter = enclosing_sphere(ritter, s);
  ritter.radius = radius_about(ritter.centre, spheres);

  // Bădoiu–Clarkson: step towards the farthest point with step 1/(k+1); converges to the
  // smallest enclosing ball. Started at Ritter's centre: a dozen steps for the small child sets
  // of the hierarchy (more cost build time for little radius), more for large sets.
  Sphere best = ritter;
  Eigen::Vector3d c = ritter.centre;
  const int steps = spheres.size() <= 8 ? 12 : 32;
  for (int k = 1; k <= steps; ++k) {
    const Sphere* f = nullptr;
    double fd = -1;
    for (const Sphere& s : spheres) {
      const double d = (s.centre - c).norm() + s.radius;
      if (d > fd) fd = d, f = &s;
    }
    if (fd < best.radius) best = Sphere{c, fd};
    const Eigen::Vector3d dir = f->centre - c;
    const double len = dir.norm();
    const Eigen::Vector3d far_point = len > 0 ? Eigen::Vector3d(f->centre + dir * (f->radius / len))
                                              : Eigen::Vector3d(f->centre + Eigen::Vector3d(f->radius, 0, 0));
    c += (far_point - c) / static_cast<double>(k + 1);
  }
  const double final_r = radius_about(c, spheres);
  if (final_r < best.radius) best = Sphere{c, final_r};
  return best;
}

bool contains(const Sphere& outer, const Sphere& inner, double tolerance) {
  return (inner.centre - outer.centre).norm() + inner.radius <= outer.radius + tolerance;
}

}  // namespace orthosim::geometry
