#pragma once
// Least-squares sphere fitting (dissertation §3.2: the sphere phantom's untouchable centre is
// found from mechanical-probe surface points; §5.2: the hip centre from the femoral head).
//
// Method: an algebraic (linear) fit gives a starting sphere, a geometric Levenberg–Marquardt
// refinement then minimises the true orthogonal distances  Σ (|p_i − c| − r)²  (eqs. 3-5, 3-6).
// The fixed-radius variant minimises the same cost over c only, with r the known radius (the
// phantom's 25.35 mm), which is far better conditioned on the small caps a probe can reach.
//
// Errors: fewer than 4 points, non-finite coordinates, and degenerate configurations (all
// points coplanar for a free radius, collinear or coincident for a fixed radius, coplanar with a
// fixed radius when no `initial_centre` resolves the mirror ambiguity) throw
// orthosim::InputError(options.source, "...").
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace orthosim::geometry {

struct SphereFitOptions {
  /// Name used in error messages (the file or the data set the points came from).
  std::string source = "sphere fit";
  /// Geometric refinement: iteration limit and relative tolerance on the step and the cost.
  int max_iterations = 100;
  double tolerance = 1e-12;
  /// Starting centre for the geometric refinement instead of the algebraic fit's (fixed radius:
  /// also decides which of the two mirror solutions of a coplanar set is wanted).
  std::optional<Eigen::Vector3d> initial_centre;
};

struct SphereFit {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double radius = 0.0;  ///< fitted radius, or the given one for the fixed-radius fit
  double rms = 0.0;     ///< eq. 3-7 with r = `radius`
  int iterations = 0;   ///< geometric refinement iterations (accepted and rejected steps)
  bool converged = false;
};

/// Algebraic fit: solves |p|² = 2 c·p + (r² − |c|²) in the least-squares sense (on centred
/// coordinates, for conditioning). Exact for exact points; biased for noisy partial caps, which
/// is why `fit_sphere` refines it. Same input checks as `fit_sphere`.
SphereFit fit_sphere_algebraic(const std::vector<Eigen::Vector3d>& points,
                               const SphereFitOptions& options = {});

/// Free-radius fit: algebraic start + geometric LM refinement of (c, r).
SphereFit fit_sphere(const std::vector<Eigen::Vector3d>& points,
                     const SphereFitOptions& options = {});

/// Known-radius fit: geometric LM over c with r fixed (eq. 3-6 with the measured radius).
SphereFit fit_sphere_fixed_radius(const std::vector<Eigen::Vector3d>& points, double radius,
                                  const SphereFitOptions& options = {});

/// eq. 3-7: sqrt( Σ (D_i − r)² / N ) with D_i = |p_i − centre|.
double sphere_rms(const std::vector<Eigen::Vector3d>& points, const Eigen::Vector3d& centre,
                  double radius);

}  // namespace orthosim::geometry
