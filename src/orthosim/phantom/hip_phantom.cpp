// The parametric hip phantom (hip_phantom.hpp). Left hip built in the pelvic frame, right hip
// mirrored. Every length in mm, angles in degrees at the interface, radians inside.
#include "orthosim/phantom/hip_phantom.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <sstream>

#include "orthosim/anatomy/alpha_angle.hpp"
#include "orthosim/mesh/plane_section.hpp"
#include "orthosim/core/atomic_file.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/core/provenance.hpp"
#include "orthosim/mesh/io.hpp"
#include "orthosim/mesh/level_set.hpp"
#include "orthosim/phantom/implicit_shapes.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

namespace orthosim::phantom {
namespace {

using Eigen::Vector3d;
constexpr double kDeg = std::numbers::pi / 180.0;

// ------------------------------------------------------------------------------------------
// Femur (left, neutral pose: femoral frame = pelvic frame, FHC at the origin).
// ------------------------------------------------------------------------------------------

/// Distance from the head centre to the epicondyles (mm): where a full femur's would be.
constexpr double kEpicondyleDepth = 400.0;
constexpr double kEpicondyleHalfWidth = 41.0;
/// Angle between the anatomical (shaft) and the mechanical axis (head centre → knee centre).
constexpr double kShaftTiltDeg = 6.0;
/// Proximal femur length below the top of the head (CT field of view, issue 3: ~25 cm).
constexpr double kFemurLength = 250.0;

enum FemurRegion : std::uint8_t {
  kHead,
  kHeadNeckJunction,
  kNeck,
  kGreaterTrochanter,
  kLesserTrochanter,
  kShaft
};

struct FemurModel {
  double R = 24.0;
  Vector3d d;  // neck axis, head centre → neck base
  anatomy::ClockFrame neck_frame;
  // Neck: elliptical section, semi-axes a (superior–inferior) and b (antero-posterior) growing
  // linearly along the axis.
  double a0 = 0, b0 = 0, ka = 0, kb = 0, t_end = 0;
  Vector3d shaft_top, shaft_bottom;
  double shaft_r_top = 0, shaft_r_bottom = 0;
  Vector3d gt_c;
  Eigen::Matrix3d gt_frame = Eigen::Matrix3d::Identity();
  Vector3d gt_r;
  Vector3d gt_tip;
  Vector3d lt_a, lt_b;
  double lt_r = 0;
  // Cam lesion.
  bool cam = false;
  double cam_top_deg = 0, cam_height = 0, cam_clock_deg = 45, cam_plateau_deg = 25,
         cam_falloff_deg = 25;
  static constexpr double kCamRise = 25.0;  // degrees over which the lesion rises below its top

  double head(const Vector3d& p) const { return p.norm() - R; }
  double neck(const Vector3d& p) const {
    const double t = p.dot(d);
    const double u = p.dot(neck_frame.up), v = p.dot(neck_frame.front);
    const double tc = std::max(t, 0.0);
    const double a = a0 + ka * tc, b = b0 + kb * tc;
    const double k0 = std::hypot(u / a, v / b);
    const double k1 = std::hypot(u / (a * a), v / (b * b));
    const double e = k1 > 1e-12 ? k0 * (k0 - 1.0) / k1 : -std::min(a, b);
    return std::max({e, 2.0 - t, t - t_end});
  }
  double shaft(const Vector3d& p) const {
    return sdf::round_cone(p, shaft_top, shaft_bottom, shaft_r_top, shaft_r_bottom);
  }
  double greater_trochanter(const Vector3d& p) const {
    return sdf::smooth_union(sdf::ellipsoid(p, gt_c, gt_frame, gt_r),
                             sdf::sphere(p, gt_tip, 7.5), 5.0);
  }
  double lesser_trochanter(const Vector3d& p) const {
    return sdf::round_cone(p, lt_a, lt_b, 8.0, lt_r);
  }
  double base(const Vector3d& p) const {
    double f = sdf::smooth_union(head(p), neck(p), 3.0);  // concave head–neck junction
    f = sdf::smooth_union(f, shaft(p), 10.0);
    f = sdf::smooth_union(f, greater_trochanter(p), 8.0);
    f = sdf::smooth_union(f, lesser_trochanter(p), 6.0);
    return f;
  }
  /// Outward displacement (mm) of the surface by the cam lesion at p.
  double cam_offset(const Vector3d& p) const {
    if (!cam) return 0.0;
    const double rho = p.norm();
    if (rho < 1e-9) return 0.0;
    const double theta = std::acos(std::clamp(p.dot(d) / rho, -1.0, 1.0)) / kDeg;
    if (theta >= cam_top_deg) return 0.0;
    const double rise = sdf::smoothstep((cam_top_deg - theta) / kCamRise);
    const double low = sdf::smoothstep((theta - 12.0) / 14.0);  // fades down the neck
    const double window = 1.0 - sdf::smoothstep((rho - (R + 7.0)) / 8.0);
    const double clock = neck_frame.clock_of(p);
    const double arc =
        sdf::plateau(sdf::wrap_deg(clock - cam_clock_deg), cam_plateau_deg, cam_falloff_deg);
    return cam_height * rise * low * window * arc;
  }
  double eval(const Vector3d& p) const { return base(p) - cam_offset(p); }

