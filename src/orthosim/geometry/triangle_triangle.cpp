// Triangle–triangle intersection by orientation predicates and triangle–triangle distance.
// The predicates are the sign tests of the classic segment–triangle test; a sign that rounds to
// zero is treated as "touching", which errs on the side of reporting contact (a contact within
// rounding of 0 mm is below every touching threshold anyway).
#include "orthosim/geometry/triangle_triangle.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include "orthosim/geometry/closest_point_triangle.hpp"

namespace orthosim::geometry {

double orient3d(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c,
                const Eigen::Vector3d& d) {
  return (a - d).dot((b - d).cross(c - d));
}

namespace {

using Vec2 = Eigen::Vector2d;

double orient2d(const Vec2& a, const Vec2& b, const Vec2& c) {
  return (b.x() - a.x()) * (c.y() - a.y()) - (b.y() - a.y()) * (c.x() - a.x());
}

bool on_segment_2d(const Vec2& a, const Vec2& b, const Vec2& p) {
  return std::min(a.x(), b.x()) <= p.x() && p.x() <= std::max(a.x(), b.x()) &&
         std::min(a.y(), b.y()) <= p.y() && p.y() <= std::max(a.y(), b.y());
}

bool segments_intersect_2d(const Vec2& p1, const Vec2& q1, const Vec2& p2, const Vec2& q2) {
  const double d1 = orient2d(p2, q2, p1);
  const double d2 = orient2d(p2, q2, q1);
  const double d3 = orient2d(p1, q1, p2);
  const double d4 = orient2d(p1, q1, q2);
  if (((d1 > 0 && d2 < 0) || (d1 < 0 && d2 > 0)) && ((d3 > 0 && d4 < 0) || (d3 < 0 && d4 > 0)))
    return true;
  if (d1 == 0 && on_segment_2d(p2, q2, p1)) return true;
  if (d2 == 0 && on_segment_2d(p2, q2, q1)) return true;
  if (d3 == 0 && on_segment_2d(p1, q1, p2)) return true;
  if (d4 == 0 && on_segment_2d(p1, q1, q2)) return true;
  return false;
}

bool point_in_triangle_2d(const Vec2& p, const Vec2& a, const Vec2& b, const Vec2& c) {
  const double s1 = orient2d(a, b, p);
  const double s2 = orient2d(b, c, p);
  const double s3 = orient2d(c, a, p);
  return (s1 >= 0 && s2 >= 0 && s3 >= 0) || (s1 <= 0 && s2 <= 0 && s3 <= 0);
}

/// Drops the coordinate along which `normal` is largest, keeping the other two.
int dominant_axis(const Eigen::Vector3d& normal) {
  const Eigen::Vector3d n = normal.cwiseAbs();
  if (n.x() >= n.y() && n.x() >= n.z()) return 0;
  return n.y() >= n.z() ? 1 : 2;
}

Vec2 project(const Eigen::Vector3d& p, int drop) {
  switch (drop) {
    case 0: return {p.y(), p.z()};
    case 1: return {p.z(), p.x()};
    default: return {p.x(), p.y()};
  }
}

/// Coplanar closed triangles: any edge pair crossing, or a vertex of one inside the other.
bool coplanar_triangles_intersect(const std::array<const Eigen::Vector3d*, 3>& ta,
                                  const std::array<const Eigen::Vector3d*, 3>& tb,
                                  const Eigen::Vector3d& normal, Eigen::Vector3d* point) {
  const int drop = dominant_axis(normal);
  std::array<Vec2, 3> a, b;
  for (int i = 0; i < 3; ++i) a[i] = project(*ta[i], drop), b[i] = project(*tb[i], drop);
  for (int i = 0; i < 3; ++i) {
    if (point_in_triangle_2d(a[i], b[0], b[1], b[2])) {
      if (point) *point = *ta[i];
      return true;
    }
    if (point_in_triangle_2d(b[i], a[0], a[1], a[2])) {
      if (point) *point = *tb[i];
      return true;
    }
  }
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      if (segments_intersect_2d(a[i], a[(i + 1) % 3], b[j], b[(j + 1) % 3])) {
        if (point) {
          const auto cp = closest_points_segments(*ta[i], *ta[(i + 1) % 3], *tb[j], *tb[(j + 1) % 3]);
          *point = 0.5 * (cp.on_first + cp.on_second);
        }
        return true;
      }
    }
  }
  return false;
}

