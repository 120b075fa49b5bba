#include "orthosim/anatomy/frames.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include "orthosim/core/error.hpp"
#include "support/hip_landmarks.hpp"

namespace orthosim::anatomy {
namespace {

// LPS patient coordinates (x left, y posterior, z superior), a left hip;
// FHC half a millimetre lateral of HC: a frame built on the wrong one shows.
Landmarks left_landmarks() { return test::left_hip_landmarks({85.5, 5, -20}); }
using test::mirrored;

void expect_rotation(const Eigen::Matrix3d& r) {
  EXPECT_NEAR((r.transpose() * r - Eigen::Matrix3d::Identity()).norm(), 0, 1e-12);
  EXPECT_NEAR(r.determinant(), 1.0, 1e-12);
}

TEST(Frames, LeftPelvicFrameIsTheDissertationsFrame) {
  const Landmarks l = left_landmarks();
  const Eigen::Isometry3d p = pelvic_frame(l, Side::left, l.at("HC"));
  expect_rotation(p.linear());
  EXPECT_NEAR((p.linear().col(0) - Eigen::Vector3d(1, 0, 0)).norm(), 0, 1e-12);  // lateral
  EXPECT_GT(p.linear().col(1).y(), 0.99);                                          // posterior
  EXPECT_GT(p.linear().col(2).z(), 0.99);                                          // superior
  EXPECT_EQ(p.translation(), l.at("HC"));
  // Z lies in the anterior pelvic plane: perpendicular to the plane's normal.
  const Eigen::Vector3d n = (l.at("ASIS_L") - l.at("ASIS_R"))
                                .cross(0.5 * (l.at("PT_L") + l.at("PT_R")) - l.at("ASIS_R"))
                                .normalized();
  EXPECT_NEAR(n.dot(p.linear().col(2)), 0, 1e-12);
  const Eigen::Isometry3d f = femoral_frame(l, l.at("FHC"));
  expect_rotation(f.linear());
  EXPECT_GT(f.linear().col(0).x(), 0.99);  // lateral
  EXPECT_GT(f.linear().col(1).y(), 0.99);  // posterior
  EXPECT_NEAR((f.linear().col(2) - (l.at("FHC") - Eigen::Vector3d(100, 10, -440)).normalized()).norm(), 0, 1e-12);
}

TEST(Frames, RightFrameIsRightHandedWithYAnterior) {
  const Landmarks r = mirrored(left_landmarks());
  const HipFrames f = build_hip_frames(r, {});
  EXPECT_EQ(f.side, Side::right);
  EXPECT_TRUE(f.side_inferred);
  expect_rotation(f.pelvis_from_pelvic_frame.linear());
  expect_rotation(f.femur_from_femoral_frame.linear());
  EXPECT_LT(f.pelvis_from_pelvic_frame.linear().col(0).x(), -0.99);  // lateral = to the right
  EXPECT_LT(f.pelvis_from_pelvic_frame.linear().col(1).y(), -0.99);  // anterior
  EXPECT_GT(f.pelvis_from_pelvic_frame.linear().col(2).z(), 0.99);
}

TEST(Frames, AnglesRoundTrip) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-80, 80);
  for (Side side : {Side::left, Side::right}) {
    for (int i = 0; i < 200; ++i) {
      const JointAngles a{u(rng) * 2, u(rng), u(rng) * 2};
      const JointAngles b = hip_angles(hip_rotation(a, side), side);
      EXPECT_NEAR(a.flexion_deg, b.flexion_deg, 1e-9);
      EXPECT_NEAR(a.abduction_deg, b.abduction_deg, 1e-9);
      EXPECT_NEAR(a.rotation_deg, b.rotation_deg, 1e-9);
    }
  }
}

// A clinical motion seen in patient coordinates: where do the knee and an anterior femur point go?
struct Moved {
  Eigen::Vector3d knee, anterior;
};
Moved move(const HipFrames& f, const JointAngles& a) {
  const Eigen::Isometry3d t = f.pelvis_from_femur(a);
  const Eigen::Vector3d fhc = f.head_centre_mm;
  return {t * (fhc + Eigen::Vector3d(0, 0, -400)), t * (fhc + Eigen::Vector3d(0, -30, 0))};
}

