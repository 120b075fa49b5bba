#include "orthosim/registration/femur_regions.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "orthosim/core/error.hpp"
#include "orthosim/core/random.hpp"
#include "orthosim/core/units.hpp"

namespace orthosim::registration {

namespace {
Eigen::Vector3d perpendicular_unit(const Eigen::Vector3d& v, const Eigen::Vector3d& axis) {
  const Eigen::Vector3d p = v - v.dot(axis) * axis;
  return p.normalized();
}
}  // namespace

double ProximalFemur::clock_deg(const Eigen::Vector3d& x) const {
  const Eigen::Vector3d e_sup = perpendicular_unit(superior, neck_axis);
  const Eigen::Vector3d e_ant = perpendicular_unit(anterior, neck_axis);
  const Eigen::Vector3d d = x - head_centre;
  return rad_to_deg(std::atan2(d.dot(e_ant), d.dot(e_sup)));
}

double ProximalFemur::neck_distance(const Eigen::Vector3d& x) const { return (x - head_centre).dot(neck_axis); }

Region classify_point(const ProximalFemur& f, const Eigen::Vector3d& x, const Eigen::Vector3d& normal,
                      const RegionRules& k) {
  const double r = f.head_radius;
  const Eigen::Vector3d d = x - f.head_centre;
  const double t = d.dot(f.neck_axis);
  const Eigen::Vector3d radial = d - t * f.neck_axis;
  const double rho = radial.norm();
  const double psi = f.clock_deg(x);
  // Facing away from the neck axis: visible from a portal around the neck, not a fold.
  const bool outward = rho > 0 && normal.dot(radial / rho) > 0.0;
  if (outward && t >= k.direct_t_min * r && t <= k.direct_t_max * r && psi >= k.direct_clock_min &&
      psi <= k.direct_clock_max) {
    return Region::direct;
  }
  if (outward && t >= k.intermediate_t_min * r && t <= k.intermediate_t_max * r &&
      psi >= k.intermediate_clock_min && psi <= k.intermediate_clock_max && rho <= k.intermediate_radial_max * r) {
    return Region::intermediate;
  }
  const double lateral_offset = d.dot(f.lateral);
  const double below = -d.dot(f.superior);
  if (normal.dot(f.lateral) >= k.lateral_normal_min && lateral_offset >= k.lateral_offset_min * r &&
      below >= k.lateral_below_min * r && below <= k.lateral_below_max * r) {
    return Region::lateral;
  }
  return Region::unspecified;
}

std::vector<Eigen::Vector3d> vertex_normals(const mesh::TriangleMesh& m) {
  std::vector<Eigen::Vector3d> n(m.vertex_count(), Eigen::Vector3d::Zero());
  for (std::size_t t = 0; t < m.triangle_count(); ++t) {
    const Eigen::Vector3d a = m.scaled_normal(t);  // length = 2·area: area weighting
    for (int k = 0; k < 3; ++k) n[static_cast<std::size_t>(m.triangles[t][static_cast<std::size_t>(k)])] += a;
  }
  for (auto& v : n) {
    const double l = v.norm();
    if (l > 0) v /= l;
  }
  return n;
}

std::vector<Region> classify_vertices(const mesh::TriangleMesh& m, const ProximalFemur& f, const RegionRules& rules) {
  const auto normals = vertex_normals(m);
  std::vector<Region> out(m.vertex_count(), Region::unspecified);
  for (std::size_t v = 0; v < m.vertex_count(); ++v) {
    if (normals[v].squaredNorm() > 0) out[v] = classify_point(f, m.vertices[v], normals[v], rules);
  }
  return out;
}

ProximalFemur estimate_proximal_femur(const mesh::TriangleMesh& m, const Eigen::Vector3d& h,
                                      const std::string& source) {
  if (m.vertex_count() < 10) throw InputError(source, "too few vertices to locate the femoral head and neck");
  ProximalFemur f;
  f.head_centre = h;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& v : m.vertices) mean += v;
  mean /= static_cast<double>(m.vertex_count());
  f.lateral = (mean.x() >= h.x() ? 1.0 : -1.0) * Eigen::Vector3d::UnitX();
  std::vector<double> dome;
  for (const auto& v : m.vertices) {
    const Eigen::Vector3d d = v - h;
    const double l = d.norm();
    if (l > 1e-9 && l < 60.0 && d.dot(f.superior) > std::cos(deg_to_rad(35.0)) * l) dome.push_back(l);
  }
  if (dome.size() < 5) throw InputError(source, "no femoral head surface above the FHC landmark");
  std::nth_element(dome.begin(), dome.begin() + static_cast<long>(dome.size() / 2), dome.end());
  f.head_radius = dome[dome.size() / 2];
  Eigen::Vector3d neck = Eigen::Vector3d::Zero();
  int count = 0;
  for (const auto& v : m.vertices) {
    const Eigen::Vector3d d = v - h;
    const double l = d.norm();
    if (l >= 1.3 * f.head_radius && l <= 1.9 * f.head_radius && d.dot(f.lateral) > 0) {
      neck += d;
      ++count;
    }
  }
  if (count < 5 || neck.norm() < 1e-9) throw InputError(source, "no femoral neck found lateral of the FHC landmark");
  f.neck_axis = neck.normalized();
  return f;
}

