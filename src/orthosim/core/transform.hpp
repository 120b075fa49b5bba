#pragma once
// Rigid transforms: Euler XYZ angles (appendix A), axis–angle, rotation about an axis through
// a point, and 4×4 matrices read from / written to JSON and CSV.
//
// Convention (docs/conventions.md): column vectors, p_target = target_from_source · p_source.
// The dissertation writes row vectors (P' = P × T, translation in the bottom row); its
// T_{A-To-B} is our b_from_a and its products read in the reverse order.
// Angles are radians here; degrees live only at interfaces (JSON, CLI).
#include <string>

#include <Eigen/Geometry>
#include <nlohmann/json_fwd.hpp>

namespace orthosim {

/// Counter-clockwise rotation about x, y, z by `angle_rad` (appendix A, T_rx, T_ry, T_rz).
Eigen::Matrix3d rotation_x(double angle_rad);
Eigen::Matrix3d rotation_y(double angle_rad);
Eigen::Matrix3d rotation_z(double angle_rad);

/// R = Rx(a)·Ry(b)·Rz(c) for angles (a, b, c) in radians (appendix A, "XYZ convention").
Eigen::Matrix3d euler_xyz_to_matrix(const Eigen::Vector3d& angles_rad);

/// The angles (a, b, c), radians, with R = Rx(a)·Ry(b)·Rz(c), b ∈ [−π/2, π/2], a, c ∈ (−π, π].
/// At gimbal lock (|cos b| < 1e-9) only a + c (b = +π/2) or c − a (b = −π/2) is defined:
/// c = 0 is chosen and a carries the whole rotation about the shared axis.
Eigen::Vector3d matrix_to_euler_xyz(const Eigen::Matrix3d& rotation);

/// Rotation by `angle_rad` about `axis` (need not be unit length; must not be zero).
Eigen::Matrix3d axis_angle_to_matrix(const Eigen::Vector3d& axis, double angle_rad);

/// Unit axis and angle in [0, π] of a rotation; the axis is +x for the identity.
Eigen::AngleAxisd matrix_to_axis_angle(const Eigen::Matrix3d& rotation);

/// The rotation angle in [0, π] of R (radians): the size of a rotation error.
double rotation_angle(const Eigen::Matrix3d& rotation);

/// The rigid motion rotating by `angle_rad` about the line through `point` along `axis`:
/// x ↦ R (x − point) + point.
Eigen::Isometry3d rotation_about_axis(const Eigen::Vector3d& axis, double angle_rad,
                                      const Eigen::Vector3d& point);

/// A rigid transform from translation (mm) and Euler XYZ angles (radians).
Eigen::Isometry3d make_isometry(const Eigen::Vector3d& translation,
                                const Eigen::Vector3d& euler_xyz_rad);

/// Tolerance for accepting a 4×4 as rigid: |RᵀR − I| and |det R − 1| (max element).
inline constexpr double kRigidTolerance = 1e-6;

/// A 4×4 given row by row (m(row, col)), column-vector convention, translation in the last
/// column, mm. Refuses (InputError naming `source`) non-finite entries, a last row other than
/// 0 0 0 1, or a rotation block that is not orthonormal with det +1 within `tolerance`.
/// The accepted rotation is re-orthonormalised (nearest rotation), so that products stay rigid.
Eigen::Isometry3d isometry_from_matrix(const Eigen::Matrix4d& m, const std::string& source,
                                       double tolerance = kRigidTolerance);

/// Parses a 4×4 from JSON: either [[r0...],[r1...],[r2...],[r3...]] (row-major) or a flat
/// array of 16 numbers (row-major), or an object holding one of these under "matrix".
Eigen::Isometry3d parse_matrix4_json(const nlohmann::json& json, const std::string& source);

/// Parses a CSV row of 16 numbers (row-major; commas and/or whitespace separate them).
Eigen::Isometry3d parse_matrix4_csv_row(const std::string& row, const std::string& source);

/// Reads a transform file: `.json` (see parse_matrix4_json) or `.csv`/`.txt` (the first row
/// holding 16 numbers; a header row of names is skipped).
Eigen::Isometry3d read_transform_file(const std::string& path);

/// The 4×4 as row-major JSON [[...],[...],[...],[0,0,0,1]].
nlohmann::json matrix4_to_json(const Eigen::Isometry3d& transform);

}  // namespace orthosim
