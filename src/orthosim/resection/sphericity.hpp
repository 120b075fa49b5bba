#pragma once
// The sphericity goal of a resection (`--target alpha:50`): an osteochondroplasty restores the
// head–neck offset over the cam's clock range, not only the part that touches the rim at one
// pose (issue 22). In the pre-operative head's best-fit sphere (centre c, radius R, neck axis n:
// the frame the alpha angle is measured in, §2.2, Nötzli et al. 2002) the surface allowed to
// remain is, with x the distance along the neck axis and ρ the distance from it,
//
//     r ≤ R + a                                  where x ≤ x_t  (the head's sphere)
//     ρ ≤ ρ_t + h · ((x − x_t) / L)²             where x > x_t  (the neck, flaring out)
//
// with (x_t, ρ_t) = (R + a)(cos θt, sin θt) the sphere's point at the cut angle θt just below the
// target: the head continues as its sphere down to θt and then as a neck of radius ρ_t, whose
// allowed radius rises smoothly (h over L) so that the cut runs out into the neck instead of
// ending in a step. A ray at θ < θt meets that neck at ρ_t / sin θ, so the contour leaves the
// sphere's threshold within a degree below θt: alpha after ≈ θt. Only clock positions where the
// alpha angle exceeds the target are cut; beyond them the allowed surface rises smoothly
// (quadratically, `taper_rise_mm` over `taper_deg` of clock angle). The articular cap (θ above
// the alpha scan's start, the fitted cap's edge) is never cut: its relief is the head's.
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "orthosim/anatomy/alpha_angle.hpp"
#include "orthosim/anatomy/frames.hpp"
#include "orthosim/collision/collision.hpp"
#include "orthosim/mesh/triangle_mesh.hpp"
#include "orthosim/resection/swept_volume.hpp"

namespace orthosim::resection {

/// The alpha angle at evenly spaced clock positions, measured in one head sphere and neck axis.
struct AlphaProfile {
  anatomy::AlphaAngleOptions::Frame frame;  ///< head sphere and neck axis used
  anatomy::ClockFrame clock;                ///< 12 o'clock superior, 3 anterior (both sides)
  double threshold_mm = 0;                  ///< the exit threshold the measurement used
  std::vector<double> clock_deg;            ///< 0 = 12:00, 90 = 3:00
  std::vector<double> alpha_deg;            ///< NaN where the contour never leaves the circle
  double max_alpha_deg() const;
};

/// Alpha at `positions` clock positions (48: every 15 minutes; a divisor of 360 / 30°·k so that
/// the hours are among them). With `frame` the sphere and axis are given and with `threshold_mm`
/// the exit threshold (the pre-operative ones, for an after-measurement); otherwise fitted.
/// InputError(source) when the head or the neck cannot be found.
AlphaProfile measure_alpha_profile(const mesh::TriangleMesh& femur, const anatomy::HipFrames& frames,
                                   const std::optional<anatomy::AlphaAngleOptions::Frame>& frame,
                                   const std::string& source, std::optional<double> threshold_mm = std::nullopt,
                                   int positions = 48);

struct SphericityGoal {
  double target_deg = 50;        ///< alpha to restore
  double cut_start_deg = 49;     ///< θt: the target less a degree for the carve's corner error
  double allowance_mm = 0.25;    ///< a above the sphere (half the alpha exit threshold)
  double cap_edge_deg = 100;     ///< no cut above (the articular cap)
  double taper_deg = 20;         ///< clock angle over which the cut fades out beyond the range
  double taper_rise_mm = 3;      ///< allowed radius added at the end of the taper
  double flare_rise_mm = 3;      ///< h: the neck's allowed radius rises by this …
  double flare_length_mm = 10;   ///< … L beyond x_t along the neck axis
  double reach_radius = 1.8;     ///< no cut beyond this many radii from the head centre
  anatomy::AlphaAngleOptions::Frame frame;
  anatomy::ClockFrame clock;
  /// Clock intervals (degrees, [from, to] clockwise, `to` may exceed 360) where alpha exceeds the
  /// target, widened by half the profile's spacing. Empty: nothing to cut.
  std::vector<std::pair<double, double>> clock_ranges_deg;
  /// A surgeon's clock limit (degrees, as clock_ranges_deg): no cut outside it. Unset: none.
  std::optional<std::pair<double, double>> clock_limit_deg;
};

/// The goal for `target_deg` from the femur's alpha profile (before resection).
SphericityGoal make_sphericity_goal(const AlphaProfile& before, double target_deg,
                                    const std::optional<std::pair<double, double>>& clock_limit_deg);

/// Signed distance (approximate, 1-Lipschitz; negative inside) of the solid to remove, femur
/// coordinates; +infinity-like positive values far from it.
double sphericity_solid(const SphericityGoal& goal, const Eigen::Vector3d& p);

/// Angular distance (degrees, ≥ 0) from a clock angle to a set of clock intervals; 0 inside.
double clock_distance_deg(double clock_deg, const std::vector<std::pair<double, double>>& ranges);

/// The goal's level set S = max(F, solid) on the plan's lattice, over the blocks near both the
/// femur surface and the solid (F from `femur`).
SweptField sample_sphericity(const collision::Body& femur, const SphericityGoal& goal, double voxel_mm,
                             double band_mm);

}  // namespace orthosim::resection
