#pragma once
// The A-mode probe model (dissertation §3.2, Figs. 3-5 to 3-7, eqs. 3-2 to 3-4).
//
// The transducer sits at offset t in the tracked marker's frame (T_Transducer-To-Marker, a pure
// translation measured by a CMM) and its beam runs along the probe's long axis, the marker's
// z axis. An echo at distance d puts the surface point at t + d·ẑ in marker space (eq. 3-2,
// "[Tx Ty Tz + d_US]"), and the camera's marker pose maps it to camera space (eq. 3-3 with
// T_Camera-To-Image = identity, §3.2):
//     p_camera = camera_from_marker · (t + d·ẑ).
// The dissertation writes row vectors, P × T_Surface-To-Marker × T_Marker-To-Camera; in our
// column-vector convention that product reads camera_from_marker · marker_from_surface.
#include <Eigen/Geometry>

namespace orthosim::calibration {

/// The beam direction in marker space (Fig. 3-5: the probe's long axis is z).
inline Eigen::Vector3d beam_axis_marker() { return Eigen::Vector3d::UnitZ(); }

/// eqs. 3-2 to 3-4: the surface point in camera space.
inline Eigen::Vector3d us_surface_point(const Eigen::Isometry3d& camera_from_marker,
                                        const Eigen::Vector3d& transducer_offset_mm,
                                        double distance_mm) {
  return camera_from_marker * (transducer_offset_mm + distance_mm * beam_axis_marker());
}

/// eq. 3-5 and 3-6 combined: the signed error E = r − D of a surface point.
inline double sphere_error(const Eigen::Vector3d& point, const Eigen::Vector3d& centre,
                           double radius) {
  return radius - (point - centre).norm();
}

}  // namespace orthosim::calibration
