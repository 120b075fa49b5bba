#include "orthosim/mesh/plane_section.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Geometry>

namespace orthosim::mesh {
namespace {

double cross2(const Eigen::Vector2d& a, const Eigen::Vector2d& b) { return a.x() * b.y() - a.y() * b.x(); }

}  // namespace

namespace {

// Distance along the ray from the origin in direction `dir` to segment s, or -1 when it misses.
double ray_segment_distance(const std::array<Eigen::Vector2d, 2>& s, const Eigen::Vector2d& dir) {
  const Eigen::Vector2d e = s[1] - s[0];
  const double denom = cross2(dir, e);
  if (std::abs(denom) < 1e-15) return -1.0;
  // origin + t·dir = s0 + w·e
  const double t = cross2(s[0], e) / denom;
  const double w = cross2(s[0], dir) / denom;
  return t > 0.0 && w >= 0.0 && w <= 1.0 ? t : -1.0;
}

}  // namespace

std::vector<double> PlaneSection::ray_crossings(double angle_rad) const {
  const Eigen::Vector2d dir(std::cos(angle_rad), std::sin(angle_rad));
  std::vector<double> out;
  for (const auto& s : segments) {
    const double t = ray_segment_distance(s, dir);
    if (t > 0.0) out.push_back(t);
  }
  std::sort(out.begin(), out.end());
  return out;
}

std::optional<double> PlaneSection::first_crossing(double angle_rad) const {
  const Eigen::Vector2d dir(std::cos(angle_rad), std::sin(angle_rad));
  double best = std::numeric_limits<double>::infinity();
  for (const auto& s : segments) {
    const double t = ray_segment_distance(s, dir);
    if (t > 0.0) best = std::min(best, t);
  }
  if (!std::isfinite(best)) return std::nullopt;
  return best;
}

PlaneSection section_mesh(const TriangleMesh& mesh, const Eigen::Vector3d& origin, const Eigen::Vector3d& e1,
                          const Eigen::Vector3d& e2, double max_radius) {
  PlaneSection s;
  s.origin = origin;
  s.e1 = e1;
  s.e2 = e2;
  const Eigen::Vector3d n = e1.cross(e2).normalized();
  const double r2 = max_radius * max_radius;
  for (std::size_t t = 0; t < mesh.triangle_count(); ++t) {
    const Eigen::Vector3d p[3] = {mesh.corner(t, 0) - origin, mesh.corner(t, 1) - origin,
                                  mesh.corner(t, 2) - origin};
    if (max_radius > 0.0 && p[0].squaredNorm() > r2 && p[1].squaredNorm() > r2 && p[2].squaredNorm() > r2) {
      continue;
    }
    const double d[3] = {n.dot(p[0]), n.dot(p[1]), n.dot(p[2])};
    Eigen::Vector3d q[2];
    if (!triangle_plane_segment(p, d, n, q)) continue;
    s.segments.push_back({Eigen::Vector2d(q[0].dot(e1), q[0].dot(e2)), Eigen::Vector2d(q[1].dot(e1), q[1].dot(e2))});
  }
  return s;
}

SectionArea section_area(const PlaneSection& section) {
  // Green's theorem: A = ½ Σ a × b, centroid = Σ (a + b)(a × b) / (6A), over oriented segments.
  double twice_area = 0.0;
  Eigen::Vector2d moment = Eigen::Vector2d::Zero();
  for (const auto& s : section.segments) {
    const double c = cross2(s[0], s[1]);
    twice_area += c;
    moment += (s[0] + s[1]) * c;
  }
  SectionArea out;
  out.area_mm2 = 0.5 * twice_area;
  if (std::abs(twice_area) > 0.0) out.centroid = moment / (3.0 * twice_area);
  return out;
}

std::pair<Eigen::Vector3d, Eigen::Vector3d> plane_basis(const Eigen::Vector3d& axis) {
  const Eigen::Vector3d helper = std::abs(axis.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  const Eigen::Vector3d e1 = axis.cross(helper).normalized();
  const Eigen::Vector3d e2 = axis.cross(e1).normalized();
  return {e1, e2};
}

}  // namespace orthosim::mesh
