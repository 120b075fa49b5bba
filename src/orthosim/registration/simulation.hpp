#pragma once
// The registration point-pattern simulator of §4.2 (Fig. 4-3): point digitisation with noise,
// initial registration error, ICP from the original start plus the eight perturbed starts of
// Table 4-1, Monte Carlo over noise draws, and the accuracy / consistency / TRE metrics.
//
// Coordinates: everything (surface, pattern, targets, initial landmarks) is given in §4.2's
// frame, "x lateral, y posterior, z superior", with its origin at the femoral head centre
// (registration::SimulationFrame, femur_regions.hpp, makes it from the anatomy). Table 4-1
// perturbs along its x and y and about its z, the noise is drawn along its axes, and a trial's
// errors are its error transform's: the translation is the displacement of the origin (the head
// centre) and the rotation the Euler XYZ angles in these axes.
#include <cstdint>
#include <random>
#include <string>
#include <span>
#include <vector>

#include <Eigen/Geometry>

#include "orthosim/registration/icp.hpp"
#include "orthosim/spatial/point_mesh_query.hpp"

namespace orthosim::registration {

/// Noise of §4.2. Each is the standard deviation (mm) of a zero-mean Gaussian, drawn
/// independently on x, y and z.
struct NoiseModel {
  double point_variation_mm = 3.0;  ///< "radius of point variation": pattern → digitised spot
  double human_mm = 0.5;
  double segmentation_mm = 0.3;
  double tracking_mm = 0.25;
  /// eq. 4-1: sqrt(human² + segmentation² + tracking²).
  double combined_mm() const;
  /// Throws InputError naming the first σ that is negative or not finite ("NoiseModel::human_mm: …").
  void validate() const;
  bool operator==(const NoiseModel&) const = default;
};

/// Initial registration (§4.2, step c): the identity (the gold standard) plus Gaussian errors,
/// or a paired-point registration from ≥ 3 noisy landmarks.
struct InitialRegistration {
  double translation_mm = 0.0;  ///< σ of each translation component
  double rotation_deg = 0.0;    ///< σ of each Euler XYZ angle (about the pattern centroid)
  /// Optional: model landmarks digitised with `landmark_noise_mm` and registered paired-point;
  /// when given, the Gaussian errors above are not used.
  std::vector<Eigen::Vector3d> landmarks;
  double landmark_noise_mm = 1.0;
  /// Throws InputError naming the first σ out of range, or "initial landmarks" when the
  /// landmarks are given but not registrable (check_registrable).
  void validate() const;
  bool operator==(const InitialRegistration&) const = default;
};

/// Table 4-1: δ in x and y, θ about z (through the centroid of the registration points).
struct Perturbation {
  double delta_mm = 5.0;
  double theta_deg = 5.0;
  /// Throws InputError naming δ or θ when it is not finite.
  void validate() const;
  bool operator==(const Perturbation&) const = default;
};

struct SimulationParameters {
  NoiseModel noise;
  InitialRegistration initial;
  Perturbation perturbation;
  IcpCriteria criteria;
  int monte_carlo = 100;  ///< N iterations
  std::uint64_t seed = 1;
  /// Validates every member struct, then monte_carlo ≥ 1 ("SimulationParameters::monte_carlo").
  void validate() const;
  /// Every field equal: run_simulation gives the same numbers for the same pattern, surface
  /// and targets (the study runner reuses the result of an identical experiment).
  bool operator==(const SimulationParameters&) const = default;
};

/// The nine starts of Table 4-1 (original first), as transforms applied after the initial
/// registration: x ↦ Rz(±θ)(x − centre) + centre + (±δ, ±δ, 0). Duplicates (δ = 0 or θ = 0)
/// are kept, so the count is always 9 and matches the table.
std::vector<Eigen::Isometry3d> perturbation_starts(const Perturbation& perturbation,
                                                   const Eigen::Vector3d& centre);

/// The best of the nine ICP runs from `perturbation_starts` (centred on the centroid of
/// `initial * points`) applied after `initial` — the lowest RMS wins (§4.2, step d).
struct PerturbedIcpResult {
  IcpResult best;
  int best_start = 0;        ///< 0 = original, 1..8 = Table 4-1's perturbations
  int total_iterations = 0;  ///< summed over the nine runs
  int total_correspondence_passes = 0;  ///< summed over the nine runs (IcpResult)
};
PerturbedIcpResult icp_with_perturbations(const spatial::PointMeshQuery& surface,
                                          std::span<const Eigen::Vector3d> points,
                                          const Eigen::Isometry3d& initial,
                                          const Perturbation& perturbation, const IcpCriteria& criteria,
                                          IcpWorkspace& workspace);

/// One Monte-Carlo iteration.
struct RegistrationTrial {
  Eigen::Isometry3d transformation = Eigen::Isometry3d::Identity();  ///< model_from_points
  double rms = 0;                 ///< of the chosen start (mm)
  int best_start = 0;             ///< 0 = original, 1..8 = Table 4-1's perturbations
  int icp_iterations = 0;         ///< summed over the starts
  int correspondence_passes = 0;  ///< closest-point passes, summed over the starts
  bool converged = false;         ///< the chosen start met the RMS-change criterion
  /// Displacement of the frame's origin (the femoral head centre) by the error transform.
  Eigen::Vector3d translation_error_mm = Eigen::Vector3d::Zero();
  Eigen::Vector3d rotation_error_deg = Eigen::Vector3d::Zero();  ///< Euler XYZ, R = Rx·Ry·Rz
  std::vector<double> tre_mm;     ///< one per target: how far the error transform moves it
};

/// Step b: each pattern point + N(0, point_variation²), projected to the closest surface point
/// of `surface` (the ROI), + N(0, combined²). Draws from `rng` in pattern order.
std::vector<Eigen::Vector3d> digitise(const spatial::PointMeshQuery& surface,
                                      std::span<const Eigen::Vector3d> pattern, const NoiseModel& noise,
                                      std::mt19937_64& rng);

/// Iteration `iteration` of the Monte Carlo, drawing only from make_stream_rng(seed, iteration).
RegistrationTrial simulate_trial(const spatial::PointMeshQuery& surface,
                                 std::span<const Eigen::Vector3d> pattern,
                                 std::span<const Eigen::Vector3d> targets,
                                 const SimulationParameters& parameters, std::uint64_t iteration,
                                 IcpWorkspace& workspace);

struct Consistency {
  Eigen::Vector3d axis_2sd = Eigen::Vector3d::Zero();  ///< 2·SD of the x, y, z components
  /// "All axes": 2·sqrt((SD_x² + SD_y² + SD_z²)/3), i.e. from the trace of the error
  /// covariance, which no rotation or sign change of the axes alters (a right femur's
  /// femoral frame is its simulation frame with y negated).
  double all_2sd = 0;
};

struct Distribution {
  double mean = 0, p95 = 0, max = 0;
};

struct SimulationSummary {
  double accuracy_rms_mm = 0;  ///< mean final RMS (§4.2 "accuracy")
  double rms_sd_mm = 0;
  Consistency translation_mm;  ///< Fig. 4-8
  Consistency rotation_deg;    ///< Fig. 4-9
  Distribution tre_mm;         ///< over every iteration and target
  std::vector<Distribution> tre_by_target_mm;  ///< per target (in the targets' order), over the iterations
  double mean_icp_iterations = 0;
  double mean_correspondence_passes = 0;  ///< per Monte-Carlo iteration (all starts)
  int converged = 0;
  std::vector<int> best_start_counts = std::vector<int>(9, 0);
  std::vector<RegistrationTrial> trials;
};

/// The whole Monte Carlo, parallel over iterations with TBB; the result does not depend on the
/// number of threads. Throws InputError naming `pattern_source` when the pattern is not
/// registrable (< 3 points, collinear, coincident), or naming the parameter out of range
/// (SimulationParameters::validate).
SimulationSummary run_simulation(const spatial::PointMeshQuery& surface,
                                 std::span<const Eigen::Vector3d> pattern,
                                 std::span<const Eigen::Vector3d> targets,
                                 const SimulationParameters& parameters,
                                 const std::string& pattern_source = "pattern");

/// Summary statistics of finished trials (sample SD with n − 1).
SimulationSummary summarise(std::vector<RegistrationTrial> trials);

}  // namespace orthosim::registration
