#pragma once
// Triangle–triangle intersection and distance: the exact narrow phase of impingement detection
// (issue 4), which never misses an edge of one bone crossing a triangle of the other between its
// vertices — the case the dissertation's vertex-only test of Fig. 5-8 cannot see.
#include <Eigen/Geometry>

namespace orthosim::geometry {

/// Sign of the volume of tetrahedron (a, b, c, d): > 0 when d lies below the plane of the
/// counter-clockwise triangle (a, b, c) (opposite its normal (b−a)×(c−a)), < 0 above, 0 on it.
/// Evaluated as (a−d)·((b−d)×(c−d)).
double orient3d(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c,
                const Eigen::Vector3d& d);

/// Whether segment [p, q] meets triangle (a, b, c) (closed sets: touching counts). A segment
/// lying in the triangle's plane is tested in 2-D. On a hit, `*point` (if given) receives a
/// point of the intersection.
bool segment_intersects_triangle(const Eigen::Vector3d& p, const Eigen::Vector3d& q,
                                 const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                 const Eigen::Vector3d& c, Eigen::Vector3d* point = nullptr);

/// Whether the closed triangles (a0, a1, a2) and (b0, b1, b2) share a point. Non-coplanar
/// triangles meet iff an edge of one meets the other (the ends of their common segment lie on
/// edges); coplanar ones are tested in the plane. On a hit, `*point` receives a common point.
bool triangles_intersect(const Eigen::Vector3d& a0, const Eigen::Vector3d& a1,
                         const Eigen::Vector3d& a2, const Eigen::Vector3d& b0,
                         const Eigen::Vector3d& b1, const Eigen::Vector3d& b2,
                         Eigen::Vector3d* point = nullptr);

struct SegmentClosestPoints {
  Eigen::Vector3d on_first;
  Eigen::Vector3d on_second;
  double squared_distance = 0;
};

/// Closest points of segments [p1, q1] and [p2, q2] (Ericson 2005, §5.1.9); exact for
/// degenerate (zero-length) and parallel segments.
SegmentClosestPoints closest_points_segments(const Eigen::Vector3d& p1, const Eigen::Vector3d& q1,
                                             const Eigen::Vector3d& p2, const Eigen::Vector3d& q2);

struct TriangleDistance {
  double distance = 0;             ///< 0 when the triangles intersect
  Eigen::Vector3d on_first;        ///< closest point on triangle a (a common point if they meet)
  Eigen::Vector3d on_second;       ///< closest point on triangle b
  bool intersecting = false;
};

/// Euclidean distance between two closed triangles with its closest points: 0 when they meet,
/// otherwise the smallest of the six vertex–triangle and nine edge–edge distances (one of which
/// realises the minimum for disjoint triangles).
TriangleDistance triangle_distance(const Eigen::Vector3d& a0, const Eigen::Vector3d& a1,
                                   const Eigen::Vector3d& a2, const Eigen::Vector3d& b0,
                                   const Eigen::Vector3d& b1, const Eigen::Vector3d& b2);

}  // namespace orthosim::geometry
