#pragma once
// A calibration session (dissertation §3.2, "four steps"): mechanical-probe points on the sphere
// phantom (the untouchable centre, Table 3-1) and A-mode frames — a tracked marker pose plus an
// A-line (or an already measured distance) — from which the transducer offset is calibrated.
//
// File forms (docs/calibration.md):
//  - JSON, schema "orthosim.us_session/1", written by `orthosim simulate us-session`;
//  - CSV, one frame per line: the 16 numbers of camera_from_marker (row-major) and the distance
//    in mm; '#' starts a comment, a first line of names is skipped. Sphere centre and radius
//    then come from the command line.
// Readers validate every field and throw InputError("<file>: <field>: <defect>").
#include <cstddef>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "orthosim/calibration/a_line.hpp"
#include "orthosim/calibration/us_calibration.hpp"
#include "orthosim/geometry/sphere_fit.hpp"

namespace orthosim::calibration {

inline constexpr const char* kUsSessionSchema = "orthosim.us_session/1";

struct UsFrame {
  Eigen::Isometry3d camera_from_marker = Eigen::Isometry3d::Identity();
  std::vector<double> samples;          ///< the A-line; empty when distance_mm is given
  std::optional<double> distance_mm;    ///< a measured distance instead of an A-line
  std::optional<EchoWindow> window;     ///< overrides the session's processing window
};

struct UsSession {
  std::string source = "session";  ///< the file, for messages
  double speed_of_sound_m_per_s = 1450.0;  ///< water, §3.2
  double sphere_radius_mm = 25.35;         ///< the steel phantom, §3.2
  std::optional<Eigen::Vector3d> cmm_offset_mm;     ///< the measured starting offset
  std::optional<Eigen::Vector3d> sphere_centre_mm;  ///< given directly (else fitted)
  std::vector<Eigen::Vector3d> mechanical_points_mm;
  ALineFormat format;
  EchoWindow window;
  EchoDetectionOptions detection;
  std::vector<UsFrame> frames;
  nlohmann::json truth;       ///< the simulator's ground truth, null when absent
  nlohmann::json provenance;  ///< the simulator's head (version, seed, parameters), if any
};

/// Reads `.json` or `.csv` (by extension; anything else is tried as JSON).
UsSession read_us_session(const std::filesystem::path& path);
/// The same from the file's bytes: `source` (the path) names it in errors and, by its
/// extension, chooses the form. JSON goes through parse_json_input (numbers beyond double and
/// duplicate keys are InputErrors).
UsSession parse_us_session(const std::string& text, const std::string& source);
/// Validates and converts a session document; `source` names it in errors.
UsSession parse_us_session_json(const nlohmann::json& doc, const std::string& source);
UsSession parse_us_session_csv(const std::string& text, const std::string& source);

/// The session's fields as JSON (schema included; no provenance head).
nlohmann::json us_session_to_json(const UsSession& session);

/// One frame's measurement: the echo (when an A-line is given) and whether the frame is used.
struct FrameMeasurement {
  std::size_t index = 0;
  bool used = false;
  std::string reason;  ///< why the frame was rejected ("below_threshold", ...), empty if used
  double distance_mm = 0.0;
  std::optional<Echo> echo;
};

/// Echo detection and eq. 3-1 for every frame.
std::vector<FrameMeasurement> measure_frames(const UsSession& session,
                                             double speed_of_sound_m_per_s);

/// The CSV form: one line per usable frame (pose + distance, measured as in `measure_frames`).
std::string us_session_to_csv(const UsSession& session);

struct SessionCalibrationOptions {
  std::optional<Eigen::Vector3d> initial_offset_mm;   ///< default: the session's CMM offset
  std::optional<double> speed_of_sound_m_per_s;      ///< default: the session's
  std::optional<Eigen::Vector3d> sphere_centre_mm;    ///< default: session, else sphere fit
  std::optional<double> sphere_radius_mm;             ///< default: the session's
  bool free_radius_centre_fit = false;  ///< fit the mechanical points with a free radius
  bool estimate_centre = false;
  bool estimate_speed_scale = false;
  std::size_t min_frames = 8;
  int max_iterations = 200;
  double initial_lambda = 1e-3;
  double condition_warning = 1e3;
};

struct SessionCalibration {
  std::vector<FrameMeasurement> frames;
  std::size_t frames_used = 0;
  std::size_t frames_rejected = 0;
  std::optional<geometry::SphereFit> centre_fit;  ///< of the mechanical points (Table 3-1)
  std::string centre_source;  ///< "option", "session", "mechanical_points" or "us_points"
  Eigen::Vector3d centre_mm = Eigen::Vector3d::Zero();
  double radius_mm = 0.0;
  double speed_of_sound_m_per_s = 0.0;
  Eigen::Vector3d initial_offset_mm = Eigen::Vector3d::Zero();
  UsCalibrationResult calibration;
  /// The dissertation's verification (§3.2): a fixed-radius sphere fit of the US points, eq. 3-7,
  /// with the initial and the calibrated offset (NaN when the points admit no fit).
  double rms_before_refit_mm = 0.0;
  double rms_after_refit_mm = 0.0;
};

/// Measures every frame, refuses a session with too few usable frames (InputError naming the
/// session and the rejection counts), finds the phantom centre and calibrates.
SessionCalibration calibrate_session(const UsSession& session,
                                     const SessionCalibrationOptions& options = {});

/// The usable frames of a measured session as LM observations.
std::vector<UsObservation> usable_observations(const UsSession& session,
                                               const std::vector<FrameMeasurement>& frames);

}  // namespace orthosim::calibration
