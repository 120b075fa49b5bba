// The alpha angle (anatomy/alpha_angle.hpp) against ground truth: analytic radial profiles for
// the exit rule; the cam and healthy phantoms (designed alphas); the healthy phantom with a
// known bump or a known relief on its head, which must not end the walk; invariance under rigid
// transforms and mirroring; and the real femurs of ../shared/data/real, each of which gave 150°
// (the start of the old scan) before the exit criterion accounted for a real head's relief.
#include "orthosim/anatomy/alpha_angle.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <map>
#include <numbers>

#include <Eigen/Geometry>

#include "orthosim/anatomy/landmarks.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/mesh/io.hpp"
#include "orthosim/mesh/plane_section.hpp"
#include "orthosim/phantom/hip_phantom.hpp"
#include "support/input_error.hpp"

namespace orthosim::anatomy::test_alpha_angle {
namespace {

using Eigen::Vector3d;
constexpr double kPi = std::numbers::pi;
constexpr double kRad = kPi / 180.0;

bool has_warning(const AlphaAngleResult& r, const std::string& text) {
  return std::any_of(r.warnings.begin(), r.warnings.end(),
                     [&](const std::string& w) { return w.find(text) != std::string::npos; });
}

// ---- the exit rule on analytic profiles (θ in radians, distances in mm, radius 24).

using Profile = std::function<std::optional<double>(double)>;

TEST(AlphaProfile, ARampLeavesTheCircleWhereItCrossesTheThreshold) {
  AlphaAngleOptions o;
  // r = R above 60°, then rising 0.1 mm per degree: radius + 0.5 at 55°.
  const Profile ramp = [](double t) { return 24.0 + std::max(0.0, 0.1 * (60.0 - t / kRad)); };
  const ProfileExit e = profile_exit(ramp, 24.0, 0.5, o);
  EXPECT_NEAR(e.alpha_deg, 55.0, 0.01);
  EXPECT_FALSE(e.outside_at_start);
  EXPECT_FALSE(e.returns_inside);
  EXPECT_EQ(e.ignored_exceedances, 0);
  // ±0.25 mm moves A by ∓2.5° on this slope.
  EXPECT_NEAR(e.threshold_sensitivity_deg, 2.5, 0.25);
  EXPECT_NEAR(profile_exit(ramp, 24.0, 1.0, o).alpha_deg, 50.0, 0.01);
  // alpha_from_profile: the given tolerance, else the floor.
  EXPECT_NEAR(alpha_from_profile(ramp, 24.0, o), 55.0, 0.01);
  o.tolerance_mm = 1.5;
  EXPECT_NEAR(alpha_from_profile(ramp, 24.0, o), 45.0, 0.01);
}

TEST(AlphaProfile, ReliefThatComesBackIsIgnoredALesionIsNot) {
  const AlphaAngleOptions o;
  auto with_bump = [](double height, double centre_deg, double width_deg) -> Profile {
    return [=](double t) {
      const double deg = t / kRad;
      return 24.0 + std::max(0.0, 0.1 * (45.0 - deg)) +
             height * std::exp(-std::pow((deg - centre_deg) / width_deg, 2));
    };
  };
  // A 1 mm swell of the head around 80° crosses radius + 0.5 mm for ~10° and comes back: relief.
  const ProfileExit relief = profile_exit(with_bump(1.0, 80.0, 6.0), 24.0, 0.5, o);
  EXPECT_NEAR(relief.alpha_deg, 40.0, 0.05);
  EXPECT_EQ(relief.ignored_exceedances, 1);
  EXPECT_NEAR(relief.ignored_max_mm, 1.0, 0.01);
  // A 3 mm lesion with a waist behind it is where the contour first leaves the circle (Nötzli).
  const ProfileExit lesion = profile_exit(with_bump(3.0, 80.0, 6.0), 24.0, 0.5, o);
  EXPECT_NEAR(lesion.alpha_deg, 80.0 + 6.0 * std::sqrt(std::log(3.0 / 0.5)), 0.05);
  EXPECT_TRUE(lesion.returns_inside);
  EXPECT_EQ(lesion.ignored_exceedances, 0);
  // A 5 mm spike narrower than the minimum arc is a facet artefact, not a lesion.
  const ProfileExit spike = profile_exit(with_bump(5.0, 80.0, 1.0), 24.0, 0.5, o);
  EXPECT_NEAR(spike.alpha_deg, 40.0, 0.05);
  EXPECT_EQ(spike.ignored_exceedances, 1);
  // Without the rule (any exceedance counts) the swell would end the walk.
  AlphaAngleOptions plain;
  plain.min_lesion_height_mm = 0.0;
  plain.min_exceedance_arc_deg = 0.0;
  EXPECT_GT(profile_exit(with_bump(1.0, 80.0, 6.0), 24.0, 0.5, plain).alpha_deg, 84.0);
}

TEST(AlphaProfile, OutsideFromTheStartNeverOutsideAndNoContour) {
  const AlphaAngleOptions o;
  const ProfileExit outside = profile_exit([](double) { return 27.0; }, 24.0, 0.5, o);
  EXPECT_TRUE(outside.outside_at_start);
  EXPECT_DOUBLE_EQ(outside.alpha_deg, o.theta_start_deg);
  const ProfileExit inside = profile_exit([](double) { return 24.0; }, 24.0, 0.5, o);
  EXPECT_TRUE(std::isnan(inside.alpha_deg));
  // No contour within reach (the ray runs down the neck inside bone) counts as far outside.
  const ProfileExit open = profile_exit(
      [](double t) -> std::optional<double> {
        if (t < 40.0 * kRad) return std::nullopt;
        return 24.0;
      },
      24.0, 0.5, o);
  EXPECT_NEAR(open.alpha_deg, 40.0, 0.01);
}

// ---- phantoms (low resolution; femur only).

const phantom::HipPhantom& phantom_of(phantom::HipVariant v) {
  static std::map<int, phantom::HipPhantom> cache;
  auto it = cache.find(static_cast<int>(v));
  if (it == cache.end()) {
    phantom::HipPhantomParameters p;
    p.variant = v;
    it = cache.emplace(static_cast<int>(v), phantom::make_hip_phantom(phantom::low_resolution(p, 12000),
                                                                       phantom::PhantomBones::kFemurOnly))
             .first;
  }
  return it->second;
}

Vector3d phantom_superior(const phantom::HipPhantom& ph) {
  const auto& l = ph.landmarks;
  return (l.at("FHC") - 0.5 * (l.at("FE_MED") + l.at("FE_LAT"))).normalized();
}

AlphaAngleResult on_phantom(const phantom::HipPhantom& ph, const mesh::TriangleMesh& femur,
                            const AlphaAngleOptions& o = {}, std::optional<double> clock = std::nullopt) {
  return measure_alpha_angle(femur, ph.landmarks.at("FHC"), phantom_superior(ph), -Vector3d::UnitY(), o, clock);
}

TEST(AlphaAngle, PhantomsGiveTheirDesignedAlphaWithTheFloorThreshold) {
  for (auto v : {phantom::HipVariant::kCam, phantom::HipVariant::kHealthy}) {
    const auto& ph = phantom_of(v);
    SCOPED_TRACE(phantom::to_string(v));
    const AlphaAngleResult r = on_phantom(ph, ph.femur);
    // An exact sphere: the derived threshold is the 0.5 mm floor the phantom was calibrated at,
    // so the measurement is the phantom's own, clock by clock.
    EXPECT_DOUBLE_EQ(r.threshold_mm, 0.5);
    EXPECT_NE(r.threshold_source.find("floor"), std::string::npos) << r.threshold_source;
    EXPECT_LT(r.head.rms_mm, 0.02);
    ASSERT_EQ(r.clocks.size(), 12u);
    for (int h = 0; h < 12; ++h) {
      EXPECT_DOUBLE_EQ(r.clocks[static_cast<std::size_t>(h)].alpha_deg, ph.truth.alpha_by_clock_deg[static_cast<std::size_t>(h)]);
      EXPECT_EQ(r.clocks[static_cast<std::size_t>(h)].clock_h, h);
    }
    EXPECT_DOUBLE_EQ(r.max_alpha_deg, ph.truth.alpha_max_deg);
    EXPECT_DOUBLE_EQ(r.max_clock_h, ph.truth.alpha_max_clock_h);
    EXPECT_TRUE(r.warnings.empty()) << r.warnings.front();
    if (v == phantom::HipVariant::kCam) {
      EXPECT_NEAR(r.max_alpha_deg, 70.0, 3.0);
      EXPECT_FALSE(r.max_exit.returns_inside);
    } else {
      EXPECT_NEAR(r.max_alpha_deg, 42.0, 4.0);
    }
  }
}

TEST(AlphaAngle, TheRightCamPhantomIsTheLeftOneMirrored) {
  // make_hip_phantom builds the right hip as the exact mirror of the left (x → −x, winding
  // reversed); superior is mirrored with it, anterior (−y) is its own mirror image.
  phantom::HipPhantomParameters p;
  p.variant = phantom::HipVariant::kCam;
  p.side = anatomy::Side::right;
  const phantom::HipPhantom right =
      phantom::make_hip_phantom(phantom::low_resolution(p, 12000), phantom::PhantomBones::kFemurOnly);
  const auto& left = phantom_of(phantom::HipVariant::kCam);
  const AlphaAngleResult l = on_phantom(left, left.femur);
  const AlphaAngleResult r = on_phantom(right, right.femur);
  EXPECT_NEAR(r.max_alpha_deg, l.max_alpha_deg, 1e-6);
  EXPECT_EQ(r.max_clock_h, l.max_clock_h);
  for (std::size_t h = 0; h < 12; ++h) EXPECT_NEAR(r.clocks[h].alpha_deg, l.clocks[h].alpha_deg, 1e-6) << h;
}

TEST(AlphaAngle, OneClockAndAGivenFrameAgreeWithTheFullMeasurement) {
  const auto& ph = phantom_of(phantom::HipVariant::kCam);
  const AlphaAngleResult full = on_phantom(ph, ph.femur);
  const AlphaAngleResult three = on_phantom(ph, ph.femur, {}, 3.0);
  ASSERT_EQ(three.clocks.size(), 1u);
  EXPECT_DOUBLE_EQ(three.clocks[0].alpha_deg, full.clocks[3].alpha_deg);
  EXPECT_DOUBLE_EQ(three.max_alpha_deg, full.clocks[3].alpha_deg);
  AlphaAngleOptions o;
  o.frame = AlphaAngleOptions::Frame{full.head_centre, full.head_radius, full.neck_axis};
  const AlphaAngleResult framed = on_phantom(ph, ph.femur, o);
  EXPECT_DOUBLE_EQ(framed.threshold_mm, full.threshold_mm);
  for (std::size_t h = 0; h < 12; ++h) EXPECT_DOUBLE_EQ(framed.clocks[h].alpha_deg, full.clocks[h].alpha_deg);
  EXPECT_DOUBLE_EQ(framed.max_alpha_deg, full.max_alpha_deg);
}

/// The healthy phantom's femur with every surface vertex near the head moved radially (from the
/// head centre, the origin) by `radial(unit direction)`.
mesh::TriangleMesh healthy_with(const std::function<double(const Vector3d&)>& radial) {
  mesh::TriangleMesh m = phantom_of(phantom::HipVariant::kHealthy).femur;
  for (auto& v : m.vertices) {
    const double r = v.norm();
    if (std::abs(r - 24.0) > 0.2) continue;
    v *= (r + radial(v / r)) / r;
  }
  return m;
}

TEST(AlphaAngle, ABumpOnTheHeadDoesNotEndTheWalkALesionDoes) {
  const auto& ph = phantom_of(phantom::HipVariant::kHealthy);
  const AlphaAngleResult healthy = on_phantom(ph, ph.femur);
  // A smooth swell at 2:00, 75° from the neck axis, 6° wide.
  const ClockFrame frame = ClockFrame::make(healthy.neck_axis, phantom_superior(ph), -Vector3d::UnitY());
  const Vector3d at = std::cos(75.0 * kRad) * frame.axis + std::sin(75.0 * kRad) * frame.hand(60.0);
  auto bump = [&](double height) {
    return healthy_with([=](const Vector3d& d) {
      const double a = std::acos(std::clamp(d.dot(at), -1.0, 1.0)) / kRad;
      return height * std::exp(-std::pow(a / 6.0, 2));
    });
  };
  const mesh::TriangleMesh swell = bump(1.0);
  const AlphaAngleResult r = on_phantom(ph, swell, {}, 2.0);
  EXPECT_NEAR(r.clocks[0].alpha_deg, healthy.clocks[2].alpha_deg, 0.3);
  EXPECT_EQ(r.clocks[0].exit.ignored_exceedances, 1);
  EXPECT_GT(r.clocks[0].exit.ignored_max_mm, 0.7);  // the swell, seen on ~3 mm facets
  EXPECT_LE(r.clocks[0].exit.ignored_max_mm, 1.0);
  EXPECT_TRUE(has_warning(r, "relief"));
  // The first-exceedance rule alone would stop on the swell.
  AlphaAngleOptions plain;
  plain.min_lesion_height_mm = 0.0;
  plain.min_exceedance_arc_deg = 0.0;
  EXPECT_GT(on_phantom(ph, swell, plain, 2.0).clocks[0].alpha_deg, 78.0);
  // A 3 mm lesion in the same place is where the contour leaves the head.
  const AlphaAngleResult lesion = on_phantom(ph, bump(3.0), {}, 2.0);
  EXPECT_GT(lesion.clocks[0].alpha_deg, 80.0);
  EXPECT_LT(lesion.clocks[0].alpha_deg, 90.0);
  EXPECT_TRUE(lesion.clocks[0].exit.returns_inside);
  EXPECT_TRUE(has_warning(lesion, "waist"));
}

TEST(AlphaAngle, AHeadsOwnReliefRaisesTheThresholdAndKeepsTheHealthyAlphas) {
  // ±0.8 mm of relief all over the head, u sin⁴θ cos 4φ about the neck axis (θ > 50°), as a
  // real head's: the derived threshold follows it, and every clock keeps its healthy alpha.
  const auto& ph = phantom_of(phantom::HipVariant::kHealthy);
  const AlphaAngleResult healthy = on_phantom(ph, ph.femur);
  const Vector3d axis = healthy.neck_axis;
  const auto [e1, e2] = mesh::plane_basis(axis);
  const mesh::TriangleMesh relief = healthy_with([&](const Vector3d& d) {
    const double theta = std::acos(std::clamp(d.dot(axis), -1.0, 1.0));
    if (theta < 50.0 * kRad) return 0.0;
    return 0.8 * std::pow(std::sin(theta), 4) * std::cos(4.0 * std::atan2(d.dot(e2), d.dot(e1)));
  });
  const AlphaAngleResult r = on_phantom(ph, relief);
  EXPECT_GT(r.threshold_mm, 0.6);  // the 99th percentile of the cap's ±0.75 mm
  EXPECT_NE(r.threshold_source.find("surface tolerance"), std::string::npos) << r.threshold_source;
  EXPECT_NEAR(r.head.radius_mm, 24.0, 0.05);
  for (std::size_t h = 0; h < 12; ++h) EXPECT_NEAR(r.clocks[h].alpha_deg, healthy.clocks[h].alpha_deg, 2.0) << h;
  EXPECT_NEAR(r.max_alpha_deg, healthy.max_alpha_deg, 2.0);
  // Nötzli's rule at 0.5 mm, any exceedance counting, stops on the head at most clocks.
  AlphaAngleOptions plain;
  plain.tolerance_mm = 0.5;
  plain.min_lesion_height_mm = 0.0;
  plain.min_exceedance_arc_deg = 0.0;
  const AlphaAngleResult old = on_phantom(ph, relief, plain);
  EXPECT_GT(old.max_alpha_deg, 85.0);
  EXPECT_TRUE(has_warning(old, "below this head's own deviation"));
}

TEST(AlphaAngle, BadOptionsAndDirectionsAreInputErrors) {
  const auto& ph = phantom_of(phantom::HipVariant::kHealthy);
  AlphaAngleOptions o;
  o.tolerance_mm = 0.0;
  test::expect_input_error(test::input_error_of([&] { on_phantom(ph, ph.femur, o); }), "femur: ", "tolerance");
  const Vector3d axis = on_phantom(ph, ph.femur).neck_axis;
  test::expect_input_error(test::input_error_of([&] {
                             measure_alpha_angle(ph.femur, ph.landmarks.at("FHC"), axis, -Vector3d::UnitY());
                           }),
                           "femur: ", "parallel");
  test::expect_input_error(test::input_error_of([&] {
                             measure_alpha_angle(ph.femur, ph.landmarks.at("FHC"), Vector3d::UnitZ(), Vector3d::UnitZ());
                           }),
                           "femur: ", "parallel");
}

// ---- the real femurs (../shared/data/real; skipped when absent). File frames (case.json):
// LibHip LPS (+x left, +y posterior, +z superior); BMF +x anterior, +z superior; OpenSim
// +x anterior, +y superior.

struct RealFemur {
  std::string name;
  mesh::TriangleMesh femur;
  Vector3d fhc, superior, anterior;
};

const std::filesystem::path& real_dir() {
  static const std::filesystem::path dir = std::filesystem::path(ORTHOSIM_SOURCE_DIR) / ".." / "shared" / "data" / "real";
  return dir;
}

const RealFemur& real_femur(const std::string& name) {
  static std::map<std::string, RealFemur> cache;
  auto it = cache.find(name);
  if (it != cache.end()) return it->second;
  RealFemur f;
  f.name = name;
  f.femur = mesh::read_mesh(real_dir() / name / "femur.stl");
  f.fhc = read_landmarks(real_dir() / name / "landmarks.csv").at("FHC");
  if (name.rfind("libhip", 0) == 0) {
    f.superior = Vector3d::UnitZ();
    f.anterior = -Vector3d::UnitY();
  } else if (name == "bmf_vhf_r") {
    f.superior = Vector3d::UnitZ();
    f.anterior = Vector3d::UnitX();
  } else {
    f.superior = Vector3d::UnitY();
    f.anterior = Vector3d::UnitX();
  }
  return cache.emplace(name, std::move(f)).first->second;
}

AlphaAngleResult on_real(const RealFemur& f, const AlphaAngleOptions& o = {}) {
  return measure_alpha_angle(f.femur, f.fhc, f.superior, f.anterior, o);
}

TEST(AlphaAngleReal, EveryRealFemurGivesAPhysiologicalMaximumWithItsSphericity) {
  if (!std::filesystem::exists(real_dir())) GTEST_SKIP() << "no " << real_dir();
  for (const std::string name : {"libhip_m1_l", "libhip_m3_r", "libhip_m4_l", "bmf_vhf_r", "opensim_gait2392_r"}) {
    SCOPED_TRACE(name);
    const AlphaAngleResult r = on_real(real_femur(name));
    EXPECT_GE(r.max_alpha_deg, 35.0);
    EXPECT_LE(r.max_alpha_deg, 80.0);
    ASSERT_EQ(r.clocks.size(), 12u);
    for (const auto& c : r.clocks) {
      EXPECT_TRUE(std::isfinite(c.alpha_deg)) << c.clock_h;
      EXPECT_FALSE(c.exit.outside_at_start) << c.clock_h;
      EXPECT_LE(c.alpha_deg, r.max_alpha_deg);
    }
    // The threshold is the head's own: its surface tolerance, never below the floor.
    EXPECT_DOUBLE_EQ(r.threshold_mm, std::max(0.5, r.head.surface_tolerance_mm));
    EXPECT_GT(r.head.rms_mm, 0.0);
    EXPECT_GE(r.head.max_outward_mm, 0.0);
    EXPECT_GT(r.head.max_inward_mm, 0.0);
    if (name == "opensim_gait2392_r") {
      EXPECT_TRUE(has_warning(r, "coarse"));
    }
  }
}

TEST(AlphaAngleReal, TheOldCriterionStoppedOnTheHead) {
  if (!std::filesystem::exists(real_dir())) GTEST_SKIP() << "no " << real_dir();
  // Nötzli's first exceedance of radius + 0.5 mm walking from 150°: the start of the scan.
  AlphaAngleOptions old;
  old.tolerance_mm = 0.5;
  old.theta_start_deg = 150.0;
  old.min_lesion_height_mm = 0.0;
  old.min_exceedance_arc_deg = 0.0;
  const AlphaAngleResult r = on_real(real_femur("libhip_m4_l"), old);
  EXPECT_GT(r.max_alpha_deg, 140.0);
  EXPECT_LE(on_real(real_femur("libhip_m4_l")).max_alpha_deg, 80.0);
}

TEST(AlphaAngleReal, ARigidTransformOfEveryInputChangesNoAlpha) {
  if (!std::filesystem::exists(real_dir())) GTEST_SKIP() << "no " << real_dir();
  const RealFemur& f = real_femur("libhip_m3_r");
  const AlphaAngleResult ref = on_real(f);
  const Eigen::Isometry3d moves[] = {
      Eigen::Translation3d(1000.0, -700.0, 400.0) * Eigen::AngleAxisd(2.9, Vector3d(1, 2, 3).normalized()),
      Eigen::Translation3d(-600.0, 900.0, -1000.0) * Eigen::AngleAxisd(kPi, Vector3d(0, 1, 1).normalized())};
  for (const auto& T : moves) {
    RealFemur g = f;
    for (auto& v : g.femur.vertices) v = T * v;
    g.fhc = T * f.fhc;
    g.superior = T.linear() * f.superior;
    g.anterior = T.linear() * f.anterior;
    const AlphaAngleResult r = on_real(g);
    EXPECT_NEAR(r.head_radius, ref.head_radius, 1e-9);
    EXPECT_NEAR(r.threshold_mm, ref.threshold_mm, 1e-9);
    for (std::size_t h = 0; h < 12; ++h) EXPECT_NEAR(r.clocks[h].alpha_deg, ref.clocks[h].alpha_deg, 1e-6) << h;
    EXPECT_NEAR(r.max_alpha_deg, ref.max_alpha_deg, 1e-6);
    EXPECT_EQ(r.max_clock_h, ref.max_clock_h);
    EXPECT_EQ(r.warnings, ref.warnings);
  }
}

TEST(AlphaAngleReal, AMirroredLeftFemurIsTheSameHip) {
  if (!std::filesystem::exists(real_dir())) GTEST_SKIP() << "no " << real_dir();
  const RealFemur& left = real_femur("libhip_m1_l");
  const AlphaAngleResult ref = on_real(left);
  RealFemur right = left;
  right.femur = phantom::mirror_x(left.femur);  // x → −x, winding reversed: still outward
  const Vector3d flip(-1, 1, 1);
  right.fhc = left.fhc.cwiseProduct(flip);
  right.superior = left.superior.cwiseProduct(flip);
  right.anterior = left.anterior.cwiseProduct(flip);
  const AlphaAngleResult r = on_real(right);
  // Clock faces are anatomical on both sides (12 superior, 3 anterior): the same clock values.
  EXPECT_NEAR(r.max_alpha_deg, ref.max_alpha_deg, 1e-6);
  EXPECT_EQ(r.max_clock_h, ref.max_clock_h);
  for (std::size_t h = 0; h < 12; ++h) EXPECT_NEAR(r.clocks[h].alpha_deg, ref.clocks[h].alpha_deg, 1e-6) << h;
}

}  // namespace
}  // namespace orthosim::anatomy::test_alpha_angle