  std::uint8_t region(const Vector3d& p) const {
    const double rho = p.norm();
    const double theta = std::acos(std::clamp(p.dot(d) / std::max(rho, 1e-9), -1.0, 1.0)) / kDeg;
    const double junction_top = std::max(55.0, cam ? cam_top_deg : 0.0);
    if (theta > junction_top && std::abs(rho - R) < 0.3) return kHead;
    if (rho < R + 9.0 && theta > 18.0) return kHeadNeckJunction;
    const double candidates[4] = {std::abs(neck(p)), std::abs(greater_trochanter(p)),
                                  std::abs(lesser_trochanter(p)), std::abs(shaft(p))};
    const auto best = std::min_element(candidates, candidates + 4) - candidates;
    static constexpr FemurRegion names[4] = {kNeck, kGreaterTrochanter, kLesserTrochanter,
                                             kShaft};
    if (names[best] == kNeck && rho < R + 1.0) return kHead;
    return names[best];
  }
};

FemurModel make_femur(const HipPhantomParameters& prm) {
  FemurModel m;
  m.R = prm.head_radius_mm;
  const double s_scale = m.R / 24.0;
  const double beta = kShaftTiltDeg * kDeg;
  const Vector3d s(std::sin(beta), 0.0, std::cos(beta));  // shaft axis, pointing proximally
  // Neck axis d = (cos φ cos av, cos φ sin av, −sin φ): lateral, posterior (anteversion puts the
  // head anterior of the neck base) and inferior, with the 3-D angle between the neck (towards
  // the head, −d) and the shaft (distally, −s) equal to the neck–shaft angle.
  const double av = prm.femoral_anteversion_deg * kDeg;
  const double A = std::cos(av) * std::sin(beta), B = std::cos(beta);
  const double C = std::cos(prm.neck_shaft_angle_deg * kDeg);
  const double phi = std::acos(std::clamp(C / std::hypot(A, B), -1.0, 1.0)) - std::atan2(B, A);
  m.d = Vector3d(std::cos(phi) * std::cos(av), std::cos(phi) * std::sin(av), -std::sin(phi));
  m.neck_frame = anatomy::ClockFrame::make(m.d, Vector3d::UnitZ(), -Vector3d::UnitY());
  m.a0 = 0.58 * m.R;
  m.b0 = 0.50 * m.R;
  m.ka = 0.08;
  m.kb = 0.06;
  m.t_end = 48.0 * s_scale;
  // Shaft line through the knee centre (0, 0, −400) along s.
  auto shaft_point = [&](double z) {
    return Vector3d((z + kEpicondyleDepth) * std::tan(beta), 0.0, z);
  };
  m.shaft_r_bottom = 13.5 * s_scale;
  m.shaft_r_top = 17.0 * s_scale;
  m.shaft_top = shaft_point(-38.0 * s_scale);
  m.shaft_bottom = shaft_point(m.R - kFemurLength + m.shaft_r_bottom);
  // Greater trochanter: lateral, posterior and superior of the neck base.
  m.gt_c = shaft_point(-22.0 * s_scale) + Vector3d(12.0, 7.0, 0.0) * s_scale;
  m.gt_r = Vector3d(11.0, 15.0, 22.0) * s_scale;
  m.gt_tip = m.gt_c + Vector3d(-1.0, 3.0, 18.0) * s_scale;
  // Lesser trochanter: posteromedial, below the neck.
  m.lt_a = shaft_point(-72.0 * s_scale);
  m.lt_b = m.lt_a + Vector3d(-15.0, 11.0, 2.0) * s_scale;
  m.lt_r = 6.0 * s_scale;
  return m;
}

// ------------------------------------------------------------------------------------------
// Pelvis (left hemipelvis, pelvic frame, hip centre at the origin).
// ------------------------------------------------------------------------------------------

enum PelvisRegion : std::uint8_t { kAcetabulum, kRim, kIlium, kAiis, kIschium, kPubis };

/// Half the distance between the two hip centres: the pelvic midline is at x = −kMidline.
constexpr double kMidline = 86.0;
const Vector3d kAsisL(34.0, -53.0, 72.0);
const Vector3d kPtL(-66.0, -53.0, -22.0);

struct PelvisModel {
  double Ra = 27.0;
  Vector3d a;  // acetabular axis, out of the cup
  anatomy::ClockFrame cup_frame;
  double gamma0 = 80.0;          // rim coverage: angle from the cup pole (−a) to the rim
  double pincer_extra = 0.0;     // added coverage at the pincer clock
  double pincer_clock_deg = 45.0;
  static constexpr double kNotchDepth = 22.0, kMouthReach = 16.0, kAnteriorWall = 8.0;

  struct Tri {
    Vector3d a, b, c;
  };
  std::vector<Tri> blade;
  std::vector<Vector3d> crest;

