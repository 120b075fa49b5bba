// Alpha angle on a femur mesh (alpha_angle.hpp; Nötzli et al. 2002, dissertation Fig. 2-8).
#include "orthosim/anatomy/alpha_angle.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include "orthosim/core/error.hpp"
#include "orthosim/geometry/sphere_fit.hpp"

namespace orthosim::anatomy {
namespace {
constexpr double kDeg = std::numbers::pi / 180.0;

double cross2(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return a.x() * b.y() - a.y() * b.x();
}
}  // namespace

std::vector<double> PlaneSection::ray_crossings(double angle_rad) const {
  const Eigen::Vector2d dir(std::cos(angle_rad), std::sin(angle_rad));
  std::vector<double> out;
  for (const auto& s : segments) {
    const Eigen::Vector2d e = s[1] - s[0];
    const double denom = cross2(dir, e);
    if (std::abs(denom) < 1e-15) continue;
    // origin + t·dir = s0 + w·e
    const double t = cross2(s[0], e) / denom;
    const double w = cross2(s[0], dir) / denom;
    if (t > 0.0 && w >= 0.0 && w <= 1.0) out.push_back(t);
  }
  std::sort(out.begin(), out.end());
  return out;
}

std::optional<double> PlaneSection::first_crossing(double angle_rad) const {
  const Eigen::Vector2d dir(std::cos(angle_rad), std::sin(angle_rad));
  double best = std::numeric_limits<double>::infinity();
  for (const auto& s : segments) {
    const Eigen::Vector2d e = s[1] - s[0];
    const double denom = cross2(dir, e);
    if (std::abs(denom) < 1e-15) continue;
    const double t = cross2(s[0], e) / denom;
    const double w = cross2(s[0], dir) / denom;
    if (t > 0.0 && w >= 0.0 && w <= 1.0) best = std::min(best, t);
  }
  if (!std::isfinite(best)) return std::nullopt;
  return best;
}

PlaneSection section_mesh(const mesh::TriangleMesh& mesh, const Eigen::Vector3d& origin,
                          const Eigen::Vector3d& e1, const Eigen::Vector3d& e2,
                          double max_radius) {
  PlaneSection s;
  s.origin = origin;
  s.e1 = e1;
  s.e2 = e2;
  const Eigen::Vector3d n = e1.cross(e2).normalized();
  const double r2 = max_radius * max_radius;
  for (std::size_t t = 0; t < mesh.triangle_count(); ++t) {
    const Eigen::Vector3d p[3] = {mesh.corner(t, 0) - origin, mesh.corner(t, 1) - origin,
                                  mesh.corner(t, 2) - origin};
    if (max_radius > 0.0 && p[0].squaredNorm() > r2 && p[1].squaredNorm() > r2 &&
        p[2].squaredNorm() > r2) {
      continue;
    }
    const double d[3] = {n.dot(p[0]), n.dot(p[1]), n.dot(p[2])};
    // A vertex exactly on the plane counts as positive, so every crossing is found once.
    const bool pos[3] = {d[0] >= 0.0, d[1] >= 0.0, d[2] >= 0.0};
    if (pos[0] == pos[1] && pos[1] == pos[2]) continue;
    Eigen::Vector2d q[2];
    int k = 0;
    for (int i = 0; i < 3 && k < 2; ++i) {
      const int j = (i + 1) % 3;
      if (pos[i] != pos[j]) {
        const double w = d[i] / (d[i] - d[j]);
        const Eigen::Vector3d x = p[i] + w * (p[j] - p[i]);
        q[k++] = Eigen::Vector2d(x.dot(e1), x.dot(e2));
      }
    }
    if (k == 2) s.segments.push_back({q[0], q[1]});
  }
  return s;
}

ClockFrame ClockFrame::make(const Eigen::Vector3d& axis, const Eigen::Vector3d& superior,
                            const Eigen::Vector3d& anterior) {
  ClockFrame f;
  f.axis = axis.normalized();
  f.up = (superior - superior.dot(f.axis) * f.axis).normalized();
  Eigen::Vector3d a = anterior - anterior.dot(f.axis) * f.axis;
  a -= a.dot(f.up) * f.up;
  f.front = a.normalized();
  return f;
}

Eigen::Vector3d ClockFrame::hand(double clock_deg) const {
  return std::cos(clock_deg * kDeg) * up + std::sin(clock_deg * kDeg) * front;
}

double ClockFrame::clock_of(const Eigen::Vector3d& v) const {
  double c = std::atan2(v.dot(front), v.dot(up)) / kDeg;
  if (c < 0.0) c += 360.0;
  return c;
}

double alpha_from_profile(const std::function<std::optional<double>(double)>& first_crossing,
                          double radius, const AlphaAngleOptions& options) {
  const double limit = radius + options.tolerance_mm;
  auto exceeds = [&](double theta_deg) {
    const auto r = first_crossing(theta_deg * kDeg);
    // No crossing: the ray leaves through nothing (an open mesh); treat as not exceeding.
    return r.has_value() && *r > limit;
  };
  double previous = options.theta_start_deg;
  if (exceeds(previous)) return previous;  // the head itself is not round: report the start
  for (double theta = options.theta_start_deg - options.theta_step_deg;
       theta >= options.theta_stop_deg - 1e-9; theta -= options.theta_step_deg) {
    if (exceeds(theta)) {
      double hi = previous, lo = theta;  // hi: within the circle, lo: exceeds
      for (int i = 0; i < 20 && hi - lo > 0.005; ++i) {
        const double mid = 0.5 * (hi + lo);
        (exceeds(mid) ? lo : hi) = mid;
      }
      return 0.5 * (hi + lo);
    }
    previous = theta;
  }
  return std::numeric_limits<double>::quiet_NaN();
}

namespace {

struct NeckEstimate {
  Eigen::Vector3d axis;
  Eigen::Vector3d centre;
};

/// Neck axis from cross-section centroids (length-weighted centroids of the section contour near
/// the current axis), through planes perpendicular to `axis` at 1.0–1.6 radii from `centre`.
std::optional<NeckEstimate> estimate_neck(const mesh::TriangleMesh& femur,
                                          const Eigen::Vector3d& centre, double radius,
                                          const Eigen::Vector3d& axis) {
  std::vector<Eigen::Vector3d> centroids;
  std::vector<double> perimeters;
  const Eigen::Vector3d helper =
      std::abs(axis.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  const Eigen::Vector3d e1 = axis.cross(helper).normalized();
  const Eigen::Vector3d e2 = axis.cross(e1).normalized();
  for (double f = 1.0; f <= 1.6001; f += 0.05) {
    const Eigen::Vector3d o = centre + f * radius * axis;
    PlaneSection s = section_mesh(femur, o, e1, e2, 2.0 * radius);
    Eigen::Vector2d sum = Eigen::Vector2d::Zero();
    double length = 0.0;
    for (const auto& seg : s.segments) {
      const Eigen::Vector2d m = 0.5 * (seg[0] + seg[1]);
      if (m.norm() > 1.1 * radius) continue;  // other bone (trochanter) in the same plane
      const double l = (seg[1] - seg[0]).norm();
      sum += l * m;
      length += l;
    }
    if (length < radius) continue;  // no closed neck contour here
    const Eigen::Vector2d c = sum / length;
    centroids.push_back(o + c.x() * e1 + c.y() * e2);
    perimeters.push_back(length);
  }
  if (centroids.size() < 3) return std::nullopt;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& c : centroids) mean += c;
  mean /= static_cast<double>(centroids.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& c : centroids) cov += (c - mean) * (c - mean).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  Eigen::Vector3d dir = eig.eigenvectors().col(2);
  if (dir.dot(axis) < 0) dir = -dir;
  const std::size_t narrowest = static_cast<std::size_t>(
      std::min_element(perimeters.begin(), perimeters.end()) - perimeters.begin());
  const Eigen::Vector3d nc = mean + (centroids[narrowest] - mean).dot(dir) * dir;
  NeckEstimate out;
  out.centre = nc;
  out.axis = (nc - centre).normalized();
  return out;
}

geometry::SphereFit fit_head(const mesh::TriangleMesh& femur, const Eigen::Vector3d& centre,
                             double reach, const Eigen::Vector3d& axis, double min_angle_deg,
                             const std::string& source, std::size_t* used) {
  std::vector<Eigen::Vector3d> points;
  const double cos_max = std::cos(min_angle_deg * kDeg);
  for (const auto& v : femur.vertices) {
    const Eigen::Vector3d d = v - centre;
    const double r = d.norm();
    if (r > reach || r < 1e-9) continue;
    if (d.dot(axis) / r < cos_max) points.push_back(v);
  }
  if (points.size() < 20) {
    throw InputError(source, "femoral head not found near the FHC landmark (" +
                                 std::to_string(points.size()) + " head points)");
  }
  geometry::SphereFitOptions o;
  o.source = source;
  o.initial_centre = centre;
  geometry::SphereFit fit = geometry::fit_sphere(points, o);
  // One trimming pass: drop points off the sphere by more than 3 RMS (a fovea, a neighbouring
  // structure) and refit.
  std::vector<Eigen::Vector3d> kept;
  const double cut = std::max(3.0 * fit.rms, 0.05);
  for (const auto& p : points) {
    if (std::abs((p - fit.centre).norm() - fit.radius) <= cut) kept.push_back(p);
  }
  if (kept.size() >= 20 && kept.size() < points.size()) {
    o.initial_centre = fit.centre;
    fit = geometry::fit_sphere(kept, o);
  }
  *used = kept.size() >= 20 ? kept.size() : points.size();
  return fit;
}

}  // namespace

AlphaAngleResult measure_alpha_angle(const mesh::TriangleMesh& femur,
                                     const Eigen::Vector3d& head_centre_guess,
                                     const Eigen::Vector3d& superior,
                                     const Eigen::Vector3d& anterior,
                                     const AlphaAngleOptions& options,
                                     std::optional<double> only_clock_h) {
  if (femur.triangle_count() == 0) throw InputError(options.source, "mesh has no triangles");
  // Initial neck direction: the vertices within 45 mm of the head centre lean towards the neck.
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  std::size_t n = 0;
  for (const auto& v : femur.vertices) {
    if ((v - head_centre_guess).norm() < 45.0) {
      sum += v;
      ++n;
    }
  }
  if (n < 50) throw InputError(options.source, "no femoral head near the FHC landmark");
  Eigen::Vector3d axis = (sum / static_cast<double>(n) - head_centre_guess).normalized();
  Eigen::Vector3d centre = head_centre_guess;
  double radius = 0.0;
  AlphaAngleResult result;
  if (options.frame) {
    centre = options.frame->head_centre;
    radius = options.frame->head_radius;
    axis = options.frame->neck_axis.normalized();
    if (!(radius > 0) || !axis.allFinite()) throw InputError(options.source, "the given head/neck frame is not valid");
  }
  // Two rounds: head cap fit ↔ neck axis, each improving the other.
  for (int round = 0; round < (options.frame ? 0 : 3); ++round) {
    const double reach = radius > 0.0 ? 1.4 * radius : 40.0;
    const geometry::SphereFit fit = fit_head(femur, centre, reach, axis, round == 0 ? 120.0 : 100.0,
                                             options.source, &result.head_fit_points);
    centre = fit.centre;
    radius = fit.radius;
    result.head_fit_rms = fit.rms;
    const auto neck = estimate_neck(femur, centre, radius, axis);
    if (!neck) throw InputError(options.source, "femoral neck not found (no neck cross-sections)");
    axis = neck->axis;
    result.neck_centre = neck->centre;
  }
  result.head_centre = centre;
  result.head_radius = radius;
  result.neck_axis = axis;

  const ClockFrame frame = ClockFrame::make(axis, superior, anterior);
  auto alpha_at = [&](double clock_deg) {
    const Eigen::Vector3d hand = frame.hand(clock_deg);
    const PlaneSection s = section_mesh(femur, centre, axis, hand, 3.0 * radius);
    // Keep the half plane of this clock hand (v ≥ 0): the opposite clock is another profile.
    PlaneSection half = s;
    half.segments.clear();
    for (const auto& seg : s.segments) {
      if (seg[0].y() >= -1e-9 || seg[1].y() >= -1e-9) half.segments.push_back(seg);
    }
    return alpha_from_profile([&](double t) { return half.first_crossing(t); }, radius, options);
  };
  result.max_alpha_deg = -std::numeric_limits<double>::infinity();
  auto consider = [&](double clock_deg, double a) {
    if (std::isfinite(a) && a > result.max_alpha_deg) {
      result.max_alpha_deg = a;
      result.max_clock_h = clock_deg / 30.0;
    }
  };
  if (only_clock_h) {
    const double a = alpha_at(*only_clock_h * 30.0);
    result.clocks.push_back({*only_clock_h, a});
    consider(*only_clock_h * 30.0, a);
  } else {
    for (int h = 0; h < 12; ++h) {
      const double a = alpha_at(h * 30.0);
      result.clocks.push_back({static_cast<double>(h), a});
      consider(h * 30.0, a);
    }
    for (double c = 0.0; c < 360.0 - 1e-9; c += options.sweep_step_deg) {
      if (std::fmod(c, 30.0) == 0.0) continue;
      consider(c, alpha_at(c));
    }
  }
  if (!std::isfinite(result.max_alpha_deg)) result.max_alpha_deg = std::nan("");
  return result;
}

}  // namespace orthosim::anatomy