TEST(Frames, PositiveAnglesMeanTheSameClinicalMotionOnBothSides) {
  for (const Landmarks& l : {left_landmarks(), mirrored(left_landmarks())}) {
    const HipFrames f = build_hip_frames(l, {});
    const double lateral = f.side == Side::left ? 1.0 : -1.0;  // +x is left in LPS
    const Moved n = move(f, {});
    const Moved flex = move(f, {30, 0, 0});
    EXPECT_LT(flex.knee.y(), n.knee.y() - 100);  // knee forward (anterior = −y)
    const Moved abd = move(f, {0, 20, 0});
    EXPECT_GT(lateral * (abd.knee.x() - n.knee.x()), 100);  // knee away from the midline
    const Moved ir = move(f, {0, 0, 20});
    EXPECT_LT(lateral * (ir.anterior.x() - n.anterior.x()), -5);  // anterior surface turns medially
    // Neutral puts FHC on HC.
    // Neutral keeps FHC where it was scanned (the default joint centre) ...
    EXPECT_NEAR((f.pelvis_from_femur({}) * f.head_centre_mm - f.head_centre_mm).norm(), 0, 1e-9);
    // ... or puts it on HC.
    const HipFrames a = f.with_centre(JointCentre::acetabulum);
    EXPECT_NEAR((a.pelvis_from_femur({}) * a.head_centre_mm - a.hip_centre_mm).norm(), 0, 1e-9);
  }
}

TEST(Frames, RightHipIsTheMirrorOfTheLeft) {
  const HipFrames lf = build_hip_frames(left_landmarks(), {});
  const HipFrames rf = build_hip_frames(mirrored(left_landmarks()), {});
  Eigen::Isometry3d m = Eigen::Isometry3d::Identity();
  m.linear()(0, 0) = -1;
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-60, 60);
  for (int i = 0; i < 50; ++i) {
    const JointAngles a{u(rng), u(rng), u(rng)};
    const Eigen::Matrix4d expected = (m * lf.pelvis_from_femur(a) * m).matrix();
    EXPECT_NEAR((expected - rf.pelvis_from_femur(a).matrix()).norm(), 0, 1e-9);
    const JointAngles back = rf.angles_of(rf.pelvis_from_femur(a));
    EXPECT_NEAR(back.flexion_deg, a.flexion_deg, 1e-9);
  }
}

TEST(Frames, IsbAnglesFlipOnlyAdduction) {
  const IsbAngles i = isb_angles({10, 20, 30});
  EXPECT_EQ(i.flexion_deg, 10);
  EXPECT_EQ(i.adduction_deg, -20);
  EXPECT_EQ(i.internal_rotation_deg, 30);
}

void expect_input_error(const Landmarks& l, HipFrameOptions o, const std::string& fragment) {
  try {
    build_hip_frames(l, o);
    FAIL() << "expected: " << fragment;
  } catch (const InputError& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.rfind("hip.mrk.json: ", 0), 0u) << msg;
    EXPECT_NE(msg.find(fragment), std::string::npos) << msg;
  }
}

Landmarks replace(const Landmarks& in, const std::string& name, const Eigen::Vector3d& p) {
  Landmarks out;
  out.set_source(in.source());
  for (const auto& lm : in.all()) out.add(lm.name, lm.name == name ? p : lm.position_mm);
  return out;
}

Landmarks without(const Landmarks& in, const std::string& name) {
  Landmarks out;
  out.set_source(in.source());
  for (const auto& lm : in.all()) if (lm.name != name) out.add(lm.name, lm.position_mm);
  return out;
}

