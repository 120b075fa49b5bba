#include "orthosim/calibration/us_calibration.hpp"

#include <cmath>
#include <numbers>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "orthosim/calibration/probe_model.hpp"
#include "orthosim/calibration/session.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/phantom/us_session.hpp"

namespace orthosim::calibration {
namespace {

const Eigen::Vector3d kTrue(-27.34, -0.03, -201.36);  // Table 3-3 mean
const Eigen::Vector3d kCmm(-27.0, 0.0, -202.0);       // §3.3

TEST(ProbeModel, SurfacePointIsEquation3_3) {
  // Marker rotated 90° about x and moved: t + d·ẑ = (−27, 0, −202 + 30) in marker space.
  Eigen::Isometry3d m = Eigen::Isometry3d::Identity();
  m.linear() = Eigen::AngleAxisd(std::numbers::pi / 2, Eigen::Vector3d::UnitX()).toRotationMatrix();
  m.translation() = Eigen::Vector3d(10, 20, 30);
  const Eigen::Vector3d p = us_surface_point(m, kCmm, 30.0);
  // Rx(90°)·(x, y, z) = (x, −z, y).
  EXPECT_LT((p - Eigen::Vector3d(10 - 27, 20 + 172, 30 + 0)).norm(), 1e-12);
  EXPECT_NEAR(sphere_error(Eigen::Vector3d(3, 4, 0), Eigen::Vector3d::Zero(), 6.0), 1.0, 1e-15);
}

// Four frames with identity rotation whose surface points, at t = 0 and d = 1, are
// (±11, 0, 0), (0, 11, 0), (0, 0, 11) on a sphere of radius 10 about the origin.
std::vector<UsObservation> hand_frames() {
  std::vector<UsObservation> obs;
  for (const Eigen::Vector3d& p : {Eigen::Vector3d(11, 0, 0), Eigen::Vector3d(0, 11, 0),
                                  Eigen::Vector3d(0, 0, 11), Eigen::Vector3d(-11, 0, 0)}) {
    UsObservation o;
    o.camera_from_marker.translation() = p - Eigen::Vector3d(0, 0, 1);
    o.distance_mm = 1.0;
    obs.push_back(o);
  }
  return obs;
}

TEST(UsCalibration, FirstIterationMatchesAHandComputation) {
  // By hand: every D_i = 11, E_i = R − D_i = −1, so E_0 = (4·1)^½ = 2. With R = I the rows of
  // J = ∂D/∂t are the unit vectors u_i: (1,0,0), (0,1,0), (0,0,1), (−1,0,0). JᵀJ = diag(2,1,1),
  // Jᵀε = (−1+1, −1, −1) = (0, −1, −1); with λ = 1: δ = (0, −1/2, −1/2).
  // New points (±11, −.5, −.5), (0, 10.5, −.5), (0, −.5, 10.5): D = √121.5, √110.5 (twice each),
  // E_N = (2(√121.5 − 10)² + 2(√110.5 − 10)²)^½ < E_0: accepted, λ → 0.1.
  UsCalibrationOptions options;
  options.initial_offset_mm = Eigen::Vector3d::Zero();
  options.sphere_centre_mm = Eigen::Vector3d::Zero();
  options.sphere_radius_mm = 10.0;
  options.initial_lambda = 1.0;
  options.min_observations = 4;
  options.record_trace = true;
  const UsCalibrationResult r = calibrate_us_probe(hand_frames(), options);
  ASSERT_GE(r.trace.size(), 2u);
  const LmStep& first = r.trace[0];
  EXPECT_DOUBLE_EQ(first.lambda, 1.0);
  EXPECT_NEAR(first.error_before, 2.0, 1e-14);
  EXPECT_NEAR(first.delta(0), 0.0, 1e-14);
  EXPECT_NEAR(first.delta(1), -0.5, 1e-14);
  EXPECT_NEAR(first.delta(2), -0.5, 1e-14);
  const double en = std::sqrt(2 * std::pow(std::sqrt(121.5) - 10, 2) + 2 * std::pow(std::sqrt(110.5) - 10, 2));
  EXPECT_NEAR(first.error_trial, en, 1e-12);
  EXPECT_TRUE(first.accepted);
  EXPECT_DOUBLE_EQ(r.trace[1].lambda, 0.1);
  EXPECT_NEAR(r.trace[1].error_before, en, 1e-12);
  EXPECT_NEAR(r.total_error_before, 2.0, 1e-14);
  EXPECT_NEAR(r.rms_before_mm, 1.0, 1e-14);  // eq. 3-7: √(4·1/4)
  // No offset puts all four points on the sphere (a common translation cannot): the LM stops at
  // a least-squares minimum, where the gradient Jᵀε vanishes. By symmetry tx = 0 and ty = tz.
  EXPECT_TRUE(r.converged);
  EXPECT_LT(r.rms_after_mm, r.rms_before_mm);
  EXPECT_NEAR(r.offset_mm.x(), 0.0, 1e-9);
  EXPECT_NEAR(r.offset_mm.y(), r.offset_mm.z(), 1e-9);
  double gy = 0.0;
  const auto obs = hand_frames();
  for (std::size_t i = 0; i < obs.size(); ++i) {
    const Eigen::Vector3d p = us_surface_point(obs[i].camera_from_marker, r.offset_mm, 1.0);
    gy += p.normalized().y() * r.errors_after_mm[i];
  }
  EXPECT_NEAR(gy, 0.0, 1e-6);
}

TEST(UsCalibration, LambdaFollowsAppendixB) {
  // A far start with little damping: some Gauss–Newton steps overshoot and are rejected.
  phantom::UsSessionSimulation sim;
  sim.a_lines = false;
  sim.tracking_noise_mm = 0.0;
  const UsSession session = phantom::simulate_us_session(sim);
  UsCalibrationOptions options;
  options.initial_offset_mm = Eigen::Vector3d(-17.0, 8.0, -195.0);
  options.sphere_centre_mm = sim.centre_mm;
  options.initial_lambda = 1e-6;
  options.record_trace = true;
  std::vector<UsObservation> obs;
  for (const auto& f : session.frames) obs.push_back({f.camera_from_marker, *f.distance_mm});
  const UsCalibrationResult r = calibrate_us_probe(obs, options);
  std::size_t rejected = 0;
  for (std::size_t i = 0; i + 1 < r.trace.size(); ++i) {
    const LmStep& s = r.trace[i];
    const LmStep& next = r.trace[i + 1];
    if (s.accepted) {
      EXPECT_LT(s.error_trial, s.error_before);
      EXPECT_DOUBLE_EQ(next.lambda, s.lambda / 10.0);
      EXPECT_DOUBLE_EQ(next.error_before, s.error_trial);  // E_0 ← E_N
    } else {
      ++rejected;
      EXPECT_GE(s.error_trial, s.error_before);
      EXPECT_DOUBLE_EQ(next.lambda, s.lambda * 10.0);
      EXPECT_DOUBLE_EQ(next.error_before, s.error_before);  // offset kept
    }
  }
  EXPECT_GT(rejected, 0u);
  EXPECT_EQ(static_cast<int>(r.trace.size()), r.iterations);
  EXPECT_TRUE(r.converged);
  EXPECT_LT((r.offset_mm - sim.true_offset_mm).norm(), 1e-6);
}

std::vector<UsObservation> observations(const UsSession& s) {
  std::vector<UsObservation> obs;
  for (const auto& f : s.frames) obs.push_back({f.camera_from_marker, *f.distance_mm});
  return obs;
}

TEST(UsCalibration, NoiselessSessionIsRecoveredExactly) {
  phantom::UsSessionSimulation sim;
  sim.a_lines = false;
  sim.tracking_noise_mm = 0.0;
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    sim.seed = seed;
    const UsSession session = phantom::simulate_us_session(sim);
    const SessionCalibration c = calibrate_session(session);  // centre from exact mechanical points
    EXPECT_LT((c.centre_mm - sim.centre_mm).norm(), 1e-8);
    EXPECT_LT((c.calibration.offset_mm - kTrue).norm(), 1e-6) << "seed " << seed;
    EXPECT_LT(c.calibration.rms_after_mm, 1e-7);
    EXPECT_GT(c.calibration.rms_before_mm, 0.3);
    EXPECT_TRUE(c.calibration.warnings.empty());
    // Joint estimation of the centre and of a speed-of-sound scale recovers them too.
    SessionCalibrationOptions joint;
    joint.estimate_centre = true;
    joint.estimate_speed_scale = true;
    joint.speed_of_sound_m_per_s = 1540.0;  // wrong on purpose: the scale must absorb it
    joint.sphere_centre_mm = sim.centre_mm + Eigen::Vector3d(0.5, -0.4, 0.3);
    const SessionCalibration j = calibrate_session(session, joint);
    EXPECT_LT((j.calibration.offset_mm - kTrue).norm(), 1e-6) << "seed " << seed;
    EXPECT_LT((j.calibration.centre_mm - sim.centre_mm).norm(), 1e-6);
    EXPECT_NEAR(j.calibration.speed_scale, 1.0, 1e-9);  // distances were given directly
  }
}

TEST(UsCalibration, SpeedOfSoundScaleIsRecoveredFromAlines) {
  // A-lines recorded in water (1450 m/s) but calibrated assuming soft tissue (1540 m/s):
  // estimating the scale brings the effective speed back to ≈ 1450.
  phantom::UsSessionSimulation sim;
  sim.tracking_noise_mm = 0.0;
  sim.seed = 4;
  const UsSession session = phantom::simulate_us_session(sim);
  SessionCalibrationOptions options;
  options.speed_of_sound_m_per_s = 1540.0;
  options.estimate_speed_scale = true;
  const SessionCalibration c = calibrate_session(session, options);
  EXPECT_NEAR(1540.0 * c.calibration.speed_scale, 1450.0, 0.5);
  EXPECT_LT((c.calibration.offset_mm - kTrue).norm(), 0.05);
  ASSERT_TRUE(c.calibration.speed_scale_std.has_value());
  // Without the scale the wrong speed leaves a residual well above the A-line's precision.
  SessionCalibrationOptions plain;
  plain.speed_of_sound_m_per_s = 1540.0;
  EXPECT_GT(calibrate_session(session, plain).calibration.rms_after_mm, 5.0 * c.calibration.rms_after_mm);
}

// Frames whose beams all pass through the centre with the same orientation: one line.
std::vector<UsObservation> frames_on_one_line(const Eigen::Vector3d& centre, double radius) {
  std::vector<UsObservation> obs;
  const Eigen::Matrix3d rot = Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  for (int i = 0; i < 12; ++i) {
    const double d = 15.0 + 1.5 * i;
    const Eigen::Vector3d hit = centre - radius * (rot * Eigen::Vector3d::UnitZ());
    UsObservation o;
    o.camera_from_marker.linear() = rot;
    o.camera_from_marker.translation() = hit - rot * (kTrue + d * Eigen::Vector3d::UnitZ());
    o.distance_mm = d;
    obs.push_back(o);
  }
  return obs;
}

TEST(UsCalibration, ParallelBeamsRaiseTheWarning) {
  const Eigen::Vector3d centre(40, -25, -1150);
  UsCalibrationOptions options;
  options.initial_offset_mm = kCmm;
  options.sphere_centre_mm = centre;
  // (a) The same orientation aimed through the centre: every beam on one line.
  const UsCalibrationResult line = calibrate_us_probe(frames_on_one_line(centre, 25.35), options);
  ASSERT_FALSE(line.warnings.empty());
  EXPECT_NE(line.warnings[0].find("poorly constraining poses"), std::string::npos);
  EXPECT_GT(line.condition_number, 1e3);

  // (b) Parallel beams hitting different points (the probe only translated): with a known
  // centre they still constrain t, but t and the centre then trade off exactly.
  std::vector<UsObservation> parallel;
  const Eigen::Matrix3d rot = Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY()).toRotationMatrix();
  const Eigen::Vector3d beam = rot * Eigen::Vector3d::UnitZ();
  Eigen::Vector3d e1 = beam.unitOrthogonal(), e2 = beam.cross(e1);
  for (int i = 0; i < 16; ++i) {
    const double a = 2.0 * std::numbers::pi * i / 16.0, rho = 4.0 + 0.8 * i;
    const Eigen::Vector3d lateral = rho * (std::cos(a) * e1 + std::sin(a) * e2);
    // Ray centre + lateral − s·beam ... meets the sphere at s = √(R² − ρ²) before the centre.
    const Eigen::Vector3d hit = centre + lateral - std::sqrt(25.35 * 25.35 - rho * rho) * beam;
    const double d = 20.0 + 0.5 * i;
    UsObservation o;
    o.camera_from_marker.linear() = rot;
    o.camera_from_marker.translation() = hit - rot * (kTrue + d * Eigen::Vector3d::UnitZ());
    o.distance_mm = d;
    parallel.push_back(o);
  }
  const UsCalibrationResult known_centre = calibrate_us_probe(parallel, options);
  EXPECT_TRUE(known_centre.warnings.empty()) << known_centre.warnings.front();
  EXPECT_LT((known_centre.offset_mm - kTrue).norm(), 1e-6);
  options.estimate_centre = true;
  const UsCalibrationResult joint = calibrate_us_probe(parallel, options);
  ASSERT_FALSE(joint.warnings.empty());
  EXPECT_NE(joint.warnings[0].find("poorly constraining poses"), std::string::npos);