  double coverage_deg(double clock_deg) const {
    double g = gamma0;
    g += pincer_extra * sdf::plateau(sdf::wrap_deg(clock_deg - pincer_clock_deg), 35.0, 40.0);
    g += kAnteriorWall * sdf::plateau(sdf::wrap_deg(clock_deg - 90.0), 30.0, 40.0);
    g -= kNotchDepth * sdf::plateau(sdf::wrap_deg(clock_deg - 180.0), 12.0, 18.0);  // notch
    return g;
  }
  /// Signed distance-like function of the mouth cone (negative inside the opening).
  double mouth_cone(const Vector3d& p) const {
    const double rho = p.norm();
    if (rho < 1e-9) return -1e-9;
    const double omega = std::acos(std::clamp(p.dot(a) / rho, -1.0, 1.0));
    const double beta = (180.0 - coverage_deg(cup_frame.clock_of(p))) * kDeg;
    return rho * std::sin(std::clamp(omega - beta, -0.5 * std::numbers::pi, 0.5 * std::numbers::pi));
  }
  double cavity(const Vector3d& p) const {
    const double rho = p.norm();
    const double mouth = std::max(mouth_cone(p), rho - (Ra + kMouthReach));
    return sdf::smooth_union(rho - Ra, mouth, 3.0);  // rounds the rim lip
  }
  double body(const Vector3d& p) const { return sdf::sphere(p, -6.0 * a, Ra + 8.0); }
  double ilium(const Vector3d& p) const {
    double f = std::numeric_limits<double>::infinity();
    for (const auto& t : blade) f = sdf::smooth_union(f, sdf::thick_triangle(p, t.a, t.b, t.c, 4.5), 4.0);
    for (std::size_t i = 0; i + 1 < crest.size(); ++i) {
      f = sdf::smooth_union(f, sdf::capsule(p, crest[i], crest[i + 1], 6.0), 4.0);
    }
    f = sdf::smooth_union(f, sdf::sphere(p, kAsisL + Vector3d(0, 7.0, 0), 7.0), 3.0);  // ASIS
    return f;
  }
  double aiis(const Vector3d& p) const {
    return sdf::round_cone(p, Vector3d(14.5, -21, 54), Vector3d(19, -30.5, 40.5), 6.0, 6.5);
  }
  double ischium(const Vector3d& p) const {
    double f = sdf::round_cone(p, Vector3d(-6, 22, -16), Vector3d(-12, 34, -56), 12.0, 12.0);
    f = sdf::smooth_union(f, sdf::sphere(p, Vector3d(-24, 40, -14), 5.0), 5.0);  // spine
    return f;
  }
  double pubis(const Vector3d& p) const {
    double f = sdf::round_cone(p, Vector3d(-14, -20, -14), Vector3d(-64, -41, -30), 11.0, 8.0);
    f = sdf::smooth_union(
        f, sdf::ellipsoid(p, Vector3d(-77, -40, -34), Eigen::Matrix3d::Identity(),
                          Vector3d(9, 9, 17)),
        5.0);
    f = sdf::smooth_union(f, sdf::sphere(p, kPtL + Vector3d(0, 5.0, 0), 5.0), 3.0);  // tubercle
    f = sdf::smooth_union(f, sdf::round_cone(p, Vector3d(-70, -32, -50), Vector3d(-14, 32, -62), 7.0, 9.0), 5.0);
    return f;
  }
  double parts(const Vector3d& p) const {
    double f = body(p);
    f = sdf::smooth_union(f, ilium(p), 8.0);
    f = sdf::smooth_union(f, aiis(p), 5.0);
    f = sdf::smooth_union(f, ischium(p), 7.0);
    f = sdf::smooth_union(f, pubis(p), 7.0);
    return f;
  }
  double eval(const Vector3d& p) const { return sdf::smooth_difference(parts(p), cavity(p), 1.5); }