TEST(Frames, BadLandmarksAreNamed) {
  const Landmarks l = left_landmarks();
  expect_input_error(without(l, "PT_R"), {}, "missing landmark 'PT_R'");
  // No HC and no pelvis mesh: HC is taken at FHC, and the frames say so.
  const HipFrames no_hc = build_hip_frames(without(l, "HC"), {});
  EXPECT_TRUE(no_hc.hip_centre_assumed);
  EXPECT_EQ(no_hc.hip_centre_mm, l.at("FHC"));
  expect_input_error(without(l, "FHC"), {}, "missing landmark 'FHC'");
  expect_input_error(without(l, "ASIS_R"), {}, "missing landmark 'ASIS_R'");
  expect_input_error(replace(l, "ASIS_R", l.at("ASIS_L")), {}, "coincide");
  // PT midpoint on the ASIS line: no anterior pelvic plane.
  Landmarks c = replace(l, "PT_L", {25, -20, 40});
  c = replace(c, "PT_R", {-25, -20, 40});
  expect_input_error(c, {}, "collinear");
  // Epicondyles on the line through FHC.
  Landmarks e = replace(l, "FE_MED", {85.5, 5, -400});
  e = replace(e, "FE_LAT", {85.5, 5, -480});
  expect_input_error(e, {}, "collinear");
  HipFrameOptions right;
  right.side = Side::right;
  expect_input_error(l, right, "contradicts");
  Landmarks swapped = replace(l, "FE_MED", l.at("FE_LAT"));
  swapped = replace(swapped, "FE_LAT", l.at("FE_MED"));
  expect_input_error(swapped, {}, "swapped");
  EXPECT_THROW(parse_side("up"), InputError);
}

TEST(Frames, CentreOffsetIsReportedAndWarned) {
  const Landmarks l = replace(left_landmarks(), "FHC", {85, 8, -20});
  const HipFrames f = build_hip_frames(l, {});
  EXPECT_NEAR(f.centre_offset_mm, 3.0, 1e-12);
  ASSERT_FALSE(f.warnings.empty());
  EXPECT_NE(f.warnings[0].find("3.00 mm"), std::string::npos);
  EXPECT_TRUE(build_hip_frames(left_landmarks(), {}).warnings.empty());
}

// A UV sphere; `inward` flips the faces (a cup seen from inside the bone).
mesh::TriangleMesh uv_sphere(const Eigen::Vector3d& c, double r, bool inward, int n = 48) {
  mesh::TriangleMesh m;
  for (int i = 0; i <= n; ++i) {
    const double th = std::numbers::pi * i / n;
    for (int j = 0; j < 2 * n; ++j) {
      const double ph = std::numbers::pi * j / n;
      m.vertices.push_back(c + r * Eigen::Vector3d(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th)));
    }
  }
  auto id = [&](int i, int j) { return static_cast<std::int32_t>(i * 2 * n + (j % (2 * n))); };
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < 2 * n; ++j) {
      std::array<std::int32_t, 3> a{id(i, j), id(i + 1, j), id(i + 1, j + 1)};
      std::array<std::int32_t, 3> b{id(i, j), id(i + 1, j + 1), id(i, j + 1)};
      if (inward) { std::swap(a[1], a[2]); std::swap(b[1], b[2]); }
      m.triangles.push_back(a);
      m.triangles.push_back(b);
    }
  }
  return m;
}

TEST(Frames, MissingCentresAreEstimatedBySphereFits) {
  const Landmarks l = left_landmarks();
  const Eigen::Vector3d head(85.5, 5, -20), cup(85, 5.2, -19.9);
  const mesh::TriangleMesh femur = uv_sphere(head, 24, false);
  const mesh::TriangleMesh pelvis = uv_sphere(cup, 27, true);
  // FHC missing: fitted on the head, seeded by HC.
  HipFrames f = build_hip_frames(without(l, "FHC"), {}, &pelvis, &femur);
  EXPECT_TRUE(f.head_centre_estimated);
  EXPECT_NEAR((f.head_centre_mm - head).norm(), 0, 1e-6);
  EXPECT_NEAR(f.head_fit->radius_mm, 24, 0.1);  // the UV sphere's chords lie inside r
  // Both missing: the head is found from the femur's most proximal point, then the cup.
  f = build_hip_frames(without(without(l, "FHC"), "HC"), {}, &pelvis, &femur);
  EXPECT_TRUE(f.hip_centre_estimated);
  EXPECT_NEAR((f.head_centre_mm - head).norm(), 0, 1e-6);
  EXPECT_NEAR((f.hip_centre_mm - cup).norm(), 0, 1e-6);
  bool said = false;
  for (const auto& w : f.warnings) said = said || w.find("HC estimated") != std::string::npos;
  EXPECT_TRUE(said);
}

}  // namespace
}  // namespace orthosim::anatomy
