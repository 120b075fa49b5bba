#pragma once
// Closest point on a triangle by Voronoi regions (§5.2, Fig. 5-8A; Ericson 2005, §5.1.5).
//
// The plane of triangle (a, b, c) splits into seven Voronoi regions: the vertex regions V1, V2,
// V3, the edge regions E12, E13, E23 and the face region F. The region holding the query point
// is found from six dot products (no normal, no square root, no allocation), and the closest
// point is the vertex, the projection on the edge or the projection on the plane.
//
// This is the hot loop of collision (pelvis vertex against femur triangle) and of ICP (point
// against the femur), so the common path is inline. Degenerate triangles (collinear corners,
// zero-length edges, all corners coincident) fall back to the closest of the three edges
// treated as segments, which is exact for them and always finite.
#include <Eigen/Core>

namespace orthosim::geometry {

/// The Voronoi region of Fig. 5-8A holding the closest point: a vertex (V1 = a, V2 = b,
/// V3 = c), the interior of an edge (E12 = ab, E13 = ac, E23 = bc) or the interior of the face.
enum class TriangleFeature : unsigned char { V1, V2, V3, E12, E13, E23, F };

/// "V1", "E23", "F" ... for logs and JSON.
const char* feature_name(TriangleFeature feature);

struct ClosestPointResult {
  Eigen::Vector3d point;        ///< closest point on the triangle (same frame as the inputs)
  double squared_distance = 0;  ///< |p − point|²
  TriangleFeature feature = TriangleFeature::F;
  /// Weights (u, v, w) of (a, b, c): point = u·a + v·b + w·c, u + v + w = 1, all in [0, 1].
  Eigen::Vector3d barycentric;
};

namespace detail {
/// Degenerate or rounding-ambiguous triangle: closest of the three edges as segments.
ClosestPointResult closest_point_on_degenerate_triangle(const Eigen::Vector3d& p,
                                                        const Eigen::Vector3d& a,
                                                        const Eigen::Vector3d& b,
                                                        const Eigen::Vector3d& c);

inline ClosestPointResult make_result(const Eigen::Vector3d& p, const Eigen::Vector3d& q,
                                      TriangleFeature feature, double u, double v, double w) {
  ClosestPointResult r;
  r.point = q;
  r.squared_distance = (p - q).squaredNorm();
  r.feature = feature;
  r.barycentric = Eigen::Vector3d(u, v, w);
  return r;
}
}  // namespace detail

/// Closest point to `p` on the triangle (a, b, c). Inputs in any one frame (mm).
/// Never allocates, never takes a square root; finite for any finite input, including
/// degenerate triangles.
inline ClosestPointResult closest_point_on_triangle(const Eigen::Vector3d& p,
                                                    const Eigen::Vector3d& a,
                                                    const Eigen::Vector3d& b,
                                                    const Eigen::Vector3d& c) {
  using detail::make_result;
  const Eigen::Vector3d ab = b - a;
  const Eigen::Vector3d ac = c - a;
  const Eigen::Vector3d ap = p - a;
  const double d1 = ab.dot(ap);
  const double d2 = ac.dot(ap);
  // V1: p projects behind a along both edges leaving a.
  if (d1 <= 0.0 && d2 <= 0.0) return make_result(p, a, TriangleFeature::V1, 1, 0, 0);

  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp);
  const double d4 = ac.dot(bp);
  // V2
  if (d3 >= 0.0 && d4 <= d3) return make_result(p, b, TriangleFeature::V2, 0, 1, 0);

  // E12: vc is (proportional to) the signed area of (p, a, b) in the triangle's plane.
  const double vc = d1 * d4 - d3 * d2;
  // A zero-length edge (denominator |ab|² = 0) has no interior: fall through to the others.
  if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 && d1 - d3 > 0.0) {
    const double v = d1 / (d1 - d3);
    return make_result(p, a + v * ab, TriangleFeature::E12, 1.0 - v, v, 0);
  }

  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp);
  const double d6 = ac.dot(cp);
  // V3
  if (d6 >= 0.0 && d5 <= d6) return make_result(p, c, TriangleFeature::V3, 0, 0, 1);

  // E13
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 && d2 - d6 > 0.0) {
    const double w = d2 / (d2 - d6);  // d2 − d6 = |ac|²
    return make_result(p, a + w * ac, TriangleFeature::E13, 1.0 - w, 0, w);
  }

  // E23
  const double va = d3 * d6 - d5 * d4;
  const double d43 = d4 - d3;
  const double d56 = d5 - d6;
  if (va <= 0.0 && d43 >= 0.0 && d56 >= 0.0 && d43 + d56 > 0.0) {
    const double w = d43 / (d43 + d56);  // d43 + d56 = |bc|²
    return make_result(p, b + w * (c - b), TriangleFeature::E23, 0, 1.0 - w, w);
  }

  // F: for a proper triangle all three areas are positive here, and their sum is
  // |ab × ac|² = |ab|²|ac|² sin²(angle at a) whatever p is. If an area is not positive, or the
  // sum is rounding noise (collinear corners: sin² below 1e-12), the triangle is degenerate
  // or too thin for the regions to be trusted: take the exact slow path.
  const double denom = va + vb + vc;
  if (!(va > 0.0 && vb > 0.0 && vc > 0.0) ||
      !(denom > 1e-12 * ab.squaredNorm() * ac.squaredNorm())) {
    return detail::closest_point_on_degenerate_triangle(p, a, b, c);
  }
  const double inv = 1.0 / denom;
  const double v = vb * inv;
  const double w = vc * inv;
  return make_result(p, a + v * ab + w * ac, TriangleFeature::F, 1.0 - v - w, v, w);
}

}  // namespace orthosim::geometry