/// Segment [p, q] against triangle (a, b, c) given the orientations sp, sq of p and q.
bool crossing_segment(const Eigen::Vector3d& p, const Eigen::Vector3d& q, double sp, double sq,
                      const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c,
                      Eigen::Vector3d* point) {
  if ((sp > 0 && sq > 0) || (sp < 0 && sq < 0)) return false;
  if (sp == 0 && sq == 0) return false;  // in the plane: the caller's coplanar test decides
  const double s1 = orient3d(p, q, a, b);
  const double s2 = orient3d(p, q, b, c);
  const double s3 = orient3d(p, q, c, a);
  if (!((s1 >= 0 && s2 >= 0 && s3 >= 0) || (s1 <= 0 && s2 <= 0 && s3 <= 0))) return false;
  if (point) *point = p + (sp / (sp - sq)) * (q - p);
  return true;
}

}  // namespace

bool segment_intersects_triangle(const Eigen::Vector3d& p, const Eigen::Vector3d& q,
                                 const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                 const Eigen::Vector3d& c, Eigen::Vector3d* point) {
  const double sp = orient3d(a, b, c, p);
  const double sq = orient3d(a, b, c, q);
  if (sp == 0 && sq == 0) {
    const Eigen::Vector3d n = (b - a).cross(c - a);
    const int drop = dominant_axis(n);
    const Vec2 p2 = project(p, drop), q2 = project(q, drop);
    const Vec2 a2 = project(a, drop), b2 = project(b, drop), c2 = project(c, drop);
    if (point_in_triangle_2d(p2, a2, b2, c2)) {
      if (point) *point = p;
      return true;
    }
    if (point_in_triangle_2d(q2, a2, b2, c2)) {
      if (point) *point = q;
      return true;
    }
    const std::array<const Eigen::Vector3d*, 3> t{&a, &b, &c};
    const std::array<Vec2, 3> t2{a2, b2, c2};
    for (int j = 0; j < 3; ++j) {
      if (segments_intersect_2d(p2, q2, t2[j], t2[(j + 1) % 3])) {
        if (point) *point = closest_points_segments(p, q, *t[j], *t[(j + 1) % 3]).on_first;
        return true;
      }
    }
    return false;
  }
  return crossing_segment(p, q, sp, sq, a, b, c, point);
}

bool triangles_intersect(const Eigen::Vector3d& a0, const Eigen::Vector3d& a1,
                         const Eigen::Vector3d& a2, const Eigen::Vector3d& b0,
                         const Eigen::Vector3d& b1, const Eigen::Vector3d& b2,
                         Eigen::Vector3d* point) {
  // Corners of a against the plane of b: all strictly on one side → disjoint (the cheap reject
  // that decides almost every pair the broad phase passes on).
  const double da0 = orient3d(b0, b1, b2, a0);
  const double da1 = orient3d(b0, b1, b2, a1);
  const double da2 = orient3d(b0, b1, b2, a2);
  if ((da0 > 0 && da1 > 0 && da2 > 0) || (da0 < 0 && da1 < 0 && da2 < 0)) return false;
  const double db0 = orient3d(a0, a1, a2, b0);
  const double db1 = orient3d(a0, a1, a2, b1);
  const double db2 = orient3d(a0, a1, a2, b2);
  if ((db0 > 0 && db1 > 0 && db2 > 0) || (db0 < 0 && db1 < 0 && db2 < 0)) return false;

  const std::array<const Eigen::Vector3d*, 3> ta{&a0, &a1, &a2};
  const std::array<const Eigen::Vector3d*, 3> tb{&b0, &b1, &b2};
  if (da0 == 0 && da1 == 0 && da2 == 0) {
    Eigen::Vector3d n = (b1 - b0).cross(b2 - b0);
    if (n.squaredNorm() == 0) n = (a1 - a0).cross(a2 - a0);
    return coplanar_triangles_intersect(ta, tb, n, point);
  }
  const std::array<double, 3> da{da0, da1, da2};
  const std::array<double, 3> db{db0, db1, db2};
  for (int i = 0; i < 3; ++i) {
    const int j = (i + 1) % 3;
    if (crossing_segment(*ta[i], *ta[j], da[i], da[j], b0, b1, b2, point)) return true;
    if (crossing_segment(*tb[i], *tb[j], db[i], db[j], a0, a1, a2, point)) return true;
  }
  // An edge lying in the other's plane (both ends orient to 0) while the triangles are not
  // coplanar: test it in that plane.
  for (int i = 0; i < 3; ++i) {
    const int j = (i + 1) % 3;
    if (da[i] == 0 && da[j] == 0 && segment_intersects_triangle(*ta[i], *ta[j], b0, b1, b2, point))
      return true;
    if (db[i] == 0 && db[j] == 0 && segment_intersects_triangle(*tb[i], *tb[j], a0, a1, a2, point))
      return true;
  }
  return false;
}