  std::uint8_t region(const Vector3d& p) const {
    const double rho = p.norm();
    const double cone = mouth_cone(p);
    // The lunate surface: on the cup sphere and clear of the rim's rounding (cone > 3.5 mm).
    if (std::abs(rho - Ra) < 0.3 && cone > 3.5) return kAcetabulum;
    if (rho < Ra + kMouthReach + 1.0 && (std::abs(cone) < 4.0 || std::abs(rho - Ra) < 0.75)) {
      return kRim;
    }
    const double c[4] = {ilium(p), aiis(p), ischium(p), pubis(p)};
    static constexpr PelvisRegion names[4] = {kIlium, kAiis, kIschium, kPubis};
    return names[std::min_element(c, c + 4) - c];
  }
};

PelvisModel make_pelvis(const HipPhantomParameters& prm) {
  PelvisModel m;
  m.Ra = prm.head_radius_mm + prm.joint_space_mm;
  // Radiographic inclination RI and anteversion RA (Murray 1993): the opening axis is lateral,
  // anterior (−Y) and inferior.
  const double ri = prm.acetabular_inclination_deg * kDeg;
  const double ra = prm.acetabular_anteversion_deg * kDeg;
  m.a = Vector3d(std::sin(ri) * std::cos(ra), -std::sin(ra), -std::cos(ri) * std::cos(ra));
  m.cup_frame = anatomy::ClockFrame::make(m.a, Vector3d::UnitZ(), -Vector3d::UnitY());
  m.pincer_clock_deg = prm.pincer_clock_h * 30.0;
  // Supra-acetabular ilium: lateral above the rim (the gluteal surface), where the greater
  // trochanter meets it in abduction.
  const Vector3d q0(8, -14, 30), q1(6, 10, 30);
  const Vector3d b0(22, -20, 44), b1(20, 6, 42), b2(-8, 32, 30);
  const Vector3d c0(32, -38, 76), c1(40, -12, 98), c2(22, 25, 108), c3(-12, 55, 100),
      c4(-40, 78, 70), piis(-38, 72, 42);
  m.blade = {{q0, b0, b1}, {q0, b1, q1}, {q1, b1, b2}, {b0, c0, c1}, {b0, c1, b1}, {b1, c1, c2}, {b1, c2, b2},
             {b2, c2, c3}, {b2, c3, c4}, {b2, c4, piis}};
  m.crest = {kAsisL + Vector3d(-2, 12, 6), c1, c2, c3, c4};
  return m;
}

// ------------------------------------------------------------------------------------------
// Measurements on the implicit shapes (calibration) and meshing.
// ------------------------------------------------------------------------------------------

/// Distance from the origin along `dir` to the first zero of f (inside at the start).
template <class F>
std::optional<double> first_exit(const F& f, const Vector3d& dir, double start, double stop) {
  double r0 = start;
  if (f(r0 * dir) >= 0.0) return std::nullopt;
  for (double r = start + 0.25; r <= stop; r += 0.25) {
    if (f(r * dir) >= 0.0) {
      double lo = r0, hi = r;
      for (int i = 0; i < 30; ++i) {
        const double mid = 0.5 * (lo + hi);
        (f(mid * dir) >= 0.0 ? hi : lo) = mid;
      }
      return 0.5 * (lo + hi);
    }
    r0 = r;
  }
  return std::nullopt;
}

double implicit_alpha(const FemurModel& femur, double clock_deg, double tolerance) {
  anatomy::AlphaAngleOptions o;
  o.tolerance_mm = tolerance;
  const Vector3d hand = femur.neck_frame.hand(clock_deg);
  auto f = [&](const Vector3d& p) { return femur.eval(p); };
  return anatomy::alpha_from_profile(
      [&](double theta) {
        const Vector3d dir = std::cos(theta) * femur.d + std::sin(theta) * hand;
        return first_exit(f, dir, 0.5 * femur.R, 4.0 * femur.R);
      },
      femur.R, o);
}

/// Lateral centre-edge angle (Wiberg) on the coronal plane through the hip centre: the largest
/// angle ψ from +Z towards lateral (+X) whose ray from the centre still meets acetabular bone
/// within `band` mm beyond the cup radius. `hits(ψ)` says whether it does.
template <class Hits>
double centre_edge_from_rays(const Hits& hits) {
  double previous = 0.0;
  if (!hits(previous)) return 0.0;
  for (double psi = 0.25; psi <= 90.0; psi += 0.25) {
    if (!hits(psi)) {
      double lo = previous, hi = psi;
      for (int i = 0; i < 20 && hi - lo > 0.005; ++i) {
        const double mid = 0.5 * (lo + hi);
        (hits(mid) ? lo : hi) = mid;
      }
      return 0.5 * (lo + hi);
    }
    previous = psi;
  }
  return 90.0;
}

constexpr double kCeBand = 8.0;

double implicit_ce(const PelvisModel& pelvis) {
  return centre_edge_from_rays([&](double psi) {
    const Vector3d dir(std::sin(psi * kDeg), 0.0, std::cos(psi * kDeg));
    for (double r = pelvis.Ra - 0.5; r <= pelvis.Ra + kCeBand; r += 0.1) {
      if (pelvis.eval(r * dir) < 0.0) return true;
    }
    return false;
  });
}

/// Meshes the implicit shape f: level set at `voxel`, volumeToMesh, then every vertex projected
/// onto f's zero set by Newton steps along the numerical gradient (step ≤ 0.3 voxel). The
/// dual-contouring vertices of a coarse grid sit up to ~0.1 voxel off a curved surface; after the
/// projection the head and cup vertices lie on their spheres to ~1e-4 mm, so the joint space and
/// the landmarks are exact whatever the resolution. Each vertex is independent: deterministic.
template <class F>
mesh::TriangleMesh mesh_implicit(const F& f, const mesh::Box3& box, double voxel, double lipschitz,
                                 bool project = true) {
  mesh::LevelSetOptions o;
  o.voxel_size_mm = voxel;
  o.half_width_voxels = 2.0;
  const mesh::LevelSet ls =
      mesh::level_set_from_implicit([&](const Vector3d& p) { return f(p); }, box, o, lipschitz);
  mesh::TriangleMesh m = mesh::level_set_to_mesh(ls);
  if (!project) return m;
  const double e = 1e-4;
  const double max_step = 0.3 * voxel;
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, m.vertices.size(), 256),
                    [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      const Vector3d start = m.vertices[i];
      Vector3d p = start;
      double fp = f(p);
      for (int it = 0; it < 4 && std::abs(fp) > 1e-7; ++it) {
        const Vector3d g((f(p + Vector3d(e, 0, 0)) - f(p - Vector3d(e, 0, 0))) / (2 * e),
                         (f(p + Vector3d(0, e, 0)) - f(p - Vector3d(0, e, 0))) / (2 * e),
                         (f(p + Vector3d(0, 0, e)) - f(p - Vector3d(0, 0, e))) / (2 * e));
        const double g2 = g.squaredNorm();
        if (g2 < 1e-12) break;
        const Vector3d q = p - fp * g / g2;
        if ((q - start).norm() > max_step) break;
        const double fq = f(q);
        if (std::abs(fq) >= std::abs(fp)) break;
        p = q;
        fp = fq;
      }
      m.vertices[i] = p;
    }
  });
  return m;
}

/// Voxel size for a target facet count: facets scale as 1/voxel², measured at a coarse voxel.
template <class F>
double choose_voxel(const F& f, const mesh::Box3& box, std::size_t target, double lipschitz) {
  const double coarse = 2.5;
  const auto n0 =
      static_cast<double>(mesh_implicit(f, box, coarse, lipschitz, false).triangle_count());
  return coarse * std::sqrt(n0 / static_cast<double>(target));
}

mesh::Box3 femur_box(const HipPhantomParameters& p) {
  const double s = p.head_radius_mm / 24.0;
  mesh::Box3 b;
  b.min = Vector3d(-35.0 * s, -40.0 * s, p.head_radius_mm - kFemurLength - 6.0);
  b.max = Vector3d(85.0 * s, 45.0 * s, 40.0 * s);
  return b;
}

mesh::Box3 pelvis_box() {
  mesh::Box3 b;
  b.min = Vector3d(-100, -75, -90);
  b.max = Vector3d(60, 100, 125);
  return b;
}

void add_landmarks(HipPhantom& ph) {
  // Left hip; the right ones are mirrored in make_hip_phantom.
  auto& L = ph.landmarks;
  L.add("ASIS_L", kAsisL);
  L.add("ASIS_R", Vector3d(-2.0 * kMidline - kAsisL.x(), kAsisL.y(), kAsisL.z()));
  L.add("PT_L", kPtL);
  L.add("PT_R", Vector3d(-2.0 * kMidline - kPtL.x(), kPtL.y(), kPtL.z()));
  L.add("HC", Vector3d::Zero());
  L.add("FHC", Vector3d::Zero());
  L.add("FE_MED", Vector3d(-kEpicondyleHalfWidth, 0.0, -kEpicondyleDepth));
  L.add("FE_LAT", Vector3d(kEpicondyleHalfWidth, 0.0, -kEpicondyleDepth));
}

