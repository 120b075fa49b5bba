#include "orthosim/phantom/us_session.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include <Eigen/Geometry>

#include "orthosim/calibration/a_line.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/core/random.hpp"
#include "orthosim/core/units.hpp"

namespace orthosim::phantom {
namespace {

using calibration::distance_to_time_of_flight_us;

// Stream numbers: frames, mechanical points and pivot poses draw from disjoint streams.
constexpr std::uint64_t kFrameStream = 1'000'000;
constexpr std::uint64_t kMissedStream = 2'000'000;
constexpr std::uint64_t kPointStream = 3'000'000;
constexpr std::uint64_t kPivotStream = 4'000'000;

Eigen::Vector3d gaussian3(std::mt19937_64& rng, double sigma) {
  return sigma * Eigen::Vector3d(standard_normal(rng), standard_normal(rng), standard_normal(rng));
}

// Two unit vectors completing `n` to a right-handed orthonormal basis.
void basis(const Eigen::Vector3d& n, Eigen::Vector3d& e1, Eigen::Vector3d& e2) {
  const Eigen::Vector3d helper = std::abs(n.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  e1 = n.cross(helper).normalized();
  e2 = n.cross(e1);
}

// A unit vector within `cone_rad` of `axis`, uniform in solid angle (cos θ uniform); with
// `min_rad` > 0, within the ring [min_rad, cone_rad].
Eigen::Vector3d in_cone(std::mt19937_64& rng, const Eigen::Vector3d& axis, double cone_rad,
                        double min_rad = 0.0) {
  const double c_lo = std::cos(cone_rad);
  const double c_hi = std::cos(min_rad);
  const double c = c_lo + (c_hi - c_lo) * uniform01(rng);
  const double s = std::sqrt(std::max(0.0, 1.0 - c * c));
  const double phi = 2.0 * std::numbers::pi * uniform01(rng);
  Eigen::Vector3d e1, e2;
  basis(axis, e1, e2);
  return c * axis + s * (std::cos(phi) * e1 + std::sin(phi) * e2);
}

// Gaussian-enveloped carrier added to `line` (in counts relative to the baseline).
void add_pulse(std::vector<double>& line, double centre_sample, double amplitude, double sigma_samples,
               double cycles_per_sample, double phase) {
  const auto lo = static_cast<std::ptrdiff_t>(std::floor(centre_sample - 6.0 * sigma_samples));
  const auto hi = static_cast<std::ptrdiff_t>(std::ceil(centre_sample + 6.0 * sigma_samples));
  for (std::ptrdiff_t k = std::max<std::ptrdiff_t>(lo, 0);
       k <= hi && k < static_cast<std::ptrdiff_t>(line.size()); ++k) {
    const double u = (static_cast<double>(k) - centre_sample) / sigma_samples;
    line[static_cast<std::size_t>(k)] +=
        amplitude * std::exp(-0.5 * u * u) *
        std::cos(2.0 * std::numbers::pi * cycles_per_sample * (static_cast<double>(k) - centre_sample) + phase);
  }
}

struct FrameTruth {
  double distance_mm;
  double incidence_deg;
  double echo_amplitude;
  bool missed;
};

}  // namespace

nlohmann::json us_session_parameters_json(const UsSessionSimulation& s) {
  auto vec = [](const Eigen::Vector3d& v) { return nlohmann::json::array({v.x(), v.y(), v.z()}); };
  return {{"true_offset_mm", vec(s.true_offset_mm)},
          {"cmm_offset_mm", vec(s.cmm_offset_mm)},
          {"points", s.frames},
          {"missed_frames", s.missed_frames},
          {"mechanical_points", s.mechanical_points},
          {"tracking_noise_mm", s.tracking_noise_mm},
          {"rotation_noise_deg", s.rotation_noise_deg},
          {"radius_mm", s.radius_mm},
          {"centre_mm", vec(s.centre_mm)},
          {"speed_of_sound_m_per_s", s.speed_of_sound_m_per_s},
          {"view_cone_deg", s.view_cone_deg},
          {"mechanical_cone_deg", s.mechanical_cone_deg},
          {"max_incidence_deg", s.max_incidence_deg},
          {"standoff_mm", {s.standoff_min_mm, s.standoff_max_mm}},
          {"roll_range_deg", s.roll_range_deg},
          {"a_lines", s.a_lines},
          {"samples_per_line", s.samples_per_line},
          {"echo_amplitude", s.echo_amplitude},
          {"incidence_falloff_deg", s.incidence_falloff_deg},
          {"pulse_sigma_us", s.pulse_sigma_us},
          {"noise_counts", s.noise_counts},
          {"clutter_echoes", s.clutter_echoes},
          {"seed", s.seed}};
}

calibration::UsSession simulate_us_session(const UsSessionSimulation& sim) {
  const std::string src = "us-session";
  if (sim.frames == 0) throw InputError(src, "--points must be positive");
  if (!(sim.radius_mm > 0.0)) throw InputError(src, "--radius must be positive");
  if (!(sim.speed_of_sound_m_per_s > 0.0)) throw InputError(src, "--speed-of-sound must be positive");
  if (!(sim.tracking_noise_mm >= 0.0) || !(sim.rotation_noise_deg >= 0.0)) {
    throw InputError(src, "noise levels must be non-negative");
  }
  if (!(sim.standoff_min_mm > 0.0) || !(sim.standoff_max_mm >= sim.standoff_min_mm)) {
    throw InputError(src, "stand-off range must satisfy 0 < min <= max");
  }
  if (!(sim.max_incidence_deg >= 0.0 && sim.max_incidence_deg < 50.0)) {
    throw InputError(src, "--max-incidence must lie in [0, 50) degrees");
  }
  if (!(sim.view_cone_deg > 0.0 && sim.view_cone_deg <= 90.0)) {
    throw InputError(src, "--view-cone must lie in (0, 90] degrees");
  }
  const double fs = sim.format.sampling_rate_mhz;
  if (sim.a_lines) {
    const double first = distance_to_time_of_flight_us(sim.speed_of_sound_m_per_s, sim.standoff_min_mm) * fs;
    const double last = distance_to_time_of_flight_us(sim.speed_of_sound_m_per_s, sim.standoff_max_mm) * fs;
    const double margin = 6.0 * sim.pulse_sigma_us * fs;
    if (first - margin < static_cast<double>(sim.window.start) ||
        last + margin > static_cast<double>(sim.window.start + sim.window.width) ||
        sim.window.start + sim.window.width > sim.samples_per_line) {
      throw InputError(src, "the processing window [" + std::to_string(sim.window.start) + ", " +
                                std::to_string(sim.window.start + sim.window.width) +
                                ") samples does not hold the echoes of the stand-off range inside a line of " +
                                std::to_string(sim.samples_per_line) + " samples");
    }
  }

  calibration::UsSession session;
  session.source = src;
  session.speed_of_sound_m_per_s = sim.speed_of_sound_m_per_s;
  session.sphere_radius_mm = sim.radius_mm;
  session.cmm_offset_mm = sim.cmm_offset_mm;
  session.format = sim.format;
  session.window = sim.window;
  session.detection = sim.detection;

  const Eigen::Vector3d towards_camera = (-sim.centre_mm).normalized();
  const double sigma_axis = sim.tracking_noise_mm / std::sqrt(3.0);
  const double sigma_rot = deg_to_rad(sim.rotation_noise_deg);
  const double full_scale = std::ldexp(1.0, sim.format.bits) - 1.0;
  std::vector<FrameTruth> truths;

  auto make_frame = [&](std::mt19937_64& rng, bool missed) {
    // The aimed surface point and the beam's incidence on it.
    const Eigen::Vector3d n = in_cone(rng, towards_camera, deg_to_rad(sim.view_cone_deg));
    const Eigen::Vector3d incoming =
        missed ? in_cone(rng, n, deg_to_rad(60.0), deg_to_rad(50.0))
               : in_cone(rng, n, deg_to_rad(sim.max_incidence_deg));
    const Eigen::Vector3d beam = -incoming;  // from the transducer into the sphere
    const double incidence = std::acos(std::clamp(incoming.dot(n), -1.0, 1.0));
    const double standoff = sim.standoff_min_mm + (sim.standoff_max_mm - sim.standoff_min_mm) * uniform01(rng);
    const Eigen::Vector3d hit = sim.centre_mm + sim.radius_mm * n;
    const Eigen::Vector3d transducer = hit - standoff * beam;
    // Marker axes: z along the beam (Fig. 3-5), x from the camera direction, rolled about z.
    Eigen::Vector3d x_axis = towards_camera - towards_camera.dot(beam) * beam;
    if (x_axis.norm() < 1e-6) x_axis = beam.unitOrthogonal();
    x_axis.normalize();
    const double roll = deg_to_rad(sim.roll_range_deg) * (2.0 * uniform01(rng) - 1.0);
    Eigen::Matrix3d rot;
    rot.col(2) = beam;
    rot.col(0) = Eigen::AngleAxisd(roll, beam) * x_axis;
    rot.col(1) = rot.col(2).cross(rot.col(0));
    Eigen::Isometry3d truth_pose = Eigen::Isometry3d::Identity();
    truth_pose.linear() = rot;
    truth_pose.translation() = transducer - rot * sim.true_offset_mm;
    // Tracking error of the reported pose.
    Eigen::Isometry3d reported = truth_pose;
    const Eigen::Vector3d omega = gaussian3(rng, sigma_rot);
    if (omega.norm() > 0.0) reported.linear() = Eigen::AngleAxisd(omega.norm(), omega.normalized()) * rot;
    reported.translation() += gaussian3(rng, sigma_axis);

    calibration::UsFrame frame;
    frame.camera_from_marker = reported;
    const double amplitude =
        sim.echo_amplitude * std::exp(-std::pow(rad_to_deg(incidence) / sim.incidence_falloff_deg, 2.0));
    if (!sim.a_lines) {
      frame.distance_mm = standoff;
    } else {
      const double cycles = sim.detection.carrier_mhz / fs;
      const double sigma_samples = sim.pulse_sigma_us * fs;
      const double echo_at = distance_to_time_of_flight_us(sim.speed_of_sound_m_per_s, standoff) * fs;
      std::vector<double> line(sim.samples_per_line, 0.0);
      auto phase = [&] { return 2.0 * std::numbers::pi * uniform01(rng); };
      add_pulse(line, 3.0 * sigma_samples, 1.2 * sim.echo_amplitude, sigma_samples, cycles, 0.0);  // transmit
      add_pulse(line, echo_at, amplitude, sigma_samples, cycles, phase());
      add_pulse(line, 2.0 * echo_at, 0.25 * amplitude, sigma_samples, cycles, phase());  // reverberation
      for (std::size_t c = 0; c < sim.clutter_echoes; ++c) {
        double at = 0.0;
        do {
          at = static_cast<double>(sim.window.start) + static_cast<double>(sim.window.width) * uniform01(rng);
        } while (std::abs(at - echo_at) < 1.5 * fs);
        add_pulse(line, at, (0.1 + 0.2 * uniform01(rng)) * amplitude, sigma_samples, cycles, phase());
      }
      for (double& v : line) {
        v = std::clamp(std::round(sim.format.baseline + v + sim.noise_counts * standard_normal(rng)), 0.0,
                       full_scale);
      }
      frame.samples = std::move(line);
    }
    session.frames.push_back(std::move(frame));
    truths.push_back({standoff, rad_to_deg(incidence), amplitude, missed});
  };

  // Missed frames are interleaved at fixed positions so that they are not all at the end.
  const std::size_t total = sim.frames + (sim.a_lines ? sim.missed_frames : 0);
  const std::size_t n_missed = sim.a_lines ? sim.missed_frames : 0;
  std::vector<bool> missed_at(total, false);
  for (std::size_t k = 0; k < n_missed; ++k) missed_at[(k + 1) * total / (n_missed + 1)] = true;
  std::size_t used = 0, missed = 0;
  for (std::size_t i = 0; i < total; ++i) {
    if (missed_at[i]) {
      auto rng = make_stream_rng(sim.seed, kMissedStream + missed++);
      make_frame(rng, true);
    } else {
      auto rng = make_stream_rng(sim.seed, kFrameStream + used++);
      make_frame(rng, false);
    }
  }

  // Mechanical probe points: the probe reaches a wider cap than the US probe (§3.4).
  for (std::size_t i = 0; i < sim.mechanical_points; ++i) {
    auto rng = make_stream_rng(sim.seed, kPointStream + i);
    const Eigen::Vector3d n = in_cone(rng, towards_camera, deg_to_rad(sim.mechanical_cone_deg));
    session.mechanical_points_mm.push_back(sim.centre_mm + sim.radius_mm * n + gaussian3(rng, sigma_axis));
  }

  nlohmann::json truth;
  truth["offset_mm"] = {sim.true_offset_mm.x(), sim.true_offset_mm.y(), sim.true_offset_mm.z()};
  truth["centre_mm"] = {sim.centre_mm.x(), sim.centre_mm.y(), sim.centre_mm.z()};
  truth["radius_mm"] = sim.radius_mm;
  truth["speed_of_sound_m_per_s"] = sim.speed_of_sound_m_per_s;
  truth["tracking_noise_mm"] = sim.tracking_noise_mm;
  truth["tracking_noise_per_axis_mm"] = sigma_axis;
  nlohmann::json frames = nlohmann::json::array();
  for (const auto& t : truths) {
    frames.push_back({{"distance_mm", t.distance_mm},
                      {"incidence_deg", t.incidence_deg},
                      {"echo_amplitude", t.echo_amplitude},
                      {"echo_expected", !t.missed}});
  }
  truth["frames"] = std::move(frames);
  session.truth = std::move(truth);
  return session;
}

std::vector<Eigen::Isometry3d> simulate_pivot_poses(const Eigen::Vector3d& tip_marker_mm,
                                                    const Eigen::Vector3d& pivot_camera_mm,
                                                    std::size_t poses, double max_tilt_deg,
                                                    double tracking_noise_mm, std::uint64_t seed) {
  const Eigen::Vector3d towards_camera = (-pivot_camera_mm).normalized();
  std::vector<Eigen::Isometry3d> out;
  for (std::size_t i = 0; i < poses; ++i) {
    auto rng = make_stream_rng(seed, kPivotStream + i);
    const Eigen::Vector3d axis = in_cone(rng, towards_camera, deg_to_rad(max_tilt_deg));
    // The probe's long axis (marker z) points from the camera side into the divot.
    const Eigen::Vector3d z = -axis;
    const double roll = 2.0 * std::numbers::pi * uniform01(rng);
    Eigen::Matrix3d rot;
    rot.col(2) = z;
    rot.col(0) = Eigen::AngleAxisd(roll, z) * z.unitOrthogonal();
    rot.col(1) = rot.col(2).cross(rot.col(0));
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.linear() = rot;
    pose.translation() = pivot_camera_mm - rot * tip_marker_mm + gaussian3(rng, tracking_noise_mm / std::sqrt(3.0));
    out.push_back(pose);
  }
  return out;
}

}  // namespace orthosim::phantom
