#pragma once
// A-mode probe calibration on a sphere phantom by Levenberg–Marquardt (dissertation §3.2,
// eqs. 3-5 to 3-7, appendix B).
//
// Each usable frame gives a marker pose M_i (camera_from_marker) and an echo distance d_i; with
// the transducer offset t the surface point is P_i = M_i·(t + d_i·ẑ) (eqs. 3-2 to 3-4), its
// distance to the phantom centre C is D_i = |P_i − C| (eq. 3-5) and its error E_i = R − D_i
// (eq. 3-6). Appendix B minimises the total error E = (Σ E_i²)^½ over t:
//   J_ij = ∂D_i/∂t_j,   (JᵀJ + λI)·δ = Jᵀ·E,   t ← t + δ, λ ← λ/10 when the new total error
//   is smaller, else λ ← 10·λ (t kept); repeated until the step or the error change falls
//   below tolerance, or the iteration limit.
// (With E_i = R − D_i as in eq. 3-6 and J the derivative of D_i, the appendix's "+Jᵀε" is the
// descent direction; writing ε = D − R would flip its sign.)
//
// Beyond the dissertation (options): the sphere centre C and a speed-of-sound scale s
// (d_i → s·d_i, i.e. v → s·v in eq. 3-1) can join t as unknowns. After convergence the standard
// errors come from σ̂²·(JᵀJ)⁻¹ with σ̂² = Σ E_i² / (N − p), and the condition number of the
// column-normalised Jacobian says whether the poses constrain the unknowns at all: a beam that
// meets the sphere exactly along its normal sees only the axial offset (its Jacobian row is −ẑ
// in marker space for every pose), so lateral offsets are learnt only from the spread of
// incidence angles; parallel beams cannot separate t from C; and so on. A warning is raised
// when the condition number exceeds `condition_warning`.
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace orthosim::calibration {

/// One usable frame: the tracked marker pose and the echo distance (eq. 3-1).
struct UsObservation {
  Eigen::Isometry3d camera_from_marker = Eigen::Isometry3d::Identity();
  double distance_mm = 0.0;
};

struct UsCalibrationOptions {
  /// Start of the iteration: the CMM-measured offset (§3.3: (−27, 0, −202) mm).
  Eigen::Vector3d initial_offset_mm = Eigen::Vector3d(-27.0, 0.0, -202.0);
  /// The "gold standard" phantom centre (from the mechanical probe's sphere fit) and radius.
  Eigen::Vector3d sphere_centre_mm = Eigen::Vector3d::Zero();
  double sphere_radius_mm = 25.35;
  bool estimate_centre = false;       ///< C joins the unknowns (starts at sphere_centre_mm)
  bool estimate_speed_scale = false;  ///< s joins the unknowns (starts at 1)
  int max_iterations = 200;
  double initial_lambda = 1e-3;
  double step_tolerance = 1e-10;   ///< stop when |δ| falls below (mm, or unitless for s)
  double error_tolerance = 1e-14;  ///< stop when an accepted step lowers E by less than tol·E
  double condition_warning = 1e3;  ///< warn above this condition number
  std::size_t min_observations = 8;
  std::string source = "calibration";  ///< names the input in errors
  bool record_trace = false;           ///< keep every LM step (for tests and diagnostics)
};

/// One iteration of appendix B (step 12 to 16).
struct LmStep {
  double lambda = 0.0;        ///< λ used to compute δ
  Eigen::VectorXd delta;      ///< δ
  double error_before = 0.0;  ///< E_0
  double error_trial = 0.0;   ///< E_N
  bool accepted = false;
};

struct UsCalibrationResult {
  Eigen::Vector3d offset_mm = Eigen::Vector3d::Zero();
  Eigen::Vector3d centre_mm = Eigen::Vector3d::Zero();
  double speed_scale = 1.0;
  double rms_before_mm = 0.0;  ///< eq. 3-7 at the initial parameters
  double rms_after_mm = 0.0;   ///< eq. 3-7 at the calibrated parameters
  double total_error_before = 0.0;  ///< appendix B's E_0 at the start
  double total_error_after = 0.0;
  int iterations = 0;      ///< LM iterations (accepted and rejected)
  int accepted_steps = 0;
  bool converged = false;
  std::string stop_reason;
  /// Standard errors (NaN when the Jacobian is singular in that direction).
  Eigen::Vector3d offset_std_mm = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  std::optional<Eigen::Vector3d> centre_std_mm;
  std::optional<double> speed_scale_std;
  double condition_number = 0.0;  ///< of the column-normalised Jacobian at the solution
  Eigen::VectorXd weakest_direction;  ///< right singular vector of the smallest singular value
  std::vector<std::string> parameter_names;
  Eigen::MatrixXd covariance;
  std::vector<std::string> warnings;
  std::vector<double> errors_before_mm;  ///< E_i = R − D_i at the start
  std::vector<double> errors_after_mm;   ///< E_i at the solution
  std::vector<LmStep> trace;
};

/// Calibrates the transducer offset (see the file comment). Throws InputError(options.source,
/// ...) with fewer than max(min_observations, unknowns + 1) observations, non-finite input, or a
/// non-positive radius.
UsCalibrationResult calibrate_us_probe(const std::vector<UsObservation>& observations,
                                       const UsCalibrationOptions& options);

/// The errors E_i = R − D_i (eq. 3-6) of `observations` for a given offset, centre and scale.
std::vector<double> us_errors(const std::vector<UsObservation>& observations,
                              const Eigen::Vector3d& offset_mm, const Eigen::Vector3d& centre_mm,
                              double radius_mm, double speed_scale = 1.0);

/// eq. 3-7 over the errors above.
double us_rms(const std::vector<UsObservation>& observations, const Eigen::Vector3d& offset_mm,
              const Eigen::Vector3d& centre_mm, double radius_mm, double speed_scale = 1.0);

}  // namespace orthosim::calibration
