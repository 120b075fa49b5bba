#include "orthosim/anatomy/pelvic_frame.hpp"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>
#include <sstream>

#include "orthosim/core/error.hpp"
#include "orthosim/core/parse_number.hpp"

namespace orthosim::anatomy {
namespace {

// Distances below this are "the same point" for landmark geometry (mm).
constexpr double kPelvisCoincidentMm = 1e-3;
// Plausible offsets of an adult hip bone's landmarks (mm), in the frame being built: the ASIS
// lies 60–120 mm lateral of the pubic tubercle, the hip centre 40–90 mm lateral of it and 20–80
// mm behind the anterior pelvic plane. The bands are wide (children, large adults, a landmark
// placed a centimetre off); what they catch is an axis that is not the patient's left–right or
// a relabelled file frame, where these offsets come out near zero or negative.
constexpr double kAsisLateralOfPtMin = 30, kAsisLateralOfPtMax = 170;
constexpr double kCentreLateralOfPtMin = 10, kCentreLateralOfPtMax = 140;
constexpr double kCentreBehindAppMin = 0, kCentreBehindAppMax = 110;

std::string fmt_vec(const Eigen::Vector3d& v) { return fmt::format("({:.3f}, {:.3f}, {:.3f})", v.x(), v.y(), v.z()); }

Eigen::Matrix3d axes_from(const Eigen::Vector3d& x_lateral, const Eigen::Vector3d& up_hint, const std::string& src,
                          const std::string& what) {
  const Eigen::Vector3d x = x_lateral.normalized();
  Eigen::Vector3d z = up_hint - up_hint.dot(x) * x;
  if (z.norm() < 1e-3 * std::max(up_hint.norm(), 1.0)) {
    throw InputError(src, what + " are collinear (no anterior pelvic plane)");
  }
  z.normalize();
  Eigen::Matrix3d a;
  a.col(0) = x;
  a.col(1) = z.cross(x);
  a.col(2) = z;
  return a;
}

// The checks that make a relabelled or wrongly assumed axis a refusal, not a rotated frame.
void check_plausible(const Eigen::Matrix3d& axes, Side side, const Eigen::Vector3d& asis, const Eigen::Vector3d& pt,
                     const Eigen::Vector3d& centre, const std::string& src, const std::string& how,
                     const std::string& s) {
  const Eigen::Vector3d x = axes.col(0), posterior = side_sign(side) * axes.col(1);
  const double asis_lateral = (asis - pt).dot(x);
  const double centre_lateral = (centre - pt).dot(x);
  const double behind = (centre - asis).dot(posterior);
  auto refuse = [&](const std::string& finding, double value, double lo, double hi) {
    throw InputError(src, fmt::format("{}: {} {:.1f} mm, expected {:.0f} to {:.0f} mm; the lateral axis {} is not "
                                      "the patient's left-right axis here (a file frame other than the one "
                                      "declared?): give --left-axis, --pelvic-frame, PS, or both hip bones' landmarks",
                                      how, finding, value, lo, hi, fmt_vec(x)));
  };
  if (asis_lateral < kAsisLateralOfPtMin || asis_lateral > kAsisLateralOfPtMax) {
    refuse("ASIS_" + s + " lies lateral of PT_" + s + " by", asis_lateral, kAsisLateralOfPtMin, kAsisLateralOfPtMax);
  }
  if (centre_lateral < kCentreLateralOfPtMin || centre_lateral > kCentreLateralOfPtMax) {
    refuse("the hip centre lies lateral of PT_" + s + " by", centre_lateral, kCentreLateralOfPtMin,
           kCentreLateralOfPtMax);
  }
  if (behind < kCentreBehindAppMin || behind > kCentreBehindAppMax) {
    refuse("the hip centre lies behind the anterior pelvic plane by", behind, kCentreBehindAppMin,
           kCentreBehindAppMax);
  }
}

}  // namespace

std::string to_string(PelvicFrameMethod method) {
  switch (method) {
    case PelvicFrameMethod::given: return "given";
    case PelvicFrameMethod::app: return "app";
    case PelvicFrameMethod::midline: return "midline";
    case PelvicFrameMethod::left_axis: return "left-axis";
  }
  return "app";
}

Eigen::Vector3d parse_left_axis(const std::string& text, const std::string& source) {
  std::string t;
  for (char c : text) t += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (t == "lps") return Eigen::Vector3d::UnitX();
  if (t == "ras") return -Eigen::Vector3d::UnitX();
  double sign = 1;
  std::string axis = t;
  if (!axis.empty() && (axis[0] == '+' || axis[0] == '-')) {
    sign = axis[0] == '-' ? -1 : 1;
    axis = axis.substr(1);
  }
  if (axis == "x") return sign * Eigen::Vector3d::UnitX();
  if (axis == "y") return sign * Eigen::Vector3d::UnitY();
  if (axis == "z") return sign * Eigen::Vector3d::UnitZ();
  std::stringstream ss(text);
  std::string part;
  std::vector<double> v;
  while (std::getline(ss, part, ',')) {
    const auto value = parse_double(skip_leading_space(part), NonFinite::accept_words);
    if (!value) {
      v.clear();
      break;
    }
    v.push_back(*value);
  }
  if (v.size() == 3) {
    const Eigen::Vector3d d(v[0], v[1], v[2]);
    if (d.allFinite() && d.norm() > 1e-9) return d.normalized();
  }
  throw InputError(source, "'" + text + "' is not an axis (expected +x, -x, +y, -y, +z, -z, lps, ras or a,b,c)");
}

std::optional<Eigen::Vector3d> declared_left_axis(const Landmarks& landmarks) {
  if (landmarks.declared_coordinate_system() == "LPS") return Eigen::Vector3d::UnitX();
  return std::nullopt;
}

PelvicAxes pelvic_axes(const Landmarks& l, Side side, const Eigen::Vector3d& centre, const PelvicFrameInput& input) {
  const std::string& src = l.source();
  PelvicAxes out;
  const std::optional<Eigen::Isometry3d> given = input.given ? input.given : l.pelvis_from_pelvic_frame();
  if (given) {
    out.method = PelvicFrameMethod::given;
    out.axes = given->linear();
    const std::string from = input.given ? input.given_source : src;
    out.description = "given pelvis_from_pelvic_frame (" + from + ")";
    return out;
  }
  const std::string s = side == Side::left ? "L" : "R";
  const std::string o = side == Side::left ? "R" : "L";
  const auto asis = l.find("ASIS_" + s), pt = l.find("PT_" + s);
  const auto asis_o = l.find("ASIS_" + o), pt_o = l.find("PT_" + o);
  if (asis && pt && asis_o && pt_o) {
    if ((*asis - *asis_o).norm() < kPelvisCoincidentMm) throw InputError(src, "landmarks ASIS_L and ASIS_R coincide");
    if ((*pt - *pt_o).norm() < kPelvisCoincidentMm) throw InputError(src, "landmarks PT_L and PT_R coincide");
    out.method = PelvicFrameMethod::app;
    out.axes = axes_from(*asis - *asis_o, 0.5 * (*asis + *asis_o) - 0.5 * (*pt + *pt_o), src,
                         "landmarks ASIS_L, ASIS_R and the PT midpoint");
    out.description = "anterior pelvic plane of both hip bones (ASIS_L, ASIS_R, PT_L, PT_R)";
    return out;
  }
  if (static_cast<bool>(asis_o) != static_cast<bool>(pt_o)) {
    throw InputError(src, fmt::format("missing landmark '{}' (the anterior pelvic plane of both hip bones needs "
                                      "ASIS_L, ASIS_R, PT_L and PT_R)",
                                      asis_o ? "PT_" + o : "ASIS_" + o));
  }
  if (!asis || !pt) {
    throw InputError(src, fmt::format("missing landmark '{}' (the anterior pelvic plane needs ASIS_{} and PT_{} of the "
                                      "{} hip bone; or give the pelvic frame as a 4x4 with --pelvic-frame)",
                                      !asis ? "ASIS_" + s : "PT_" + s, s, s, to_string(side)));
  }
  if ((*asis - *pt).norm() < kPelvisCoincidentMm) throw InputError(src, "landmarks ASIS_" + s + " and PT_" + s + " coincide");
  if (const auto ps = l.find("PS")) {
    out.method = PelvicFrameMethod::midline;
    if ((*pt - *ps).norm() < kPelvisCoincidentMm) throw InputError(src, "landmarks PT_" + s + " and PS coincide");
    out.axes = axes_from(*pt - *ps, *asis - *pt, src, "landmarks ASIS_" + s + ", PT_" + s + " and PS");
    out.description = fmt::format("one hip bone (ASIS_{0}, PT_{0}) and the symphysis PS: X along PS -> PT_{0}", s);
    check_plausible(out.axes, side, *asis, *pt, centre, src, "midline frame", s);
    return out;
  }
  std::optional<Eigen::Vector3d> left = input.left_axis;
  std::string left_from = input.left_axis_source;
  if (!left) {
    left = declared_left_axis(l);
    left_from = src + " (coordinateSystem LPS: +x is the patient's left)";
  }
  if (!left) {
    throw InputError(src, fmt::format("only the {0} hip bone's landmarks (ASIS_{1}, PT_{1}) and no coordinate system: "
                                      "the pelvic frame needs the patient's left-right axis (--left-axis, e.g. +x for "
                                      "LPS), the symphysis landmark PS, the other side's ASIS/PT, or --pelvic-frame",
                                      to_string(side), s));
  }
  out.method = PelvicFrameMethod::left_axis;
  out.axes = axes_from(side_sign(side) * *left, *asis - *pt, src, "the left-right axis and ASIS_" + s + " - PT_" + s);
  out.description = fmt::format("one hip bone (ASIS_{0}, PT_{0}) and the image's left-right axis {1} from {2}", s,
                                fmt_vec(left->normalized()), left_from);
  out.notes.push_back(fmt::format("pelvic frame from the {} hip bone alone: the lateral axis is the image's left-right "
                                  "axis ({}), so the pelvis's rotation in the scanner about its vertical and "
                                  "antero-posterior axes (a few degrees when supine) is not corrected",
                                  to_string(side), left_from));
  check_plausible(out.axes, side, *asis, *pt, centre, src, "left-axis frame", s);
  return out;
}

}  // namespace orthosim::anatomy
