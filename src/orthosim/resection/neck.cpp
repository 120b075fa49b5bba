#include "orthosim/resection/neck.hpp"

#include <algorithm>
#include <cstdint>
#include <cmath>
#include <limits>
#include <vector>

#include <fmt/format.h>
#include <tbb/parallel_for.h>

#include "orthosim/core/error.hpp"
#include "orthosim/mesh/plane_section.hpp"

namespace orthosim::resection {

NeckAxis estimate_neck_axis(const mesh::TriangleMesh& femur, const Eigen::Vector3d& c, double r,
                            const std::string& source) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (std::size_t t = 0; t < femur.triangles.size(); ++t) {
    const Eigen::Vector3d m = (femur.corner(t, 0) + femur.corner(t, 1) + femur.corner(t, 2)) / 3.0;
    const double d = (m - c).norm();
    if (d < 1.3 * r || d > 1.6 * r) continue;
    sum += 0.5 * femur.scaled_normal(t).norm() * (m - c) / d;
  }
  if (sum.norm() < 1e-9)
    throw InputError(source, fmt::format("no femoral neck surface found 1.3–1.6 head radii ({:.1f} mm) "
                                         "from the head centre", r));
  return NeckAxis{c, sum.normalized(), r};
}

NeckSections neck_sections(const mesh::TriangleMesh& femur, const NeckAxis& a, const Eigen::Vector3d& up,
                           const Eigen::Vector3d& front, const std::vector<double>& distances, int rays) {
  NeckSections out;
  out.distance_mm = distances;
  out.rays = rays;
  const std::size_t planes = distances.size();
  out.area_mm2.assign(planes, std::numeric_limits<double>::quiet_NaN());
  out.rho_mm.assign(planes * static_cast<std::size_t>(rays), std::numeric_limits<float>::infinity());
  if (planes == 0 || rays <= 0) return out;
  const Eigen::Vector3d n = a.axis;
  const double reach = 2.0 * a.head_radius_mm;
  // The planes sorted by distance, and each facet listed under the planes its axial extent
  // spans (and only if a corner lies within reach of that plane's axis point): one pass over
  // the femur, then each plane cuts only its own facets.
  std::vector<std::size_t> order(planes);
  for (std::size_t k = 0; k < planes; ++k) order[k] = k;
  std::sort(order.begin(), order.end(), [&](std::size_t x, std::size_t y) { return distances[x] < distances[y]; });
  std::vector<double> sorted(planes);
  for (std::size_t k = 0; k < planes; ++k) sorted[k] = distances[order[k]];
  const double lo = sorted.front() - 1e-9, hi = sorted.back() + 1e-9;
  std::vector<std::vector<std::int32_t>> facets(planes);
  for (std::size_t t = 0; t < femur.triangle_count(); ++t) {
    double h[3];
    for (int c = 0; c < 3; ++c) h[c] = (femur.corner(t, c) - a.head_centre).dot(n);
    const double tmin = std::min({h[0], h[1], h[2]}), tmax = std::max({h[0], h[1], h[2]});
    if (tmax < lo || tmin > hi) continue;
    auto it = std::lower_bound(sorted.begin(), sorted.end(), tmin);
    for (; it != sorted.end() && *it <= tmax; ++it) {
      const std::size_t k = static_cast<std::size_t>(it - sorted.begin());
      const Eigen::Vector3d o = a.head_centre + sorted[k] * n;
      bool close = false;
      for (int c = 0; c < 3 && !close; ++c) close = (femur.corner(t, c) - o).squaredNorm() < reach * reach;
      if (close) facets[k].push_back(static_cast<std::int32_t>(t));
    }
  }
  tbb::parallel_for(std::size_t{0}, planes, [&](std::size_t k) {
    const std::size_t plane = order[k];
    mesh::PlaneSection section;
    section.origin = a.head_centre + sorted[k] * n;
    section.e1 = up;
    section.e2 = front;
    const Eigen::Vector3d normal = up.cross(front);
    for (const std::int32_t t : facets[k]) {
      const auto ti = static_cast<std::size_t>(t);
      const Eigen::Vector3d p[3] = {femur.corner(ti, 0) - section.origin, femur.corner(ti, 1) - section.origin,
                                    femur.corner(ti, 2) - section.origin};
      const double d[3] = {normal.dot(p[0]), normal.dot(p[1]), normal.dot(p[2])};
      Eigen::Vector3d q[2];
      if (!mesh::triangle_plane_segment(p, d, normal, q)) continue;
      section.segments.push_back({Eigen::Vector2d(q[0].dot(up), q[0].dot(front)), Eigen::Vector2d(q[1].dot(up), q[1].dot(front))});
    }
    if (section.segments.empty()) return;
    // Each segment is tested only against the rays within its angular extent seen from the
    // axis point (under 180° for a segment that misses the point), not against all of them.
    std::vector<float> first(static_cast<std::size_t>(rays), std::numeric_limits<float>::infinity());
    const double per_ray = rays / (2 * M_PI);
    for (const auto& seg : section.segments) {
      double a0 = std::atan2(seg[0].y(), seg[0].x()), a1 = std::atan2(seg[1].y(), seg[1].x());
      double span = a1 - a0;
      if (span > M_PI) span -= 2 * M_PI;
      if (span < -M_PI) span += 2 * M_PI;
      const double lo = std::min(a0, a0 + span), hi = std::max(a0, a0 + span);
      const Eigen::Vector2d e = seg[1] - seg[0];
      for (long r = static_cast<long>(std::floor(lo * per_ray)) - 1; r <= static_cast<long>(std::ceil(hi * per_ray)) + 1; ++r) {
        const double phi = r / per_ray;
        const Eigen::Vector2d dir(std::cos(phi), std::sin(phi));
        // origin + t·dir = s0 + w·e
        const double denom = dir.x() * e.y() - dir.y() * e.x();
        if (std::abs(denom) < 1e-15) continue;
        const double t = (seg[0].x() * e.y() - seg[0].y() * e.x()) / denom;
        const double w = (seg[0].x() * dir.y() - seg[0].y() * dir.x()) / denom;
        if (!(t > 0.0 && w >= 0.0 && w <= 1.0)) continue;
        const long k = ((r % rays) + rays) % rays;
        float& best = first[static_cast<std::size_t>(k)];
        best = std::min(best, static_cast<float>(t));
      }
    }
    double area = 0;
    bool closed = true;
    float* rho = out.rho_mm.data() + plane * static_cast<std::size_t>(rays);
    for (int r = 0; r < rays; ++r) {
      const float hit = first[static_cast<std::size_t>(r)];
      if (!std::isfinite(hit)) {
        closed = false;
        continue;
      }
      rho[r] = hit;
      area += 0.5 * static_cast<double>(hit) * hit * (2 * M_PI / rays);
    }
    if (closed) out.area_mm2[plane] = area;
  });
  return out;
}