Pattern generate_pattern(const mesh::TriangleMesh& m, const ProximalFemur& f, std::span<const Region> regions,
                         int points, std::uint64_t seed, const RegionRules& rules, const std::string& source) {
  if (regions.empty()) throw InputError(source, "no access region selected");
  if (points < 3) throw InputError(source, "a pattern needs at least 3 points");
  const auto labels = classify_vertices(m, f, rules);
  Pattern pattern;
  pattern.source = source;
  const int k = static_cast<int>(regions.size());
  auto rng = make_stream_rng(seed, 0);
  for (int ri = 0; ri < k; ++ri) {
    const Region region = regions[static_cast<std::size_t>(ri)];
    const int want = points / k + (ri < points % k ? 1 : 0);
    std::vector<std::size_t> candidates;
    for (std::size_t v = 0; v < labels.size(); ++v) {
      if (labels[v] == region) candidates.push_back(v);
    }
    if (static_cast<int>(candidates.size()) < want) {
      throw InputError(source, std::string("region '") + to_string(region) + "' has " +
                                   std::to_string(candidates.size()) + " surface vertices, " +
                                   std::to_string(want) + " points asked");
    }
    // Farthest-point sampling: each new point is the candidate farthest from those chosen.
    std::vector<double> d2(candidates.size(), std::numeric_limits<double>::infinity());
    std::size_t next = static_cast<std::size_t>(uniform01(rng) * static_cast<double>(candidates.size()));
    next = std::min(next, candidates.size() - 1);
    for (int j = 0; j < want; ++j) {
      const Eigen::Vector3d p = m.vertices[candidates[next]];
      char name[64];
      std::snprintf(name, sizeof name, "%s_%02d", to_string(region), j + 1);
      pattern.points.push_back({name, p, region});
      std::size_t far = 0;
      double best = -1;
      for (std::size_t c = 0; c < candidates.size(); ++c) {
        d2[c] = std::min(d2[c], (m.vertices[candidates[c]] - p).squaredNorm());
        if (d2[c] > best) {
          best = d2[c];
          far = c;
        }
      }
      next = far;
    }
  }
  return pattern;
}

std::vector<Eigen::Vector3d> default_targets(const spatial::PointMeshQuery& surface, const ProximalFemur& f) {
  const Eigen::Vector3d e_sup = perpendicular_unit(f.superior, f.neck_axis);
  const Eigen::Vector3d e_ant = perpendicular_unit(f.anterior, f.neck_axis);
  const double alpha = deg_to_rad(40.0);
  std::vector<Eigen::Vector3d> out;
  for (double clock_deg : {0.0, 45.0, 90.0}) {
    const double psi = deg_to_rad(clock_deg);
    const Eigen::Vector3d dir =
        std::cos(alpha) * f.neck_axis + std::sin(alpha) * (std::cos(psi) * e_sup + std::sin(psi) * e_ant);
    out.push_back(surface.closest_point(f.head_centre + f.head_radius * dir).point);
  }
  return out;
}

std::vector<std::int32_t> roi_triangles(const mesh::TriangleMesh& m, double lower, double upper) {
  std::vector<std::int32_t> out;
  for (std::size_t t = 0; t < m.triangle_count(); ++t) {
    const double z = (m.corner(t, 0).z() + m.corner(t, 1).z() + m.corner(t, 2).z()) / 3.0;
    if (z >= lower && z <= upper) out.push_back(static_cast<std::int32_t>(t));
  }
  return out;
}

}  // namespace orthosim::registration
