#pragma once
// The alpha angle of the femoral head–neck junction (Nötzli et al. 2002, J Bone Joint Surg Br
// 84:556; dissertation §2.2, Fig. 2-8), measured on a femur surface mesh in 3-D, radially about
// the neck axis as on radial CT/MR reformats (Sutter et al. 2012, Radiology 264:514;
// Gollwitzer et al., Bone Joint J 2018, continuously around the clock).
// Method and measured numbers: docs/anatomy.md.
//
//  1.–2. the femoral head's robust best-fit sphere on its articular cap, its sphericity, and the
//     neck axis hc → nc (anatomy/head_neck.hpp);
//  3. for each clock position, the half plane containing the axis and the clock hand: rays from
//     hc at angle θ from the axis; the contour point is the ray's first crossing of the mesh
//     (none within 3 radii: the ray runs inside bone, far outside the circle). Point A is where
//     the contour leaves the head's circle: the first θ, walking from the edge of the fitted
//     cap (`theta_start_deg`, 100°) towards the neck, at which the contour lies farther than
//     radius + threshold from hc and either stays so to the end of the scan (the contour has
//     left the head for the neck) or, staying so for at least `min_exceedance_arc_deg`, rises at
//     least `min_lesion_height_mm` above the radius before it comes back (a cam lesion with a
//     waist behind it). alpha = θ(A), bisected to 0.01°.
//     The threshold is derived from this head's own asphericity: the larger of
//     `min_tolerance_mm` (0.5 mm, above any fine mesh's faceting error, below a cam's
//     prominence of 2–5 mm) and the head's `surface_tolerance_mm` (99th percentile of the
//     articular cap's |deviation| from the sphere). A real head deviates from its sphere by
//     about ±1 mm, so a fixed 0.5 mm would end the walk on the head itself; excursions that come
//     back, shorter than the minimum arc (a ridge, a facet) or lower than a lesion (a normal head
//     deviates from its sphere by up to 2.4 mm, a cam by 4–5 mm: Harris et al. 2013), are the
//     head's relief, not the junction. `tolerance_mm` overrides the derived threshold.
// Clock convention (both sides): 12 o'clock superior, 3 o'clock anterior, 6 inferior, 9
// posterior, seen on the neck; hours measured from 12 towards 3.
#include <array>
#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "orthosim/anatomy/head_neck.hpp"
#include "orthosim/mesh/triangle_mesh.hpp"