  // (c) Beams exactly along the sphere normals (perfect perpendicularity) see only t_z.
  phantom::UsSessionSimulation sim;
  sim.a_lines = false;
  sim.tracking_noise_mm = 0.0;
  sim.max_incidence_deg = 0.0;
  const UsSession session = phantom::simulate_us_session(sim);
  UsCalibrationOptions perpendicular;
  perpendicular.initial_offset_mm = kCmm;
  perpendicular.sphere_centre_mm = sim.centre_mm;
  const UsCalibrationResult normal = calibrate_us_probe(observations(session), perpendicular);
  ASSERT_FALSE(normal.warnings.empty());
  EXPECT_GT(normal.condition_number, 1e6);

  // The default simulated session (incidence up to 30°) is well conditioned.
  sim.max_incidence_deg = 30.0;
  const UsCalibrationResult good = calibrate_us_probe(observations(phantom::simulate_us_session(sim)), perpendicular);
  EXPECT_TRUE(good.warnings.empty());
  EXPECT_LT(good.condition_number, 10.0);
}

TEST(UsCalibration, StandardErrorsMatchTheScatterOverSessions) {
  // σ̂²(JᵀJ)⁻¹ predicts the spread of the calibrated offset over independent sessions.
  phantom::UsSessionSimulation sim;
  sim.a_lines = false;
  Eigen::Vector3d sum_sq = Eigen::Vector3d::Zero(), sum_se2 = Eigen::Vector3d::Zero();
  const int n = 40;
  for (int seed = 100; seed < 100 + n; ++seed) {
    sim.seed = static_cast<std::uint64_t>(seed);
    SessionCalibrationOptions options;
    options.sphere_centre_mm = sim.centre_mm;  // isolate the LM's own uncertainty
    const SessionCalibration c = calibrate_session(phantom::simulate_us_session(sim), options);
    const Eigen::Vector3d e = c.calibration.offset_mm - kTrue;
    sum_sq += e.cwiseProduct(e);
    sum_se2 += c.calibration.offset_std_mm.cwiseProduct(c.calibration.offset_std_mm);
  }
  for (int k = 0; k < 3; ++k) {
    const double ratio = std::sqrt(sum_sq(k) / sum_se2(k));
    EXPECT_GT(ratio, 0.7) << "axis " << k;
    EXPECT_LT(ratio, 1.4) << "axis " << k;
  }
}

TEST(UsCalibration, RefusesTooFewOrBadObservations) {
  UsCalibrationOptions options;
  options.source = "s.json";
  auto obs = hand_frames();
  try {
    calibrate_us_probe(obs, options);  // 4 < min_observations (8)
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("s.json: calibration needs at least 8 usable frames, got 4"),
              std::string::npos);
  }
  options.min_observations = 4;
  options.estimate_centre = true;  // 6 unknowns need 7 frames
  EXPECT_THROW(calibrate_us_probe(obs, options), InputError);
  options.estimate_centre = false;
  obs[2].distance_mm = std::nan("");
  EXPECT_THROW(calibrate_us_probe(obs, options), InputError);
  obs = hand_frames();
  options.sphere_radius_mm = 0.0;
  EXPECT_THROW(calibrate_us_probe(obs, options), InputError);
}

}  // namespace
}  // namespace orthosim::calibration
