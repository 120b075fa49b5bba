#pragma once
// Signed-distance primitives and smooth CSG operators for the parametric hip phantom.
// Negative inside, positive outside, millimetres. The exact ones (sphere, capsule, round cone,
// thick triangle) are true distances; the ellipse-based ones are first-order approximations that
// are exact on the surface and have |∇f| close to 1 near it, which is all the mesher needs.
// Smooth union: the polynomial smooth minimum (Quílez), whose blend region is |a − b| < k;
// it keeps the Lipschitz bound of its arguments.
#include <algorithm>
#include <cmath>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "orthosim/geometry/closest_point_triangle.hpp"

namespace orthosim::phantom::sdf {

inline double sphere(const Eigen::Vector3d& p, const Eigen::Vector3d& c, double r) {
  return (p - c).norm() - r;
}

/// Segment a–b swept by a ball of radius r.
inline double capsule(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                      double r) {
  const Eigen::Vector3d ab = b - a;
  const double t = std::clamp((p - a).dot(ab) / ab.squaredNorm(), 0.0, 1.0);
  return (p - a - t * ab).norm() - r;
}

/// Tapered capsule: balls of radius ra at a and rb at b joined by their tangent cone (exact).
inline double round_cone(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                         const Eigen::Vector3d& b, double ra, double rb) {
  const Eigen::Vector3d ba = b - a;
  const double l2 = ba.squaredNorm();
  const double rr = ra - rb;
  const double a2 = l2 - rr * rr;
  const double il2 = 1.0 / l2;
  const Eigen::Vector3d pa = p - a;
  const double y = pa.dot(ba);
  const double z = y - l2;
  const double x2 = (pa * l2 - ba * y).squaredNorm();
  const double y2 = y * y * l2;
  const double z2 = z * z * l2;
  const double k = (rr > 0 ? 1.0 : -1.0) * rr * rr * x2;
  if ((z > 0 ? 1.0 : -1.0) * a2 * z2 > k) return std::sqrt(x2 + z2) * il2 - rb;
  if ((y > 0 ? 1.0 : -1.0) * a2 * y2 < k) return std::sqrt(x2 + y2) * il2 - ra;
  return (std::sqrt(x2 * a2 * il2) + y * rr) * il2 - ra;
}

/// Ellipsoid with semi-axes r along the columns of `frame` (orthonormal), centred at c.
/// First-order distance approximation k0(k0 − 1)/k1 (exact on the surface).
inline double ellipsoid(const Eigen::Vector3d& p, const Eigen::Vector3d& c,
                        const Eigen::Matrix3d& frame, const Eigen::Vector3d& r) {
  const Eigen::Vector3d q = frame.transpose() * (p - c);
  const double k0 = q.cwiseQuotient(r).norm();
  const double k1 = q.cwiseQuotient(r.cwiseProduct(r)).norm();
  if (k1 < 1e-12) return -r.minCoeff();
  return k0 * (k0 - 1.0) / k1;
}

/// Triangle abc thickened to a plate of half thickness r (rounded edges; exact distance).
inline double thick_triangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                             const Eigen::Vector3d& b, const Eigen::Vector3d& c, double r) {
  return std::sqrt(geometry::closest_point_on_triangle(p, a, b, c).squared_distance) - r;
}

/// Polynomial smooth minimum (blend width k mm); min(a, b) when k <= 0.
inline double smooth_union(double a, double b, double k) {
  if (k <= 0.0) return std::min(a, b);
  const double h = std::max(k - std::abs(a - b), 0.0) / k;
  return std::min(a, b) - h * h * k * 0.25;
}

/// a minus b with a blend of width k (removes material near the crease, never adds).
inline double smooth_difference(double a, double b, double k) {
  return -smooth_union(-a, b, k);
}

inline double smooth_intersection(double a, double b, double k) {
  return -smooth_union(-a, -b, k);
}

/// C¹ bump on [-1, 1]: (1 − x²)², 0 outside.
inline double bump(double x) {
  const double u = 1.0 - x * x;
  return (u > 0.0) ? u * u : 0.0;
}

/// Smoothstep from 0 (x <= 0) to 1 (x >= 1).
inline double smoothstep(double x) {
  const double t = std::clamp(x, 0.0, 1.0);
  return t * t * (3.0 - 2.0 * t);
}

/// Flat-topped window of angle (degrees): 1 for |x| <= plateau, smooth fall to 0 at
/// plateau + falloff.
inline double plateau(double x_deg, double plateau_deg, double falloff_deg) {
  const double ax = std::abs(x_deg);
  if (ax <= plateau_deg) return 1.0;
  return 1.0 - smoothstep((ax - plateau_deg) / falloff_deg);
}

/// Difference of two angles in degrees wrapped to (−180, 180].
inline double wrap_deg(double a) {
  double x = std::fmod(a + 180.0, 360.0);
  if (x < 0) x += 360.0;
  return x - 180.0;
}

}  // namespace orthosim::phantom::sdf
