#include "orthosim/core/transform.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <numbers>
#include <sstream>
#include <vector>

#include <Eigen/SVD>
#include <nlohmann/json.hpp>

#include "orthosim/core/atomic_file.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/core/json_input.hpp"
#include "orthosim/core/parse_number.hpp"

namespace orthosim {

Eigen::Matrix3d rotation_x(double t) {
  const double c = std::cos(t), s = std::sin(t);
  Eigen::Matrix3d r;
  r << 1, 0, 0, 0, c, -s, 0, s, c;
  return r;
}

Eigen::Matrix3d rotation_y(double t) {
  const double c = std::cos(t), s = std::sin(t);
  Eigen::Matrix3d r;
  r << c, 0, s, 0, 1, 0, -s, 0, c;
  return r;
}

Eigen::Matrix3d rotation_z(double t) {
  const double c = std::cos(t), s = std::sin(t);
  Eigen::Matrix3d r;
  r << c, -s, 0, s, c, 0, 0, 0, 1;
  return r;
}

Eigen::Matrix3d euler_xyz_to_matrix(const Eigen::Vector3d& a) {
  return rotation_x(a.x()) * rotation_y(a.y()) * rotation_z(a.z());
}

Eigen::Vector3d matrix_to_euler_xyz(const Eigen::Matrix3d& r) {
  // Appendix A's product: r(0,2) = sin b, r(1,2) = −cos b sin a, r(2,2) = cos b cos a,
  // r(0,1) = −cos b sin c, r(0,0) = cos b cos c.
  const double sb = std::clamp(r(0, 2), -1.0, 1.0);
  const double b = std::asin(sb);
  const double cb = std::sqrt(r(1, 2) * r(1, 2) + r(2, 2) * r(2, 2));
  if (cb > 1e-9) {
    const double a = std::atan2(-r(1, 2), r(2, 2));
    const double c = std::atan2(-r(0, 1), r(0, 0));
    return {a, std::atan2(sb, cb), c};
  }
  // Gimbal lock. With c = 0: b = +π/2 gives r(1,0) = sin(a + c), r(1,1) = cos(a + c);
  // b = −π/2 gives r(1,0) = sin(c − a), r(1,1) = cos(c − a).
  const double phi = std::atan2(r(1, 0), r(1, 1));
  if (sb > 0) return {phi, b, 0.0};
  return {-phi, b, 0.0};
}

Eigen::Matrix3d axis_angle_to_matrix(const Eigen::Vector3d& axis, double angle_rad) {
  const double n = axis.norm();
  if (!(n > 0.0) || !std::isfinite(n)) {
    throw InputError("rotation axis", "axis must be a finite non-zero vector");
  }
  return Eigen::AngleAxisd(angle_rad, axis / n).toRotationMatrix();
}

Eigen::AngleAxisd matrix_to_axis_angle(const Eigen::Matrix3d& rotation) {
  Eigen::AngleAxisd aa(rotation);
  if (!(aa.angle() > 0.0)) aa = Eigen::AngleAxisd(0.0, Eigen::Vector3d::UnitX());
  return aa;
}

double rotation_angle(const Eigen::Matrix3d& r) {
  // atan2 of (|axis·sin|, cos) is accurate at both small and large angles, where acos of the
  // trace is not.
  const Eigen::Vector3d s(r(2, 1) - r(1, 2), r(0, 2) - r(2, 0), r(1, 0) - r(0, 1));
  const double cosine = (r.trace() - 1.0) * 0.5;
  return std::atan2(0.5 * s.norm(), cosine);
}

Eigen::Isometry3d rotation_about_axis(const Eigen::Vector3d& axis, double angle_rad,
                                      const Eigen::Vector3d& point) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = axis_angle_to_matrix(axis, angle_rad);
  t.translation() = point - t.linear() * point;
  return t;
}

Eigen::Isometry3d make_isometry(const Eigen::Vector3d& translation,
                                const Eigen::Vector3d& euler_xyz_rad) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = euler_xyz_to_matrix(euler_xyz_rad);
  t.translation() = translation;
  return t;
}