namespace orthosim::anatomy {

/// The clock frame on an axis: hand direction at `clock_deg` (0 = 12 o'clock = `superior`
/// projected, 90 = 3 o'clock = `anterior` projected).
struct ClockFrame {
  Eigen::Vector3d axis;
  Eigen::Vector3d up;     ///< 12 o'clock
  Eigen::Vector3d front;  ///< 3 o'clock
  static ClockFrame make(const Eigen::Vector3d& axis, const Eigen::Vector3d& superior,
                         const Eigen::Vector3d& anterior);
  Eigen::Vector3d hand(double clock_deg) const;
  /// Clock angle (degrees in [0, 360)) of a direction.
  double clock_of(const Eigen::Vector3d& v) const;
};

struct AlphaAngleOptions {
  /// Override of the exit threshold: the contour "leaves the sphere" beyond radius + this (mm).
  /// Unset: max(min_tolerance_mm, the head's surface_tolerance_mm).
  std::optional<double> tolerance_mm;
  /// Floor of the derived threshold (mm).
  double min_tolerance_mm = 0.5;
  /// An exceedance counts as point A when it reaches the end of the scan (it is the neck), or
  /// when it lasts this arc of θ and rises this high above the radius before it comes back (a
  /// lesion with a waist behind it); any other excursion that comes back is the head's relief.
  double min_exceedance_arc_deg = 5.0;
  double min_lesion_height_mm = 2.0;
  /// Scan of θ (degrees from the neck axis) and its step before bisection: from the edge of the
  /// fitted articular cap (HeadNeckOptions::cap_angle_deg) to the neck.
  double theta_start_deg = 100.0;
  double theta_stop_deg = 20.0;
  double theta_step_deg = 0.25;
  /// Clock step of the sweep that finds the maximum (degrees of clock angle).
  double sweep_step_deg = 5.0;
  /// Threshold sensitivity: A is also found at threshold ± this (mm); a warning names the clocks
  /// where it moves by more than `sensitive_deg`.
  double sensitivity_mm = 0.25;
  double sensitive_deg = 5.0;
  std::string source = "femur";
  /// The head fit and sphericity (its `source` is replaced by `source`).
  HeadNeckOptions head;
  /// Measure in a given head sphere and neck axis instead of fitting them: a before/after
  /// comparison (resection planning) uses the pre-operative frame for both, otherwise removing
  /// bone on one side of the neck tilts the fitted axis and moves every clock plane. The
  /// sphericity (and so the derived threshold) is then measured about the given sphere.
  struct Frame {
    Eigen::Vector3d head_centre;
    double head_radius;
    Eigen::Vector3d neck_axis;  ///< unit, head centre → neck
  };
  std::optional<Frame> frame;
};

/// How one radial contour leaves the head's circle.
struct ProfileExit {
  /// θ(A) in degrees; NaN when the contour never leaves the circle within the scan.
  double alpha_deg = std::numeric_limits<double>::quiet_NaN();
  /// The contour is beyond the threshold already at theta_start (alpha = theta_start).
  bool outside_at_start = false;
  /// Excursions beyond the threshold before A that came back inside: shorter than the minimum
  /// arc, or lower than the minimum lesion height (the head's own relief). Ignored.
  int ignored_exceedances = 0;
  double ignored_max_mm = 0.0;  ///< the highest of them, above the radius
  /// After A the contour comes back within the threshold before the end of the scan: the
  /// exceedance at A is a lesion separate from the neck (at least the minimum lesion height).
  bool returns_inside = false;
  /// Half the shift of A when the threshold moves by ±sensitivity_mm (degrees, at the scan's
  /// step): large where the contour leaves the circle gradually and A is ill-defined.
  double threshold_sensitivity_deg = 0.0;
};

struct ClockAlpha {
  double clock_h = 0.0;
  /// NaN when the contour never exceeds the radius within the scan.
  double alpha_deg = 0.0;
  ProfileExit exit;  ///< the details (exit.alpha_deg == alpha_deg)
};

struct AlphaAngleResult {
  Eigen::Vector3d head_centre = Eigen::Vector3d::Zero();
  double head_radius = 0.0;
  double head_fit_rms = 0.0;       ///< = head.rms_mm
  std::size_t head_fit_points = 0; ///< = head.inliers
  HeadSphere head;                 ///< the sphere and its sphericity
  Eigen::Vector3d neck_centre = Eigen::Vector3d::Zero();
  Eigen::Vector3d neck_axis = Eigen::Vector3d::UnitX();  ///< unit, hc → nc
  double threshold_mm = 0.0;       ///< the exit threshold used (beyond the radius)
  std::string threshold_source;    ///< how it was chosen, one line
  std::vector<ClockAlpha> clocks;  ///< 12:00, 1:00, …, 11:00 (or the one requested)
  /// Every clock of the sweep for the maximum, every `sweep_step_deg` from 12:00 (empty when
  /// one clock was requested).
  std::vector<ClockAlpha> sweep;
  double max_alpha_deg = 0.0;      ///< over the fine sweep (and the listed clocks)
  double max_clock_h = 0.0;
  ProfileExit max_exit;            ///< the details at the maximum
  /// Ambiguous contours (exceedance that comes and goes, outside from the start, no neck found
  /// at a clock) and the head's own warnings (far from spherical, coarse mesh).
  std::vector<std::string> warnings;
};

/// Head centre guess (FHC), anatomical superior and anterior directions (unit, mm frame of the
/// mesh). `only_clock_h`: measure that clock only (the maximum is then that clock's value).
/// InputError(options.source, …) when the head or the neck cannot be found.
AlphaAngleResult measure_alpha_angle(const mesh::TriangleMesh& femur,
                                     const Eigen::Vector3d& head_centre_guess,
                                     const Eigen::Vector3d& superior,
                                     const Eigen::Vector3d& anterior,
                                     const AlphaAngleOptions& options = {},
                                     std::optional<double> only_clock_h = std::nullopt);

/// How a radial profile leaves the circle of `radius`: `first_crossing(θ)` gives the contour
/// distance from the head centre along the ray at θ (radians from the neck axis) in one clock
/// plane (nullopt: no contour within reach, i.e. far outside). Shared by the mesh measurement
/// and the phantom's calibration on its implicit shape.
ProfileExit profile_exit(const std::function<std::optional<double>(double)>& first_crossing, double radius,
                         double threshold_mm, const AlphaAngleOptions& options);

/// θ(A) of profile_exit with threshold options.tolerance_mm (else options.min_tolerance_mm):
/// for a shape whose head is an exact sphere (the phantom). NaN when never exceeded.
double alpha_from_profile(const std::function<std::optional<double>(double)>& first_crossing,
                          double radius, const AlphaAngleOptions& options);

}  // namespace orthosim::anatomy
