#pragma once
// The verification phantom of §5.2 (Fig. 5-9) and the in-silico precision/accuracy experiment
// of Tables 5-2 and 5-3.
//
// Phantom: a cylindrical shaft rotating about a fixed centre (the origin of the phantom frame,
// z superior) and a base with an extruded conical spike whose tip is at (29.38, 0.02, 101.35) mm
// from that centre (16.16° from z, as measured by CMM in the dissertation). The spike points
// towards the side the shaft comes from, so that the shaft's side touches the tip first.
//
// Ground truth without the collision engine: with the shaft axis at angle φ from the tip
// direction in the plane of z and the tip, the tip lies |T|·sin φ from the axis, so the shaft
// surface is at signed clearance |T|·sin φ − r from the tip (r = shaft radius), and a spin of
// the shaft about its own axis changes nothing (the shaft is a cylinder).
#include <cstdint>
#include <vector>

#include <Eigen/Geometry>

#include "orthosim/mesh/triangle_mesh.hpp"

namespace orthosim::phantom {

struct VerificationPhantomOptions {
  Eigen::Vector3d tip{29.38, 0.02, 101.35};  ///< spike tip in the phantom frame (mm)
  double shaft_radius_mm = 6.0;
  double shaft_length_mm = 150.0;            ///< from 10 mm below the centre
  double spike_length_mm = 15.0;
  double spike_half_angle_deg = 20.0;
  int segments = 96;                         ///< around the shaft and the spike
};

struct VerificationPhantom {
  VerificationPhantomOptions options;
  mesh::TriangleMesh shaft;  ///< shaft frame: origin at the rotation centre, axis +z
  mesh::TriangleMesh base;   ///< phantom frame: origin at the rotation centre, z superior
  Eigen::Vector3d tip;       ///< phantom frame
  Eigen::Vector3d approach;  ///< unit, ⟂ tip direction, towards z: the spike's apex direction

  /// Angle between z and the tip direction (16.16° by default).
  double tip_angle_deg() const;
  /// phantom_from_shaft for a shaft whose surface is at signed `clearance_mm` from the tip
  /// (negative: pressed into it), spun by `spin_rad` about its own axis.
  Eigen::Isometry3d shaft_pose(double clearance_mm, double spin_rad = 0.0) const;
};

/// Builds both meshes (closed, outward). InputError for non-positive sizes.
VerificationPhantom make_verification_phantom(const VerificationPhantomOptions& options = {});

// ---------------- in-silico verification (Tables 5-2, 5-3) ----------------

struct ImpingementVerificationOptions {
  std::uint64_t seed = 1;
  double tracking_rms_mm = 0.25;    ///< Polaris Spectra, §5.2
  double marker_lever_mm = 100.0;   ///< rotation noise = translation noise / lever (per axis)
  double press_mm = 0.25;           ///< precision test: the shaft rests pressed this far onto the tip
  int precision_tests = 5;
  int precision_poses = 100;
  int accuracy_tests = 3;
  int accuracy_poses = 30;          ///< per category (far, close, contact)
  double threshold_mm = 0.1;
  bool seed_mode = false;           ///< the dissertation's narrow phase instead of exact
};

struct PrecisionRow {
  Eigen::Vector3d mean_location = Eigen::Vector3d::Zero();  ///< phantom frame
  double distance_error_mm = 0;
  double angle_deg = 0;
  double angular_error_deg = 0;
  int detected = 0;                 ///< poses (of precision_poses) with a detected impingement
};

struct AccuracyRow {
  // [category] with 0 far (> 5 mm), 1 close (< 5 mm, no contact), 2 contact.
  int tp[3] = {0, 0, 0}, tn[3] = {0, 0, 0}, fp[3] = {0, 0, 0}, fn[3] = {0, 0, 0};
};

struct ImpingementVerification {
  Eigen::Vector3d true_tip;
  double true_angle_deg = 0;
  std::vector<PrecisionRow> precision;        ///< one per test (Table 5-2)
  PrecisionRow precision_mean, precision_sd;  ///< across tests
  std::vector<AccuracyRow> accuracy;          ///< one per test (Table 5-3)
  double accuracy_percent[3] = {0, 0, 0};     ///< per category, over all tests
};

/// Runs both experiments on the phantom with simulated tracking noise; deterministic for a seed
/// (each tracked pose draws from its own stream).
ImpingementVerification run_impingement_verification(const VerificationPhantom& phantom,
                                                     const ImpingementVerificationOptions& options);

}  // namespace orthosim::phantom
