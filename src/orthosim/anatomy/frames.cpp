#include "orthosim/anatomy/frames.hpp"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>

#include "orthosim/core/error.hpp"
#include "orthosim/core/units.hpp"
#include "orthosim/geometry/sphere_fit.hpp"

namespace orthosim::anatomy {

std::string to_string(Side side) { return side == Side::left ? "left" : "right"; }

Side parse_side(const std::string& text, const std::string& source) {
  if (text == "left" || text == "l" || text == "L") return Side::left;
  if (text == "right" || text == "r" || text == "R") return Side::right;
  throw InputError(source, "unknown side '" + text + "' (expected left or right)");
}

namespace {

Eigen::Matrix3d axis_rotation(const Eigen::Vector3d& axis, double angle_deg) {
  return Eigen::AngleAxisd(deg_to_rad(angle_deg), axis).toRotationMatrix();
}

// Distances below this are "the same point" for landmark geometry (mm).
constexpr double kCoincidentMm = 1e-3;
// sin of the smallest angle accepted between two landmark directions (collinearity test).
constexpr double kMinSine = 1e-3;

}  // namespace

Eigen::Matrix3d hip_rotation(const JointAngles& a, Side side) {
  const double s = side_sign(side);
  // Intrinsic flexion → abduction → rotation: R = Rx(−s·f) · Ry(−a) · Rz(−s·r). Signs derived in
  // the header comment; er90/ir90 (§5.2) are flexion 90° followed by rotation about the moved
  // femoral long axis, which is exactly the last factor.
  return axis_rotation(Eigen::Vector3d::UnitX(), -s * a.flexion_deg) *
         axis_rotation(Eigen::Vector3d::UnitY(), -a.abduction_deg) *
         axis_rotation(Eigen::Vector3d::UnitZ(), -s * a.rotation_deg);
}

JointAngles hip_angles(const Eigen::Matrix3d& r, Side side) {
  const double s = side_sign(side);
  // R = Rx(α) Ry(β) Rz(γ): R02 = sin β, R12 = −sin α cos β, R22 = cos α cos β,
  // R01 = −cos β sin γ, R00 = cos β cos γ (appendix A, XYZ order).
  const double beta = std::asin(std::clamp(r(0, 2), -1.0, 1.0));
  const double alpha = std::atan2(-r(1, 2), r(2, 2));
  const double gamma = std::atan2(-r(0, 1), r(0, 0));
  JointAngles out;
  out.flexion_deg = -s * rad_to_deg(alpha);
  out.abduction_deg = -rad_to_deg(beta);
  out.rotation_deg = -s * rad_to_deg(gamma);
  return out;
}

IsbAngles isb_angles(const JointAngles& a) {
  // Our composition is the ISB joint coordinate system's order (e1 pelvic mediolateral,
  // e2 floating, e3 femoral long axis), so only the sign of ab/adduction differs.
  return {a.flexion_deg, -a.abduction_deg, a.rotation_deg};
}

std::optional<Side> side_from_landmarks(const Landmarks& landmarks,
                                        const std::optional<Eigen::Vector3d>& hip_centre) {
  const auto l = landmarks.find("ASIS_L");
  const auto r = landmarks.find("ASIS_R");
  if (!l || !r) return std::nullopt;
  std::optional<Eigen::Vector3d> c = hip_centre;
  if (!c) c = landmarks.find("HC");
  if (!c) c = landmarks.find("FHC");
  if (!c) return std::nullopt;
  const double lateral_left = (*c - 0.5 * (*l + *r)).dot((*l - *r).normalized());
  return lateral_left >= 0 ? Side::left : Side::right;
}

Eigen::Isometry3d pelvic_frame(const Landmarks& landmarks, Side side,
                               const Eigen::Vector3d& hip_centre) {
  const std::string& src = landmarks.source();
  const Eigen::Vector3d asis_l = landmarks.at("ASIS_L");
  const Eigen::Vector3d asis_r = landmarks.at("ASIS_R");
  const Eigen::Vector3d pt_l = landmarks.at("PT_L");
  const Eigen::Vector3d pt_r = landmarks.at("PT_R");
  if ((asis_l - asis_r).norm() < kCoincidentMm) {
    throw InputError(src, "landmarks ASIS_L and ASIS_R coincide");
  }
  if ((pt_l - pt_r).norm() < kCoincidentMm) {
    throw InputError(src, "landmarks PT_L and PT_R coincide");
  }
  const Eigen::Vector3d pt_mid = 0.5 * (pt_l + pt_r);
  const Eigen::Vector3d asis_mid = 0.5 * (asis_l + asis_r);
  const Eigen::Vector3d lateral_dir = (side == Side::left ? asis_l - asis_r : asis_r - asis_l);
  const Eigen::Vector3d x = lateral_dir.normalized();
  // Z lies in the anterior pelvic plane, perpendicular to X, from the PT midpoint towards the
  // ASIS line (Fig. 5-10: "extending from the center of the pubic tubercles to the mediolateral
  // axis, pointing superiorly").
  const Eigen::Vector3d up = asis_mid - pt_mid;
  Eigen::Vector3d z = up - up.dot(x) * x;
  if (z.norm() < kMinSine * std::max(up.norm(), 1.0)) {
    throw InputError(src, "landmarks ASIS_L, ASIS_R and the PT midpoint are collinear "
                          "(no anterior pelvic plane)");
  }
  z.normalize();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear().col(0) = x;
  t.linear().col(1) = y;
  t.linear().col(2) = z;
  t.translation() = hip_centre;
  return t;
}

Eigen::Isometry3d femoral_frame(const Landmarks& landmarks, const Eigen::Vector3d& head_centre) {
  const std::string& src = landmarks.source();
  const Eigen::Vector3d med = landmarks.at("FE_MED");
  const Eigen::Vector3d lat = landmarks.at("FE_LAT");
  if ((med - lat).norm() < kCoincidentMm) {
    throw InputError(src, "landmarks FE_MED and FE_LAT coincide");
  }
  const Eigen::Vector3d mid = 0.5 * (med + lat);
  Eigen::Vector3d z = head_centre - mid;
  if (z.norm() < kCoincidentMm) {
    throw InputError(src, "the femoral head centre coincides with the epicondyle midpoint");
  }
  z.normalize();
  Eigen::Vector3d y = z.cross(lat - med);
  if (y.norm() < kMinSine * (lat - med).norm()) {
    throw InputError(src, "landmarks FHC, FE_MED and FE_LAT are collinear (no femoral frame)");
  }
  y.normalize();
  const Eigen::Vector3d x = y.cross(z);
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear().col(0) = x;
  t.linear().col(1) = y;
  t.linear().col(2) = z;
  t.translation() = head_centre;
  return t;
}

namespace {

std::vector<Eigen::Vector3d> vertex_normals(const mesh::TriangleMesh& m) {
  std::vector<Eigen::Vector3d> n(m.vertex_count(), Eigen::Vector3d::Zero());
  for (std::size_t t = 0; t < m.triangle_count(); ++t) {
    const Eigen::Vector3d fn = m.scaled_normal(t);  // area weighted
    for (int c = 0; c < 3; ++c) n[static_cast<std::size_t>(m.triangles[t][static_cast<std::size_t>(c)])] += fn;
  }
  for (auto& v : n) {
    const double len = v.norm();
    if (len > 0) v /= len;
  }
  return n;
}

// `convex`: femoral head (normals point away from the centre); otherwise a cup. Each pass keeps
// the vertices whose normal is within ~25° of radial, within 45 mm of the current centre and,
// after the first pass, within ±1.5 mm of the current radius; then fits a free sphere.
SphereEstimate fit_joint_sphere(const mesh::TriangleMesh& m, const Eigen::Vector3d& seed,
                                bool convex, const std::string& what) {
  const auto normals = vertex_normals(m);
  Eigen::Vector3d centre = seed;
  double radius = -1;
  SphereEstimate est;
  for (int pass = 0; pass < 6; ++pass) {
    std::vector<Eigen::Vector3d> pts;
    for (std::size_t i = 0; i < m.vertex_count(); ++i) {
      const Eigen::Vector3d d = m.vertices[i] - centre;
      const double r = d.norm();
      if (r < 1e-9 || r > 45.0) continue;
      if (radius > 0 && std::abs(r - radius) > 1.5) continue;
      const double radial = normals[i].dot(d / r) * (convex ? 1.0 : -1.0);
      if (radial < 0.9) continue;
      pts.push_back(m.vertices[i]);
    }
    if (pts.size() < 20) {
      throw InputError(what, fmt::format("cannot estimate the {} centre by a sphere fit: only {} "
                                         "suitable surface points near ({:.1f}, {:.1f}, {:.1f})",
                                         convex ? "femoral head" : "acetabulum", pts.size(),
                                         centre.x(), centre.y(), centre.z()));
    }
    geometry::SphereFitOptions opts;
    opts.source = what;
    opts.initial_centre = centre;
    const geometry::SphereFit fit = geometry::fit_sphere(pts, opts);
    const double moved = (fit.centre - centre).norm();
    centre = fit.centre;
    radius = fit.radius;
    est = {fit.centre, fit.radius, fit.rms, pts.size()};
    if (pass > 0 && moved < 1e-4) break;
  }
  return est;
}

}  // namespace

SphereEstimate fit_femoral_head(const mesh::TriangleMesh& femur, const Eigen::Vector3d& seed) {
  return fit_joint_sphere(femur, seed, true, "femur");
}

SphereEstimate fit_acetabulum(const mesh::TriangleMesh& pelvis, const Eigen::Vector3d& seed) {
  return fit_joint_sphere(pelvis, seed, false, "pelvis");
}

Eigen::Isometry3d HipFrames::pelvis_from_femur(const JointAngles& angles) const {
  Eigen::Isometry3d motion = Eigen::Isometry3d::Identity();
  motion.linear() = hip_rotation(angles, side);
  return pelvis_from_pelvic_frame * motion * femur_from_femoral_frame.inverse();
}

JointAngles HipFrames::angles_of(const Eigen::Isometry3d& pelvis_from_femur) const {
  const Eigen::Isometry3d rel =
      pelvis_from_pelvic_frame.inverse() * pelvis_from_femur * femur_from_femoral_frame;
  return hip_angles(rel.linear(), side);
}

Eigen::Vector3d HipFrames::centre_translation(const Eigen::Isometry3d& pelvis_from_femur) const {
  const Eigen::Isometry3d rel =
      pelvis_from_pelvic_frame.inverse() * pelvis_from_femur * femur_from_femoral_frame;
  return rel.translation();
}

HipFrames build_hip_frames(const Landmarks& landmarks, const HipFrameOptions& options,
                           const mesh::TriangleMesh* pelvis, const mesh::TriangleMesh* femur) {
  const std::string& src = landmarks.source();
  HipFrames f;
  // Every landmark except the centres is required; check them first so the message names the
  // missing one rather than a consequence.
  for (const char* name : {"ASIS_L", "ASIS_R", "PT_L", "PT_R", "FE_MED", "FE_LAT"}) {
    (void)landmarks.at(name);
  }
  std::optional<Eigen::Vector3d> hc = landmarks.find("HC");
  std::optional<Eigen::Vector3d> fhc = landmarks.find("FHC");
  if (!hc && !pelvis) throw InputError(src, "missing landmark 'HC' (and no pelvis mesh to estimate it)");
  if (!fhc && !femur) throw InputError(src, "missing landmark 'FHC' (and no femur mesh to estimate it)");
  if (!fhc) {
    Eigen::Vector3d seed;
    if (hc) {
      seed = *hc;
    } else {
      // Neither centre: the most proximal femur point (farthest from the epicondyles) is on the
      // head; step one typical head radius (24 mm) back towards the knee.
      const Eigen::Vector3d knee = 0.5 * (landmarks.at("FE_MED") + landmarks.at("FE_LAT"));
      Eigen::Vector3d far = femur->vertices.empty() ? knee : femur->vertices.front();
      for (const auto& v : femur->vertices) {
        if ((v - knee).squaredNorm() > (far - knee).squaredNorm()) far = v;
      }
      seed = far - 24.0 * (far - knee).normalized();
    }
    f.head_fit = fit_femoral_head(*femur, seed);
    fhc = f.head_fit->centre;
    f.head_centre_estimated = true;
  }
  if (!hc) {
    f.acetabulum_fit = fit_acetabulum(*pelvis, *fhc);
    hc = f.acetabulum_fit->centre;
    f.hip_centre_estimated = true;
  }
  f.hip_centre_mm = *hc;
  f.head_centre_mm = *fhc;

  const std::optional<Side> inferred = side_from_landmarks(landmarks, *hc);
  if (options.side) {
    f.side = *options.side;
    if (inferred && *inferred != f.side) {
      const double off = std::abs((*hc - 0.5 * (landmarks.at("ASIS_L") + landmarks.at("ASIS_R")))
                                      .dot((landmarks.at("ASIS_L") - landmarks.at("ASIS_R")).normalized()));
      throw InputError(src, fmt::format("side {} contradicts the landmarks: the hip centre lies "
                                        "{:.1f} mm to the {} of the pelvic midline",
                                        to_string(f.side), off, to_string(*inferred)));
    }
  } else {
    f.side = inferred.value_or(Side::left);
    f.side_inferred = true;
  }
  f.pelvis_from_pelvic_frame = pelvic_frame(landmarks, f.side, *hc);
  f.femur_from_femoral_frame = femoral_frame(landmarks, *fhc);

  // As the bones lie (one CT space), the femoral lateral axis must point laterally: otherwise
  // FE_MED/FE_LAT are swapped or the femur is of the other side, and the neutral alignment would
  // turn it by 180°.
  const double lateral_agreement =
      f.femur_from_femoral_frame.linear().col(0).dot(f.pelvis_from_pelvic_frame.linear().col(0));
  if (lateral_agreement < 0) {
    throw InputError(src, fmt::format("the femoral lateral axis (FE_MED → FE_LAT) points medially for "
                                      "a {} hip: FE_MED/FE_LAT swapped or a femur of the other side",
                                      to_string(f.side)));
  }
  f.centre_offset_mm = (*fhc - *hc).norm();
  if (f.centre_offset_mm > options.centre_warning_mm) {
    f.warnings.push_back(fmt::format("|FHC - HC| = {:.2f} mm before alignment exceeds {:.1f} mm: the "
                                     "neutral pose moves the femur by that much",
                                     f.centre_offset_mm, options.centre_warning_mm));
  }
  if (f.hip_centre_estimated) {
    f.warnings.push_back(fmt::format("HC estimated by a sphere fit of the acetabulum (radius {:.2f} mm, "
                                     "rms {:.3f} mm, {} points)",
                                     f.acetabulum_fit->radius_mm, f.acetabulum_fit->rms_mm,
                                     f.acetabulum_fit->points));
  }
  if (f.head_centre_estimated) {
    f.warnings.push_back(fmt::format("FHC estimated by a sphere fit of the femoral head (radius {:.2f} mm, "
                                     "rms {:.3f} mm, {} points)",
                                     f.head_fit->radius_mm, f.head_fit->rms_mm, f.head_fit->points));
  }
  return f;
}

}  // namespace orthosim::anatomy
