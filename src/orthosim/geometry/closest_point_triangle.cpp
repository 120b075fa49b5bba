#include "orthosim/geometry/closest_point_triangle.hpp"

namespace orthosim::geometry {

const char* feature_name(TriangleFeature feature) {
  switch (feature) {
    case TriangleFeature::V1: return "V1";
    case TriangleFeature::V2: return "V2";
    case TriangleFeature::V3: return "V3";
    case TriangleFeature::E12: return "E12";
    case TriangleFeature::E13: return "E13";
    case TriangleFeature::E23: return "E23";
    case TriangleFeature::F: return "F";
  }
  return "?";
}

namespace detail {
namespace {

struct SegmentPoint {
  double t = 0;  // parameter along s → e, in [0, 1]
  double squared_distance = 0;
};

// Closest point on the segment s + t (e − s), t ∈ [0, 1]; a zero-length segment is its end.
SegmentPoint closest_on_segment(const Eigen::Vector3d& p, const Eigen::Vector3d& s,
                                const Eigen::Vector3d& e) {
  const Eigen::Vector3d d = e - s;
  const double len2 = d.squaredNorm();
  double t = 0.0;
  if (len2 > 0.0) {
    t = d.dot(p - s) / len2;
    t = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
  }
  return {t, (p - (s + t * d)).squaredNorm()};
}

}  // namespace

ClosestPointResult closest_point_on_degenerate_triangle(const Eigen::Vector3d& p,
                                                        const Eigen::Vector3d& a,
                                                        const Eigen::Vector3d& b,
                                                        const Eigen::Vector3d& c) {
  // A degenerate triangle is the union of its three edges (a segment or a point), so the
  // closest point is the best of the three segment projections. For a near-degenerate but
  // proper triangle reached through rounding, the interior might be closer: compare with the
  // plane projection when it lies inside (barycentrics from the normal equations).
  const SegmentPoint s_ab = closest_on_segment(p, a, b);
  const SegmentPoint s_ac = closest_on_segment(p, a, c);
  const SegmentPoint s_bc = closest_on_segment(p, b, c);

  auto edge_result = [&](const SegmentPoint& s, int edge) {
    // edge 0: ab, 1: ac, 2: bc. Ends map to vertex features.
    double u = 0, v = 0, w = 0;
    TriangleFeature f = TriangleFeature::F;
    if (edge == 0) {
      u = 1.0 - s.t; v = s.t;
      f = s.t <= 0.0 ? TriangleFeature::V1 : (s.t >= 1.0 ? TriangleFeature::V2 : TriangleFeature::E12);
    } else if (edge == 1) {
      u = 1.0 - s.t; w = s.t;
      f = s.t <= 0.0 ? TriangleFeature::V1 : (s.t >= 1.0 ? TriangleFeature::V3 : TriangleFeature::E13);
    } else {
      v = 1.0 - s.t; w = s.t;
      f = s.t <= 0.0 ? TriangleFeature::V2 : (s.t >= 1.0 ? TriangleFeature::V3 : TriangleFeature::E23);
    }
    if (f == TriangleFeature::V1) { u = 1; v = 0; w = 0; }
    if (f == TriangleFeature::V2) { u = 0; v = 1; w = 0; }
    if (f == TriangleFeature::V3) { u = 0; v = 0; w = 1; }
    const Eigen::Vector3d q = u * a + v * b + w * c;
    return make_result(p, q, f, u, v, w);
  };

  ClosestPointResult best = edge_result(s_ab, 0);
  if (s_ac.squared_distance < best.squared_distance) best = edge_result(s_ac, 1);
  if (s_bc.squared_distance < best.squared_distance) best = edge_result(s_bc, 2);

  // Interior candidate for a thin but proper triangle.
  const Eigen::Vector3d ab = b - a;
  const Eigen::Vector3d ac = c - a;
  const Eigen::Vector3d ap = p - a;
  const double aa = ab.dot(ab), bb = ac.dot(ac), abac = ab.dot(ac);
  const double det = aa * bb - abac * abac;
  if (det > 0.0) {
    const double r1 = ab.dot(ap), r2 = ac.dot(ap);
    const double v = (bb * r1 - abac * r2) / det;
    const double w = (aa * r2 - abac * r1) / det;
    const double u = 1.0 - v - w;
    if (u >= 0.0 && v >= 0.0 && w >= 0.0 && u <= 1.0 && v <= 1.0 && w <= 1.0) {
      const ClosestPointResult face = make_result(p, a + v * ab + w * ac, TriangleFeature::F, u, v, w);
      if (face.squared_distance < best.squared_distance) best = face;
    }
  }
  return best;
}

}  // namespace detail
}  // namespace orthosim::geometry
