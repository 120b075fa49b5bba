#pragma once
// Simulated A-mode calibration sessions on the sphere phantom (dissertation §3.2 to §3.4), the
// in-silico counterpart of the five calibrations of Tables 3-1 to 3-3.
//
// Geometry. The camera sits at the origin of camera space; the steel sphere (radius 25.35 mm)
// sits in the water bath at `centre_mm`. The probe can only be held where the camera still sees
// its marker (§3.4): the surface points it aims at have normals within `view_cone_deg` of the
// direction towards the camera. The beam meets the surface near-perpendicularly: its incidence
// angle (between the beam and the surface normal) is drawn uniformly in solid angle up to
// `max_incidence_deg`, the stand-off (transducer to surface) uniformly in
// [standoff_min_mm, standoff_max_mm], and the roll about the beam uniformly in ±roll_range_deg.
// The echo distance is the exact distance along the beam to the sphere (the ray model of
// eqs. 3-2 to 3-4). The marker pose follows from the true offset: o = E − R·t_true.
//
// Noise. `tracking_noise_mm` is the 3-D RMS error of a tracked position (the Polaris' 0.25 mm
// RMS, §3.2): isotropic Gaussian with σ = tracking_noise/√3 per axis on the marker translation
// and on each mechanical-probe point (with 0.25 mm this gives the ≈ 0.14 mm sphere-fit RMS of
// Table 3-1). `rotation_noise_deg` (per axis, default 0) perturbs the marker orientation.
//
// A-lines. Sampled at 50 MHz, 8 bits, baseline 128: the echo is a Gaussian-enveloped 10 MHz
// pulse centred at t = 2d/v (eq. 3-1) whose amplitude falls with incidence,
// A = A0·exp(−(α/incidence_falloff_deg)²); plus a transmit pulse at t = 0 (outside the window),
// a reverberation at 2t, `clutter_echoes` weaker echoes (10–30 % of the frame's echo, never
// within 1.5 µs of it), Gaussian noise of `noise_counts`, rounding and clipping to 8 bits.
// `missed_frames` further frames are taken at grazing incidence (50° to 60°), where the echo stays
// below the detection threshold: a calibration must reject them.
//
// Randomness: make_stream_rng(seed, ·) with one stream per frame and per point, so that a frame
// does not change when the number of other frames does.
#include <cstdint>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "orthosim/calibration/session.hpp"

namespace orthosim::phantom {

struct UsSessionSimulation {
  Eigen::Vector3d true_offset_mm = Eigen::Vector3d(-27.34, -0.03, -201.36);  // Table 3-3 mean
  Eigen::Vector3d cmm_offset_mm = Eigen::Vector3d(-27.0, 0.0, -202.0);       // §3.3
  std::size_t frames = 30;            ///< frames with an echo (§3.2: 30 US points)
  std::size_t missed_frames = 2;      ///< extra frames without a detectable echo
  std::size_t mechanical_points = 30;
  double tracking_noise_mm = 0.25;
  double rotation_noise_deg = 0.0;
  double radius_mm = 25.35;
  Eigen::Vector3d centre_mm = Eigen::Vector3d(40.0, -25.0, -1150.0);
  double speed_of_sound_m_per_s = 1450.0;
  double view_cone_deg = 40.0;
  double mechanical_cone_deg = 70.0;
  double max_incidence_deg = 30.0;
  double standoff_min_mm = 15.0;
  double standoff_max_mm = 35.0;
  double roll_range_deg = 90.0;
  // A-line synthesis.
  bool a_lines = true;  ///< false: frames carry the exact distance_mm instead of an A-line
  std::size_t samples_per_line = 3000;
  calibration::ALineFormat format;        // 50 MHz, 8 bit, baseline 128
  calibration::EchoWindow window{900, 1600};
  calibration::EchoDetectionOptions detection;  // 10 MHz carrier, threshold 20
  double echo_amplitude = 100.0;       ///< counts, at normal incidence
  double incidence_falloff_deg = 30.0;
  double pulse_sigma_us = 0.08;        ///< Gaussian envelope SD of the echo pulse
  double noise_counts = 2.0;
  std::size_t clutter_echoes = 3;
  std::uint64_t seed = 1;
};

/// The session (truth under `truth`). Throws InputError("us-session", ...) for inconsistent
/// parameters (e.g. a window that cannot hold the echoes of the stand-off range).
calibration::UsSession simulate_us_session(const UsSessionSimulation& sim);

/// The parameters as JSON (the "parameters" of the output head).
nlohmann::json us_session_parameters_json(const UsSessionSimulation& sim);

/// Pivoting poses of a mechanical probe whose tip (marker frame) rests at `pivot_camera_mm`:
/// `poses` orientations tilted up to `max_tilt_deg` from the camera direction with random roll,
/// translation noise of `tracking_noise_mm` 3-D RMS. For `orthosim calibrate pivot`.
std::vector<Eigen::Isometry3d> simulate_pivot_poses(const Eigen::Vector3d& tip_marker_mm,
                                                    const Eigen::Vector3d& pivot_camera_mm,
                                                    std::size_t poses, double max_tilt_deg,
                                                    double tracking_noise_mm, std::uint64_t seed);

}  // namespace orthosim::phantom