template <class Model>
std::vector<std::uint8_t> label(const mesh::TriangleMesh& m, const Model& model) {
  std::vector<std::uint8_t> out(m.triangle_count());
  for (std::size_t t = 0; t < m.triangle_count(); ++t) {
    out[t] = model.region((m.corner(t, 0) + m.corner(t, 1) + m.corner(t, 2)) / 3.0);
  }
  return out;
}

double default_cam_height(double alpha) { return std::clamp(1.5 + 0.11 * (alpha - 42.0), 1.5, 6.5); }

}  // namespace

// ------------------------------------------------------------------------------------------

double measure_ce_angle(const mesh::TriangleMesh& pelvis, const Vector3d& hip_centre,
                        const Vector3d& superior, const Vector3d& lateral, double cup_radius_mm) {
  const Vector3d up = superior.normalized();
  const Vector3d side = (lateral - lateral.dot(up) * up).normalized();
  const mesh::PlaneSection s =
      mesh::section_mesh(pelvis, hip_centre, up, side, 3.0 * cup_radius_mm);
  return centre_edge_from_rays([&](double psi) {
    // A ray that starts in the cup enters bone at the cup surface (≈ the cup radius); one past
    // the lateral edge meets nothing within the band.
    for (double r : s.ray_crossings(psi * kDeg)) {
      if (r >= cup_radius_mm - 0.5 && r <= cup_radius_mm + kCeBand) return true;
    }
    return false;
  });
}

const char* to_string(HipVariant v) {
  switch (v) {
    case HipVariant::kHealthy: return "healthy";
    case HipVariant::kCam: return "cam";
    case HipVariant::kPincer: return "pincer";
    case HipVariant::kMixed: return "mixed";
  }
  return "?";
}

HipVariant parse_hip_variant(const std::string& text, const std::string& source) {
  if (text == "healthy") return HipVariant::kHealthy;
  if (text == "cam") return HipVariant::kCam;
  if (text == "pincer") return HipVariant::kPincer;
  if (text == "mixed") return HipVariant::kMixed;
  throw InputError(source, "variant must be healthy, cam, pincer or mixed, not '" + text + "'");
}

double parse_clock(const std::string& text, const std::string& source) {
  int h = 0, m = 0;
  char colon = 0;
  std::istringstream in(text);
  in >> h;
  bool ok = !in.fail();
  if (ok && in.peek() == ':') {
    in >> colon >> m;
    ok = !in.fail();
  }
  std::string rest;
  in >> rest;
  if (!ok || !rest.empty() || h < 0 || h > 12 || m < 0 || m >= 60) {
    throw InputError(source, "clock position must look like 1:30 (hours 0–12, minutes 0–59), not '" +
                                 text + "'");
  }
  return std::fmod(h + m / 60.0, 12.0);
}

std::string format_clock(double hours) {
  double h = std::fmod(hours, 12.0);
  if (h < 0) h += 12.0;
  int minutes = static_cast<int>(std::lround(h * 60.0)) % 720;
  int hh = minutes / 60, mm = minutes % 60;
  if (hh == 0) hh = 12;
  char buf[16];
  std::snprintf(buf, sizeof buf, "%d:%02d", hh, mm);
  return buf;
}

void HipPhantomParameters::validate() const {
  auto check = [](bool ok, const std::string& what) {
    if (!ok) throw InputError("phantom hip", what);
  };
  check(head_radius_mm >= 18.0 && head_radius_mm <= 30.0, "head radius must be 18–30 mm");
  check(neck_shaft_angle_deg >= 115.0 && neck_shaft_angle_deg <= 145.0,
        "neck-shaft angle must be 115–145 degrees");
  check(femoral_anteversion_deg >= -10.0 && femoral_anteversion_deg <= 35.0,
        "femoral anteversion must be -10–35 degrees");
  check(joint_space_mm >= 0.5 && joint_space_mm <= 6.0, "joint space must be 0.5–6 mm");
  check(acetabular_inclination_deg >= 30.0 && acetabular_inclination_deg <= 60.0,
        "acetabular inclination must be 30–60 degrees");
  check(acetabular_anteversion_deg >= 0.0 && acetabular_anteversion_deg <= 35.0,
        "acetabular anteversion must be 0–35 degrees");
  if (ce_angle_deg) check(*ce_angle_deg >= 15.0 && *ce_angle_deg <= 50.0, "CE angle must be 15–50 degrees");
  if (alpha_deg) {
    check(has_cam(), "--alpha-deg needs a cam or mixed variant");
    check(*alpha_deg >= 40.0 && *alpha_deg <= 90.0, "alpha angle must be 40–90 degrees");
  }
  if (cam_height_mm) check(*cam_height_mm >= 0.5 && *cam_height_mm <= 8.0, "cam height must be 0.5–8 mm");
  check(cam_arc_deg >= 30.0 && cam_arc_deg <= 180.0, "cam arc must be 30–180 degrees");
  check(femur_facets >= 2000 && femur_facets <= 2000000, "femur facets must be 2000–2000000");
  check(pelvis_facets >= 2000 && pelvis_facets <= 2000000, "pelvis facets must be 2000–2000000");
  check(alpha_tolerance_mm > 0.0 && alpha_tolerance_mm <= 2.0, "alpha tolerance must be in (0, 2] mm");
}