SegmentClosestPoints closest_points_segments(const Eigen::Vector3d& p1, const Eigen::Vector3d& q1,
                                             const Eigen::Vector3d& p2, const Eigen::Vector3d& q2) {
  const Eigen::Vector3d d1 = q1 - p1;
  const Eigen::Vector3d d2 = q2 - p2;
  const Eigen::Vector3d r = p1 - p2;
  const double a = d1.squaredNorm();
  const double e = d2.squaredNorm();
  const double f = d2.dot(r);
  double s = 0, t = 0;
  constexpr double kTiny = 1e-300;
  if (a <= kTiny && e <= kTiny) {
    s = t = 0;
  } else if (a <= kTiny) {
    s = 0;
    t = std::clamp(f / e, 0.0, 1.0);
  } else {
    const double c = d1.dot(r);
    if (e <= kTiny) {
      t = 0;
      s = std::clamp(-c / a, 0.0, 1.0);
    } else {
      const double b = d1.dot(d2);
      const double denom = a * e - b * b;  // ≥ 0; 0 when parallel
      s = denom > 0 ? std::clamp((b * f - c * e) / denom, 0.0, 1.0) : 0.0;
      t = (b * s + f) / e;
      if (t < 0) {
        t = 0;
        s = std::clamp(-c / a, 0.0, 1.0);
      } else if (t > 1) {
        t = 1;
        s = std::clamp((b - c) / a, 0.0, 1.0);
      }
    }
  }
  SegmentClosestPoints out;
  out.on_first = p1 + s * d1;
  out.on_second = p2 + t * d2;
  out.squared_distance = (out.on_first - out.on_second).squaredNorm();
  return out;
}

TriangleDistance triangle_distance(const Eigen::Vector3d& a0, const Eigen::Vector3d& a1,
                                   const Eigen::Vector3d& a2, const Eigen::Vector3d& b0,
                                   const Eigen::Vector3d& b1, const Eigen::Vector3d& b2) {
  TriangleDistance out;
  Eigen::Vector3d common;
  if (triangles_intersect(a0, a1, a2, b0, b1, b2, &common)) {
    out.distance = 0;
    out.on_first = out.on_second = common;
    out.intersecting = true;
    return out;
  }
  const std::array<const Eigen::Vector3d*, 3> ta{&a0, &a1, &a2};
  const std::array<const Eigen::Vector3d*, 3> tb{&b0, &b1, &b2};
  double best = std::numeric_limits<double>::infinity();
  for (int i = 0; i < 3; ++i) {
    const auto ra = closest_point_on_triangle(*ta[i], b0, b1, b2);
    if (ra.squared_distance < best) best = ra.squared_distance, out.on_first = *ta[i], out.on_second = ra.point;
    const auto rb = closest_point_on_triangle(*tb[i], a0, a1, a2);
    if (rb.squared_distance < best) best = rb.squared_distance, out.on_first = rb.point, out.on_second = *tb[i];
  }
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      const auto cp = closest_points_segments(*ta[i], *ta[(i + 1) % 3], *tb[j], *tb[(j + 1) % 3]);
      if (cp.squared_distance < best) best = cp.squared_distance, out.on_first = cp.on_first, out.on_second = cp.on_second;
    }
  }
  out.distance = std::sqrt(best);
  return out;
}

}  // namespace orthosim::geometry