NeckSection minimum_neck_section(const mesh::TriangleMesh& femur, const NeckAxis& a, const Eigen::Vector3d& reference) {
  const Eigen::Vector3d n = a.axis;
  Eigen::Vector3d e1 = reference - reference.dot(n) * n;
  e1 = e1.norm() > 1e-9 ? Eigen::Vector3d(e1.normalized()) : n.unitOrthogonal();
  const Eigen::Vector3d e2 = n.cross(e1);
  std::vector<double> distances;
  for (double d = 1.0 * a.head_radius_mm; d <= 1.8 * a.head_radius_mm + 1e-9; d += 0.5) distances.push_back(d);
  const NeckSections s = neck_sections(femur, a, e1, e2, distances);
  NeckSection best{std::numeric_limits<double>::infinity(), 0};
  for (std::size_t k = 0; k < distances.size(); ++k)
    if (std::isfinite(s.area_mm2[k]) && s.area_mm2[k] < best.min_area_mm2) best = {s.area_mm2[k], distances[k]};
  if (!std::isfinite(best.min_area_mm2)) best.min_area_mm2 = 0;
  return best;
}

double neck_clock_hours(const Eigen::Vector3d& p, const NeckAxis& a, const anatomy::HipFrames& f) {
  const Eigen::Matrix3d axes = f.femur_from_femoral_frame.linear();
  const Eigen::Vector3d sup = axes.col(2);
  const Eigen::Vector3d ant = -anatomy::side_sign(f.side) * axes.col(1);
  auto perp = [&](const Eigen::Vector3d& v) { return (v - v.dot(a.axis) * a.axis).eval(); };
  // Superior projected on the neck's cross-section is 12 o'clock; when the axis is (nearly)
  // superior itself, anterior gives 3 o'clock and 12 follows from the right-hand rule.
  Eigen::Vector3d up = perp(sup);
  if (up.norm() < 1e-6) up = perp(ant).cross(a.axis);
  up.normalize();
  Eigen::Vector3d front = perp(ant);
  front = (front - front.dot(up) * up).normalized();
  const Eigen::Vector3d d = perp(p - a.head_centre);
  double deg = std::atan2(d.dot(front), d.dot(up)) * 180.0 / M_PI;
  if (deg < 0) deg += 360;
  double h = deg / 30.0;
  if (h < 0.5 / 60.0) h += 12.0;
  return h;
}

}  // namespace orthosim::resection