double HipPhantomParameters::effective_alpha_deg() const {
  return has_cam() ? alpha_deg.value_or(70.0) : 0.0;
}
double HipPhantomParameters::effective_ce_deg() const {
  return ce_angle_deg.value_or(has_pincer() ? 40.0 : 30.0);
}

const std::vector<std::string>& pelvis_region_names() {
  static const std::vector<std::string> names{"acetabulum", "rim", "ilium", "aiis", "ischium",
                                              "pubis"};
  return names;
}
const std::vector<std::string>& femur_region_names() {
  static const std::vector<std::string> names{"head", "head_neck_junction", "neck",
                                              "greater_trochanter", "lesser_trochanter", "shaft"};
  return names;
}

mesh::TriangleMesh mirror_x(const mesh::TriangleMesh& in) {
  mesh::TriangleMesh out = in;
  for (auto& v : out.vertices) v.x() = -v.x();
  for (auto& t : out.triangles) std::swap(t[1], t[2]);
  return out;
}

HipPhantomParameters low_resolution(HipPhantomParameters p, std::size_t facets) {
  p.femur_facets = facets;
  p.pelvis_facets = facets;
  return p;
}

HipPhantom make_hip_phantom(const HipPhantomParameters& prm, PhantomBones bones) {
  prm.validate();
  HipPhantom ph;
  ph.parameters = prm;
  HipPhantomTruth& truth = ph.truth;
  const bool with_pelvis = bones == PhantomBones::kBoth;

  // ---- pelvis: calibrate the rim coverage on the implicit shape so that the CE angle is the
  // requested one, first the healthy rim, then the pincer over-coverage.
  PelvisModel pelvis = make_pelvis(prm);
  auto bisect = [](auto&& measure, double lo, double hi, double target,
                   std::vector<CalibrationStep>& log) {
    for (int i = 0; i < 18; ++i) {
      const double mid = 0.5 * (lo + hi);
      const double m = measure(mid);
      log.push_back({"implicit", mid, m});
      (m < target ? lo : hi) = mid;
    }
    return 0.5 * (lo + hi);
  };
  if (with_pelvis) {
    const double ce_healthy = prm.has_pincer() ? 30.0 : prm.effective_ce_deg();
    pelvis.gamma0 = bisect(
        [&](double g) {
          pelvis.gamma0 = g;
          return implicit_ce(pelvis);
        },
        55.0, 110.0, ce_healthy, truth.rim_calibration);
    if (prm.has_pincer()) {
      pelvis.pincer_extra = bisect(
          [&](double x) {
            pelvis.pincer_extra = x;
            return implicit_ce(pelvis);
          },
          0.0, 45.0, prm.effective_ce_deg(), truth.rim_calibration);
    }
    const mesh::Box3 pbox = pelvis_box();
    auto pelvis_f = [&](const Vector3d& p) { return pelvis.eval(p); };
    truth.pelvis_voxel_mm = choose_voxel(pelvis_f, pbox, prm.pelvis_facets, 1.5);
    ph.pelvis = mesh_implicit(pelvis_f, pbox, truth.pelvis_voxel_mm, 1.5);
    truth.ce_angle_deg = measure_ce_angle(ph.pelvis, Vector3d::Zero(), Vector3d::UnitZ(), Vector3d::UnitX(), pelvis.Ra);
    double& rim_parameter = prm.has_pincer() ? pelvis.pincer_extra : pelvis.gamma0;
    truth.rim_calibration.push_back({"mesh", rim_parameter, truth.ce_angle_deg});
    // The mesh measurement is the one users repeat: correct on it (dCE/dcoverage ≈ 1).
    for (int i = 0; i < 2 && std::abs(truth.ce_angle_deg - prm.effective_ce_deg()) > 0.5; ++i) {
      rim_parameter += prm.effective_ce_deg() - truth.ce_angle_deg;
      ph.pelvis = mesh_implicit(pelvis_f, pbox, truth.pelvis_voxel_mm, 1.5);
      truth.ce_angle_deg = measure_ce_angle(ph.pelvis, Vector3d::Zero(), Vector3d::UnitZ(),
                                            Vector3d::UnitX(), pelvis.Ra);
      truth.rim_calibration.push_back({"mesh", rim_parameter, truth.ce_angle_deg});
    }
  }

  // ---- femur: calibrate the cam lesion's top angle on the implicit shape, then check on the
  // mesh with the full alpha-angle measurement and correct (secant steps) if needed.
  FemurModel femur = make_femur(prm);
  const mesh::Box3 fbox = femur_box(prm);
  auto femur_f = [&](const Vector3d& p) { return femur.eval(p); };
  const double lipschitz_femur = 2.0;  // the cam offset steepens the field a little
  truth.femur_voxel_mm = choose_voxel(femur_f, fbox, prm.femur_facets, lipschitz_femur);
  const Vector3d fe_mid(0.0, 0.0, -kEpicondyleDepth);
  anatomy::AlphaAngleOptions ao;
  ao.tolerance_mm = prm.alpha_tolerance_mm;
  ao.source = "phantom femur";
  auto measure_mesh = [&](const mesh::TriangleMesh& m) {
    return anatomy::measure_alpha_angle(m, Vector3d::Zero(), (Vector3d::Zero() - fe_mid).normalized(),
                                        -Vector3d::UnitY(), ao);
  };
  if (prm.has_cam()) {
    femur.cam = true;
    const double target = prm.effective_alpha_deg();
    femur.cam_height = prm.cam_height_mm.value_or(default_cam_height(target));
    femur.cam_clock_deg = prm.cam_clock_h * 30.0;
    femur.cam_plateau_deg = 0.25 * prm.cam_arc_deg;
    femur.cam_falloff_deg = 0.25 * prm.cam_arc_deg;
    femur.cam_top_deg = bisect(
        [&](double top) {
          femur.cam_top_deg = top;
          return implicit_alpha(femur, femur.cam_clock_deg, prm.alpha_tolerance_mm);
        },
        target - 15.0, target + 35.0, target, truth.cam_calibration);
  }
  ph.femur = mesh_implicit(femur_f, fbox, truth.femur_voxel_mm, lipschitz_femur);
  anatomy::AlphaAngleResult alpha = measure_mesh(ph.femur);
  if (prm.has_cam()) {
    truth.cam_calibration.push_back({"mesh", femur.cam_top_deg, alpha.max_alpha_deg});
    const double target = prm.effective_alpha_deg();
    // dα/d(top) ≈ 1 (the threshold crossing moves with the lesion's top): secant from there.
    double slope = 1.0, previous_top = femur.cam_top_deg, previous = alpha.max_alpha_deg;
    for (int i = 0; i < 3 && std::abs(alpha.max_alpha_deg - target) > 0.5; ++i) {
      femur.cam_top_deg += (target - alpha.max_alpha_deg) / slope;
      ph.femur = mesh_implicit(femur_f, fbox, truth.femur_voxel_mm, lipschitz_femur);
      alpha = measure_mesh(ph.femur);
      truth.cam_calibration.push_back({"mesh", femur.cam_top_deg, alpha.max_alpha_deg});
      const double dt = femur.cam_top_deg - previous_top;
      if (std::abs(dt) > 1e-6) slope = std::clamp((alpha.max_alpha_deg - previous) / dt, 0.3, 3.0);
      previous_top = femur.cam_top_deg;
      previous = alpha.max_alpha_deg;
    }
    truth.cam_top_deg = femur.cam_top_deg;
    truth.cam_height_mm = femur.cam_height;
  }
  for (int h = 0; h < 12; ++h) truth.alpha_by_clock_deg[static_cast<std::size_t>(h)] = alpha.clocks[static_cast<std::size_t>(h)].alpha_deg;
  truth.alpha_max_deg = alpha.max_alpha_deg;
  truth.alpha_max_clock_h = alpha.max_clock_h;

  truth.head_centre_mm = Vector3d::Zero();
  truth.head_radius_mm = femur.R;
  truth.acetabulum_centre_mm = Vector3d::Zero();
  truth.acetabulum_radius_mm = pelvis.Ra;
  truth.neck_axis = femur.d;
  truth.acetabular_axis = pelvis.a;
  truth.rim_coverage_deg = with_pelvis ? pelvis.gamma0 : 0.0;
  truth.pincer_extra_coverage_deg = with_pelvis ? pelvis.pincer_extra : 0.0;

  ph.pelvis_regions = label(ph.pelvis, pelvis);
  ph.femur_regions = label(ph.femur, femur);
  add_landmarks(ph);

  if (prm.side == anatomy::Side::right) {
    // Exact mirror through the sagittal plane x = 0: positions negate x (exact in floating
    // point), winding reverses; the meshes' canonical order is kept so regions still line up.
    ph.pelvis = mirror_x(ph.pelvis);
    ph.femur = mirror_x(ph.femur);
    anatomy::Landmarks mirrored;
    for (const auto& l : ph.landmarks.all()) {
      std::string name = l.name;
      if (name.size() > 2 && name.ends_with("_L")) name.back() = 'R';
      else if (name.size() > 2 && name.ends_with("_R")) name.back() = 'L';
      mirrored.add(name, Vector3d(-l.position_mm.x(), l.position_mm.y(), l.position_mm.z()));
    }
    // Keep the conventional order ASIS_L, ASIS_R, PT_L, PT_R, …
    anatomy::Landmarks ordered;
    for (const char* n : {"ASIS_L", "ASIS_R", "PT_L", "PT_R", "HC", "FHC", "FE_MED", "FE_LAT"}) {
      ordered.add(n, mirrored.at(n));
    }
    ph.landmarks = ordered;
    auto mirror = [](Vector3d v) {
      v.x() = -v.x();
      return v;
    };
    truth.neck_axis = mirror(truth.neck_axis);
    truth.acetabular_axis = mirror(truth.acetabular_axis);
  }
  ph.landmarks.set_source("phantom landmarks");
  const double mirror_sign = prm.side == anatomy::Side::right ? -1.0 : 1.0;
  if (with_pelvis) {
    ph.pelvis_field = [pelvis, mirror_sign](const Vector3d& p) {
      return pelvis.eval(Vector3d(mirror_sign * p.x(), p.y(), p.z()));
    };
  }
  ph.femur_field = [femur, mirror_sign](const Vector3d& p) {
    return femur.eval(Vector3d(mirror_sign * p.x(), p.y(), p.z()));
  };
  return ph;
}

