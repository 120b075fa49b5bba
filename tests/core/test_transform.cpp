// Rigid transforms: Euler XYZ (appendix A) round trips, the gimbal-lock branch, known
// matrices, axis–angle, rotation about an axis through a point, 4×4 JSON/CSV parsing and the
// row-vector ↔ column-vector mapping of docs/conventions.md (eq. 3-2, 3-3).
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <numbers>

#include <nlohmann/json.hpp>

#include "orthosim/core/error.hpp"
#include "orthosim/core/random.hpp"
#include "orthosim/core/transform.hpp"
#include "orthosim/core/units.hpp"
#include "support/cli.hpp"

using Eigen::Matrix3d;
using Eigen::Vector3d;
using namespace orthosim;

namespace {

constexpr double pi = std::numbers::pi;

TEST(Transform, ElementaryRotationsAreCounterClockwise) {
  // Appendix A: T_rz(90°) takes x to y; T_rx(90°) takes y to z; T_ry(90°) takes z to x.
  EXPECT_LT((rotation_z(pi / 2) * Vector3d::UnitX() - Vector3d::UnitY()).norm(), 1e-15);
  EXPECT_LT((rotation_x(pi / 2) * Vector3d::UnitY() - Vector3d::UnitZ()).norm(), 1e-15);
  EXPECT_LT((rotation_y(pi / 2) * Vector3d::UnitZ() - Vector3d::UnitX()).norm(), 1e-15);
}

TEST(Transform, EulerMatchesAppendixAClosedForm) {
  const double t1 = 0.3, t2 = -0.7, t3 = 1.1;
  const double c1 = std::cos(t1), s1 = std::sin(t1), c2 = std::cos(t2), s2 = std::sin(t2),
               c3 = std::cos(t3), s3 = std::sin(t3);
  Matrix3d expected;  // the product written out in appendix A
  expected << c2 * c3, -c2 * s3, s2,                                //
      c1 * s3 + c3 * s1 * s2, c1 * c3 - s1 * s2 * s3, -c2 * s1,     //
      s1 * s3 - c1 * c3 * s2, c1 * s2 * s3 + c3 * s1, c1 * c2;
  EXPECT_LT((euler_xyz_to_matrix({t1, t2, t3}) - expected).cwiseAbs().maxCoeff(), 1e-15);
}

TEST(Transform, EulerRoundTrip) {
  auto rng = make_stream_rng(11, 0);
  for (int i = 0; i < 2000; ++i) {
    const Vector3d a((uniform01(rng) * 2 - 1) * pi * 0.999, (uniform01(rng) * 2 - 1) * pi / 2 * 0.999,
                     (uniform01(rng) * 2 - 1) * pi * 0.999);
    const Vector3d back = matrix_to_euler_xyz(euler_xyz_to_matrix(a));
    EXPECT_LT((back - a).cwiseAbs().maxCoeff(), 1e-9) << a.transpose();
  }
  // Matrix → angles → matrix for arbitrary rotations (angles outside the principal range).
  for (int i = 0; i < 500; ++i) {
    const Matrix3d r = euler_xyz_to_matrix({uniform01(rng) * 20 - 10, uniform01(rng) * 20 - 10,
                                            uniform01(rng) * 20 - 10});
    EXPECT_LT((euler_xyz_to_matrix(matrix_to_euler_xyz(r)) - r).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(Transform, GimbalLockBranch) {
  for (double b : {pi / 2, -pi / 2}) {
    for (double a : {0.4, -1.2, 2.5}) {
      for (double c : {0.0, 0.3, -0.9}) {
        const Matrix3d r = euler_xyz_to_matrix({a, b, c});
        const Vector3d e = matrix_to_euler_xyz(r);
        EXPECT_NEAR(e.y(), b, 1e-7);
        EXPECT_EQ(e.z(), 0.0);  // the documented choice
        EXPECT_LT((euler_xyz_to_matrix(e) - r).cwiseAbs().maxCoeff(), 1e-12);
      }
    }
  }
}

TEST(Transform, AxisAngleAndRotationAboutAPoint) {
  const Matrix3d r = axis_angle_to_matrix({0, 0, 2}, pi / 2);
  EXPECT_LT((r - rotation_z(pi / 2)).cwiseAbs().maxCoeff(), 1e-15);
  const auto aa = matrix_to_axis_angle(euler_xyz_to_matrix({0.2, -0.3, 0.5}));
  EXPECT_LT((axis_angle_to_matrix(aa.axis(), aa.angle()) - euler_xyz_to_matrix({0.2, -0.3, 0.5}))
                .cwiseAbs()
                .maxCoeff(),
            1e-14);
  EXPECT_EQ(matrix_to_axis_angle(Matrix3d::Identity()).angle(), 0.0);
  EXPECT_NEAR(rotation_angle(axis_angle_to_matrix({1, 2, 3}, 1e-7)), 1e-7, 1e-15);
  EXPECT_NEAR(rotation_angle(axis_angle_to_matrix({1, 2, 3}, 3.0)), 3.0, 1e-12);
  // Rotation about the line through (10, 0, 0) along z: that point stays, (11,0,0) → (10,1,0).
  const Eigen::Isometry3d t = rotation_about_axis({0, 0, 1}, pi / 2, {10, 0, 0});
  EXPECT_LT((t * Vector3d(10, 0, 0) - Vector3d(10, 0, 0)).norm(), 1e-14);
  EXPECT_LT((t * Vector3d(11, 0, 5) - Vector3d(10, 1, 5)).norm(), 1e-14);
  EXPECT_THROW(axis_angle_to_matrix(Vector3d::Zero(), 1.0), InputError);
}

TEST(Transform, Json4x4RoundTripAndForms) {
  const Eigen::Isometry3d t = make_isometry({1.5, -2, 30}, {0.1, 0.2, -0.3});
  const nlohmann::json j = matrix4_to_json(t);
  ASSERT_EQ(j.size(), 4u);
  EXPECT_EQ(j[3], nlohmann::json::parse("[0.0,0.0,0.0,1.0]"));
  EXPECT_DOUBLE_EQ(j[0][3].get<double>(), 1.5);  // row-major: translation in the last column
  EXPECT_LT((parse_matrix4_json(j, "t.json").matrix() - t.matrix()).cwiseAbs().maxCoeff(), 1e-15);
  nlohmann::json flat = nlohmann::json::array();
  for (const auto& row : j) for (const auto& v : row) flat.push_back(v);
  EXPECT_LT((parse_matrix4_json(flat, "t.json").matrix() - t.matrix()).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_LT((parse_matrix4_json({{"matrix", j}}, "t.json").matrix() - t.matrix()).cwiseAbs().maxCoeff(),
            1e-15);
}

void expect_input_error(const std::function<void()>& f, const std::string& fragment) {
  try {
    f();
    FAIL() << "accepted: " << fragment;
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
  }
}

TEST(Transform, RefusesNonRigidMatrices) {
  auto parse = [](const char* text) { return parse_matrix4_json(nlohmann::json::parse(text), "t.json"); };
  expect_input_error([&] { parse("[[1,0,0,0],[0,1,0,0],[0,0,1,0],[5,0,0,1]]"); }, "t.json: transform's last row");
  expect_input_error([&] { parse("[[2,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]"); }, "not orthonormal");
  expect_input_error([&] { parse("[[-1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]"); }, "det");
  expect_input_error([&] { parse("[[1,0,0],[0,1,0],[0,0,1]]"); }, "4 rows");
  expect_input_error([&] { parse("[[1,0,0,0],[0,1,0,0],[0,0,1,\"x\"],[0,0,0,1]]"); }, "not a number");
  // Within tolerance is accepted and re-orthonormalised.
  const auto t = parse("[[1,1e-8,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]");
  EXPECT_LT((t.linear().transpose() * t.linear() - Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-15);
}

TEST(Transform, CsvRowAndFiles) {
  const Eigen::Isometry3d t = make_isometry({4, 5, 6}, {0.0, 0.0, pi / 2});
  std::ostringstream row;
  row.precision(17);
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) row << (r || c ? "," : "") << t.matrix()(r, c);
  EXPECT_LT((parse_matrix4_csv_row(row.str(), "t.csv").matrix() - t.matrix()).cwiseAbs().maxCoeff(), 1e-15);
  expect_input_error([] { parse_matrix4_csv_row("1,0,0,0,0,1,0,0,0,0,1,0,0,0,0", "t.csv"); }, "15 numbers");
  expect_input_error([] { parse_matrix4_csv_row("1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,abc", "t.csv"); },
                     "non-numeric");
  test::TempDir dir;
  const auto csv = dir / "t.csv";
  std::ofstream(csv) << "m00,m01,m02,m03,m10,m11,m12,m13,m20,m21,m22,m23,m30,m31,m32,m33\n" << row.str() << "\n";
  EXPECT_LT((read_transform_file(csv.string()).matrix() - t.matrix()).cwiseAbs().maxCoeff(), 1e-15);
  const auto js = dir / "t.json";
  std::ofstream(js) << matrix4_to_json(t).dump();
  EXPECT_LT((read_transform_file(js.string()).matrix() - t.matrix()).cwiseAbs().maxCoeff(), 1e-15);
  expect_input_error([&] { read_transform_file((dir / "missing.json").string()); }, "missing.json");
}

// docs/conventions.md, worked example: eq. 3-2 and 3-3 in row vectors against our column code.
Eigen::Matrix4d row_form(const Eigen::Isometry3d& t) { return t.matrix().transpose(); }

TEST(Conventions, Eq3_3RowVectorsEqualOurColumnVectors) {
  // Table 3-3 mean offset, transducer head to marker origin, and a 30 mm echo.
  const double d_us = 30.0;
  Eigen::Isometry3d transducer_from_surface = Eigen::Isometry3d::Identity();
  transducer_from_surface.translation() = Vector3d(0, 0, d_us);  // T_Surface-To-Transducer
  Eigen::Isometry3d marker_from_transducer = Eigen::Isometry3d::Identity();
  marker_from_transducer.translation() = Vector3d(-27.34, -0.03, -201.36);  // T_Transducer-To-Marker
  // The camera sees the marker rotated 90° about z and 100 mm along x (T_Marker-To-Camera).
  const Eigen::Isometry3d camera_from_marker = make_isometry({100, 0, 0}, {0, 0, pi / 2});
  const Eigen::Isometry3d image_from_camera = Eigen::Isometry3d::Identity();  // §3.2: identity

  // Ours: read right to left.
  const Eigen::Isometry3d marker_from_surface = marker_from_transducer * transducer_from_surface;
  const Vector3d p_probe = Vector3d::Zero();  // the surface point at its own origin
  const Vector3d ours = image_from_camera * camera_from_marker * marker_from_surface * p_probe;

  // Dissertation: P_image = P × T_S→M × T_M→C × T_C→I with T_S→M = T_S→T × T_T→M (eq. 3-2).
  const Eigen::Matrix4d t_s_m = row_form(transducer_from_surface) * row_form(marker_from_transducer);
  const Eigen::RowVector4d row = Eigen::RowVector4d(p_probe.x(), p_probe.y(), p_probe.z(), 1) * t_s_m *
                                 row_form(camera_from_marker) * row_form(image_from_camera);
  EXPECT_LT((row.head<3>().transpose() - ours).norm(), 1e-12);
  // §3.2: the surface point sits at (Tx, Ty, Tz + d_US) from the marker origin.
  EXPECT_LT((marker_from_surface * p_probe - Vector3d(-27.34, -0.03, -201.36 + d_us)).norm(), 1e-12);
  // By hand: Rz(90°)(x, y, z) = (−y, x, z), then + (100, 0, 0).
  EXPECT_LT((ours - Vector3d(100.03, -27.34, -171.36)).norm(), 1e-12);
  // The row-vector matrix keeps the translation in its bottom row.
  EXPECT_LT((row_form(camera_from_marker).row(3).head<3>() - Eigen::RowVector3d(100, 0, 0)).norm(), 1e-15);
}

}  // namespace
