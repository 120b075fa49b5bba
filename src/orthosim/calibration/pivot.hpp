#pragma once
// Pivot calibration of a tracked mechanical probe's tip (beyond the dissertation; the method
// PLUS and SlicerIGT provide). The sphere phantom's "gold standard" centre (§3.2) is fitted to
// points the mechanical probe touches, so its accuracy rests on the probe's tip offset.
//
// The tip rests in a divot while the probe pivots; every pose i satisfies
//     R_i·tip_marker + o_i = pivot_camera,
// linear in the six unknowns: [R_i  −I]·[tip; pivot] = −o_i, solved in the least-squares sense
// over all poses. The residual of pose i is |R_i·tip + o_i − pivot| (mm).
#include <filesystem>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace orthosim::calibration {

struct PivotCalibrationOptions {
  std::string source = "pivot calibration";  ///< names the input in errors
  double condition_warning = 1e3;  ///< warn above this condition number of the system matrix
  double min_rotation_deg = 10.0;  ///< warn when the tip axis tilts less than this between poses
};

struct PivotCalibrationResult {
  Eigen::Vector3d tip_marker_mm = Eigen::Vector3d::Zero();    ///< tip in the marker frame
  Eigen::Vector3d pivot_camera_mm = Eigen::Vector3d::Zero();  ///< the divot in camera space
  double rms_mm = 0.0;        ///< sqrt(mean |residual|²)
  double max_error_mm = 0.0;
  Eigen::Vector3d tip_std_mm = Eigen::Vector3d::Zero();
  Eigen::Vector3d pivot_std_mm = Eigen::Vector3d::Zero();
  double condition_number = 0.0;
  /// Largest tilt of the tip axis (camera space) between the first pose and any other; a roll
  /// about the tip axis does not count, it cannot determine the tip's length along that axis.
  double max_rotation_deg = 0.0;
  std::size_t poses = 0;
  std::vector<double> errors_mm;
  std::vector<std::string> warnings;
};

/// Throws InputError(options.source, ...) with fewer than 4 poses, non-finite poses, or poses
/// whose rotations do not determine the tip (all rotations equal or about one axis only).
PivotCalibrationResult calibrate_pivot(const std::vector<Eigen::Isometry3d>& camera_from_marker,
                                       const PivotCalibrationOptions& options = {});

}  // namespace orthosim::calibration

namespace orthosim::calibration {

/// Reads pivoting poses: one camera_from_marker per line, 16 numbers row-major (commas and/or
/// whitespace), '#' comments, an optional first line of names. InputError "<file>: line N: ...".
std::vector<Eigen::Isometry3d> read_pivot_poses_csv(const std::filesystem::path& path);
std::vector<Eigen::Isometry3d> parse_pivot_poses_csv(const std::string& text, const std::string& source);

/// The CSV form read above (with a header line).
std::string pivot_poses_to_csv(const std::vector<Eigen::Isometry3d>& poses);

}  // namespace orthosim::calibration