namespace {
nlohmann::json vec(const Vector3d& v) { return {v.x(), v.y(), v.z()}; }
}  // namespace

nlohmann::json describe_parameters(const HipPhantomParameters& p) {
  nlohmann::json j;
  j["side"] = anatomy::to_string(p.side);
  j["variant"] = to_string(p.variant);
  j["head_radius_mm"] = p.head_radius_mm;
  j["neck_shaft_angle_deg"] = p.neck_shaft_angle_deg;
  j["femoral_anteversion_deg"] = p.femoral_anteversion_deg;
  j["joint_space_mm"] = p.joint_space_mm;
  j["acetabular_inclination_deg"] = p.acetabular_inclination_deg;
  j["acetabular_anteversion_deg"] = p.acetabular_anteversion_deg;
  j["ce_angle_deg"] = p.effective_ce_deg();
  if (p.has_cam()) {
    j["alpha_deg"] = p.effective_alpha_deg();
    j["cam_clock"] = format_clock(p.cam_clock_h);
    j["cam_arc_deg"] = p.cam_arc_deg;
    j["cam_height_mm"] = p.cam_height_mm.value_or(default_cam_height(p.effective_alpha_deg()));
  }
  if (p.has_pincer()) j["pincer_clock"] = format_clock(p.pincer_clock_h);
  j["femur_facets"] = p.femur_facets;
  j["pelvis_facets"] = p.pelvis_facets;
  j["alpha_tolerance_mm"] = p.alpha_tolerance_mm;
  j["seed"] = p.seed;
  return j;
}

