#include "orthosim/calibration/pivot.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <numbers>
#include <sstream>

#include <Eigen/Dense>

#include "orthosim/core/atomic_file.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/core/parse_number.hpp"
#include "orthosim/core/transform.hpp"

namespace orthosim::calibration {

PivotCalibrationResult calibrate_pivot(const std::vector<Eigen::Isometry3d>& poses,
                                       const PivotCalibrationOptions& options) {
  if (poses.size() < 4) {
    throw InputError(options.source, "pivot calibration needs at least 4 poses, got " +
                                         std::to_string(poses.size()));
  }
  const auto n = static_cast<Eigen::Index>(poses.size());
  Eigen::MatrixXd a(3 * n, 6);
  Eigen::VectorXd b(3 * n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Isometry3d& m = poses[static_cast<std::size_t>(i)];
    if (!m.matrix().allFinite()) {
      throw InputError(options.source, "pose " + std::to_string(i) + " is not finite");
    }
    a.block<3, 3>(3 * i, 0) = m.linear();
    a.block<3, 3>(3 * i, 3) = -Eigen::Matrix3d::Identity();
    b.segment<3>(3 * i) = -m.translation();
  }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(a, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Eigen::VectorXd sv = svd.singularValues();
  PivotCalibrationResult r;
  r.poses = poses.size();
  r.condition_number = sv(5) > 0.0 ? sv(0) / sv(5) : std::numeric_limits<double>::infinity();
  // Rotations about a single axis leave the tip's component along that axis free: refuse.
  if (!(sv(5) > 1e-9 * sv(0))) {
    throw InputError(options.source,
                     "pivot poses do not determine the tip: the rotations must differ about "
                     "two axes (condition number " + std::to_string(r.condition_number) + ")");
  }
  const Eigen::VectorXd x = svd.solve(b);
  r.tip_marker_mm = x.head<3>();
  r.pivot_camera_mm = x.tail<3>();
  double sum = 0.0;
  for (const auto& m : poses) {
    const double e = (m * r.tip_marker_mm - r.pivot_camera_mm).norm();
    r.errors_mm.push_back(e);
    sum += e * e;
    r.max_error_mm = std::max(r.max_error_mm, e);
    // Tilt of the tip direction relative to the first pose: a roll about the tip axis moves the
    // tip's lateral components only and cannot tell its length along that axis.
    if (r.tip_marker_mm.norm() > 0.0) {
      const Eigen::Vector3d u0 = poses.front().linear() * r.tip_marker_mm.normalized();
      const Eigen::Vector3d u = m.linear() * r.tip_marker_mm.normalized();
      const double angle = std::atan2(u0.cross(u).norm(), u0.dot(u));
      r.max_rotation_deg = std::max(r.max_rotation_deg, angle * 180.0 / std::numbers::pi);
    }
  }
  r.rms_mm = std::sqrt(sum / static_cast<double>(n));
  // Covariance σ̂²(AᵀA)⁻¹ with σ̂² the residual variance per coordinate (3N − 6 dof).
  const double dof = static_cast<double>(3 * n - 6);
  const double sigma2 = dof > 0.0 ? sum / dof : 0.0;
  const Eigen::MatrixXd v = svd.matrixV();
  const Eigen::MatrixXd cov = sigma2 * v * sv.array().square().inverse().matrix().asDiagonal() * v.transpose();
  r.tip_std_mm = cov.diagonal().head<3>().cwiseSqrt();
  r.pivot_std_mm = cov.diagonal().tail<3>().cwiseSqrt();
  if (r.condition_number > options.condition_warning) {
    std::ostringstream w;
    w << "poorly constraining pivot poses: condition number " << r.condition_number << " exceeds "
      << options.condition_warning;
    r.warnings.push_back(w.str());
  }
  if (r.max_rotation_deg < options.min_rotation_deg) {
    std::ostringstream w;
    w << "pivot poses tilt the tip axis at most " << r.max_rotation_deg << " deg from the first (less than "
      << options.min_rotation_deg << " deg): the tip is poorly determined";
    r.warnings.push_back(w.str());
  }
  return r;
}

}  // namespace orthosim::calibration

namespace orthosim::calibration {

std::vector<Eigen::Isometry3d> parse_pivot_poses_csv(const std::string& text, const std::string& source) {
  std::vector<Eigen::Isometry3d> poses;
  std::istringstream in(text);
  std::string line;
  std::size_t number = 0;
  bool first = true;
  while (std::getline(in, line)) {
    ++number;
    const auto hash = line.find('#');
    if (hash != std::string::npos) line.erase(hash);
    const auto start = line.find_first_not_of(" \t\r,;");
    if (start == std::string::npos) continue;
    const bool was_first = first;
    first = false;
    // A first line whose first field is not a number is a header of column names.
    const std::string_view rest = std::string_view(line).substr(start);
    if (was_first && !parse_double(rest.substr(0, rest.find_first_of(" \t\r,;")), NonFinite::accept)) continue;
    poses.push_back(parse_matrix4_csv_row(line, source + ": line " + std::to_string(number)));
  }
  if (poses.empty()) throw InputError(source, "no poses");
  return poses;
}

std::vector<Eigen::Isometry3d> read_pivot_poses_csv(const std::filesystem::path& path) {
  return parse_pivot_poses_csv(read_file(path), path.string());
}

std::string pivot_poses_to_csv(const std::vector<Eigen::Isometry3d>& poses) {
  std::ostringstream out;
  out.precision(17);
  out << "m00,m01,m02,m03,m10,m11,m12,m13,m20,m21,m22,m23,m30,m31,m32,m33\n";
  for (const auto& p : poses) {
    const Eigen::Matrix4d m = p.matrix();
    for (int k = 0; k < 16; ++k) out << m(k / 4, k % 4) << (k == 15 ? "\n" : ",");
  }
  return out.str();
}

}  // namespace orthosim::calibration