Eigen::Isometry3d isometry_from_matrix(const Eigen::Matrix4d& m, const std::string& source,
                                       double tolerance) {
  if (!m.allFinite()) throw InputError(source, "transform has a non-finite entry");
  const Eigen::RowVector4d last = m.row(3);
  if ((last - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > tolerance) {
    std::ostringstream s;
    s << "transform's last row is " << last(0) << " " << last(1) << " " << last(2) << " "
      << last(3) << ", expected 0 0 0 1 (row-major, translation in the last column)";
    throw InputError(source, s.str());
  }
  const Eigen::Matrix3d r = m.topLeftCorner<3, 3>();
  const double orth = (r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  const double det = r.determinant();
  if (orth > tolerance || std::abs(det - 1.0) > tolerance) {
    std::ostringstream s;
    s << "transform's rotation is not orthonormal with det +1 (|RᵀR − I| = " << orth
      << ", det = " << det << ", tolerance " << tolerance << ")";
    throw InputError(source, s.str());
  }
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(r, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = svd.matrixU() * svd.matrixV().transpose();
  t.translation() = m.topRightCorner<3, 1>();
  return t;
}

namespace {
double json_number(const nlohmann::json& v, const std::string& source) {
  if (!v.is_number()) throw InputError(source, "transform entry is not a number: " + v.dump());
  return v.get<double>();
}
}  // namespace

Eigen::Isometry3d parse_matrix4_json(const nlohmann::json& json, const std::string& source) {
  if (json.is_object()) {
    if (!json.contains("matrix")) throw InputError(source, "transform object has no \"matrix\"");
    return parse_matrix4_json(json.at("matrix"), source);
  }
  if (!json.is_array()) throw InputError(source, "transform must be a 4×4 array");
  Eigen::Matrix4d m;
  if (json.size() == 16) {
    for (int i = 0; i < 16; ++i) m(i / 4, i % 4) = json_number(json[static_cast<std::size_t>(i)], source);
  } else if (json.size() == 4) {
    for (int r = 0; r < 4; ++r) {
      const auto& row = json[static_cast<std::size_t>(r)];
      if (!row.is_array() || row.size() != 4) {
        throw InputError(source, "transform row " + std::to_string(r) + " does not have 4 numbers");
      }
      for (int c = 0; c < 4; ++c) m(r, c) = json_number(row[static_cast<std::size_t>(c)], source);
    }
  } else {
    throw InputError(source, "transform must have 4 rows of 4 numbers or 16 numbers, got " +
                                 std::to_string(json.size()) + " entries");
  }
  return isometry_from_matrix(m, source);
}

namespace {
// Splits on commas, semicolons and whitespace; returns false if a token is not a number.
bool split_numbers(const std::string& row, std::vector<double>& out) {
  out.clear();
  std::string token;
  auto flush = [&]() -> bool {
    if (token.empty()) return true;
    // Non-finite entries are refused by isometry_from_matrix, by name.
    const auto v = parse_double(token, NonFinite::accept_words);
    if (!v) return false;
    out.push_back(*v);
    token.clear();
    return true;
  };
  for (char ch : row) {
    if (ch == ',' || ch == ';' || std::isspace(static_cast<unsigned char>(ch))) {
      if (!flush()) return false;
    } else {
      token.push_back(ch);
    }
  }
  return flush();
}
}  // namespace

Eigen::Isometry3d parse_matrix4_csv_row(const std::string& row, const std::string& source) {
  std::vector<double> v;
  if (!split_numbers(row, v)) throw InputError(source, "transform row has a non-numeric entry");
  if (v.size() != 16) {
    throw InputError(source, "transform row has " + std::to_string(v.size()) +
                                 " numbers, expected 16 (row-major 4×4)");
  }
  Eigen::Matrix4d m;
  for (int i = 0; i < 16; ++i) m(i / 4, i % 4) = v[static_cast<std::size_t>(i)];
  return isometry_from_matrix(m, source);
}

Eigen::Isometry3d read_transform_file(const std::string& path) {
  const std::string text = read_file(path);
  const std::string ext = std::filesystem::path(path).extension().string();
  if (ext == ".json") {
    return parse_matrix4_json(parse_json_input(text, path), path);
  }
  std::istringstream in(text);
  std::string line;
  std::vector<double> v;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (line.find_first_not_of(" \t\r,") == std::string::npos) continue;
    if (!split_numbers(line, v)) {
      if (number == 1) continue;  // a header row of names
      throw InputError(path, "line " + std::to_string(number) + " has a non-numeric entry");
    }
    return parse_matrix4_csv_row(line, path + ": line " + std::to_string(number));
  }
  throw InputError(path, "no transform row (16 numbers) found");
}

nlohmann::json matrix4_to_json(const Eigen::Isometry3d& t) {
  const Eigen::Matrix4d m = t.matrix();
  nlohmann::json rows = nlohmann::json::array();
  for (int r = 0; r < 4; ++r) {
    nlohmann::json row = nlohmann::json::array();
    for (int c = 0; c < 4; ++c) row.push_back(r == 3 ? (c == 3 ? 1.0 : 0.0) : m(r, c));
    rows.push_back(row);
  }
  return rows;
}

}  // namespace orthosim