nlohmann::json describe_truth(const HipPhantom& ph) {
  const HipPhantomTruth& t = ph.truth;
  nlohmann::json j;
  j["frame"] = "pelvic frame of the dissertation (Fig. 5-10), femur in the neutral pose; x lateral "
               "for a left hip (right hip: mirror image, x medial)";
  j["head_centre_mm"] = vec(t.head_centre_mm);
  j["head_radius_mm"] = t.head_radius_mm;
  j["acetabulum_centre_mm"] = vec(t.acetabulum_centre_mm);
  j["acetabulum_radius_mm"] = t.acetabulum_radius_mm;
  j["joint_space_mm"] = t.acetabulum_radius_mm - t.head_radius_mm;
  j["neck_axis"] = vec(t.neck_axis);
  j["acetabular_axis"] = vec(t.acetabular_axis);
  nlohmann::json clocks = nlohmann::json::array();
  for (int h = 0; h < 12; ++h) {
    const double a = t.alpha_by_clock_deg[static_cast<std::size_t>(h)];
    clocks.push_back({{"clock", format_clock(h)}, {"alpha_deg", std::isfinite(a) ? nlohmann::json(a) : nlohmann::json()}});
  }
  j["alpha_measured"] = {{"per_clock", clocks},
                         {"max_deg", t.alpha_max_deg},
                         {"max_clock", format_clock(t.alpha_max_clock_h)},
                         {"method", "anatomy::measure_alpha_angle on femur.stl"}};
  j["ce_angle_measured_deg"] = t.ce_angle_deg;
  auto steps = [](const std::vector<CalibrationStep>& v) {
    nlohmann::json a = nlohmann::json::array();
    for (const auto& s : v) a.push_back({{"stage", s.stage}, {"parameter", s.parameter}, {"measured_deg", s.measured_deg}});
    return a;
  };
  j["rim"] = {{"coverage_deg", t.rim_coverage_deg},
              {"pincer_extra_coverage_deg", t.pincer_extra_coverage_deg},
              {"calibration", steps(t.rim_calibration)}};
  if (ph.parameters.has_cam()) {
    j["cam"] = {{"top_deg", t.cam_top_deg},
                {"height_mm", t.cam_height_mm},
                {"calibration", steps(t.cam_calibration)}};
  }
  j["femur"] = {{"facets", ph.femur.triangle_count()}, {"vertices", ph.femur.vertex_count()},
                {"voxel_mm", t.femur_voxel_mm}};
  j["pelvis"] = {{"facets", ph.pelvis.triangle_count()}, {"vertices", ph.pelvis.vertex_count()},
                 {"voxel_mm", t.pelvis_voxel_mm}};
  auto counts = [](const std::vector<std::uint8_t>& labels, const std::vector<std::string>& names) {
    nlohmann::json c = nlohmann::json::object();
    std::vector<std::size_t> n(names.size(), 0);
    for (auto l : labels) ++n[l];
    for (std::size_t i = 0; i < names.size(); ++i) c[names[i]] = n[i];
    return c;
  };
  j["regions"] = {{"pelvis", counts(ph.pelvis_regions, pelvis_region_names())},
                  {"femur", counts(ph.femur_regions, femur_region_names())}};
  return j;
}

namespace {
void write_regions(const std::filesystem::path& path, const std::vector<std::uint8_t>& labels,
                   const std::vector<std::string>& names) {
  std::string text = "triangle,region\n";
  text.reserve(labels.size() * 16);
  for (std::size_t t = 0; t < labels.size(); ++t) {
    text += std::to_string(t);
    text += ',';
    text += names[labels[t]];
    text += '\n';
  }
  write_text_atomically(path, text);
}
}  // namespace

void write_hip_phantom(const HipPhantom& ph, const std::filesystem::path& dir) {
  mesh::write_mesh(dir / "pelvis.stl", ph.pelvis);
  mesh::write_mesh(dir / "femur.stl", ph.femur);
  anatomy::write_markups_json(dir / "landmarks.mrk.json", ph.landmarks);
  anatomy::write_landmarks_csv(dir / "landmarks.csv", ph.landmarks);
  write_regions(dir / "pelvis_regions.csv", ph.pelvis_regions, pelvis_region_names());
  write_regions(dir / "femur_regions.csv", ph.femur_regions, femur_region_names());
  nlohmann::json doc = make_output_document("orthosim.phantom.hip/1");
  doc["seed"] = ph.parameters.seed;
  doc["parameters"] = describe_parameters(ph.parameters);
  doc["truth"] = describe_truth(ph);
  doc["files"] = {{"pelvis", "pelvis.stl"},
                  {"femur", "femur.stl"},
                  {"landmarks", "landmarks.mrk.json"},
                  {"landmarks_csv", "landmarks.csv"},
                  {"pelvis_regions", "pelvis_regions.csv"},
                  {"femur_regions", "femur_regions.csv"}};
  doc["region_names"] = {{"pelvis", pelvis_region_names()}, {"femur", femur_region_names()}};
  write_json_atomically(dir / "phantom.json", doc);
}

}  // namespace orthosim::phantom
