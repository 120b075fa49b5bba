// `orthosim impinge` end to end on two spheres written as STL.
#include <gtest/gtest.h>

#include <fstream>

#include <nlohmann/json.hpp>

#include "orthosim/mesh/io.hpp"
#include "orthosim/mesh/primitives.hpp"
#include "support/cli.hpp"

namespace orthosim {
namespace {

class ImpingeCli : public ::testing::Test {
 protected:
  void SetUp() override {
    mesh::write_mesh(dir / "pelvis.stl", mesh::make_icosphere(Eigen::Vector3d::Zero(), 10, 4));
    mesh::write_mesh(dir / "femur.stl", mesh::make_icosphere(Eigen::Vector3d::Zero(), 8, 4));
  }
  void write_pose(double x) {
    std::ofstream(dir / "pose.json") << "{\"pelvis_from_femur\": [[1,0,0," << x << "],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}";
  }
  std::string args(const std::string& extra) {
    return "impinge --pelvis " + (dir / "pelvis.stl").string() + " --femur " + (dir / "femur.stl").string() + " " + extra;
  }
  test::TempDir dir;
};

TEST_F(ImpingeCli, SeparatedTouchingAndPenetratingPoses) {
  write_pose(25.0);
  auto r = test::run_cli(args("--pelvis-from-femur " + (dir / "pose.json").string() + " --json"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto j = nlohmann::json::parse(r.out);
  EXPECT_FALSE(j["impinging"].get<bool>());
  EXPECT_NEAR(j["min_signed_distance_mm"].get<double>(), 7.0, 0.1);  // 25 − 10 − 8, chord error
  EXPECT_EQ(j["contact_count"].get<int>(), 0);
  EXPECT_TRUE(j.contains("time_ms"));

  write_pose(16.0);
  r = test::run_cli(args("--pelvis-from-femur " + (dir / "pose.json").string() + " --json --contacts " +
                         (dir / "c.csv").string()));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  j = nlohmann::json::parse(r.out);
  EXPECT_TRUE(j["penetrating"].get<bool>());
  EXPECT_NEAR(j["min_signed_distance_mm"].get<double>(), -2.0, 0.15);
  EXPECT_GT(j["contact_count"].get<int>(), 0);
  const std::string csv = test::slurp(dir / "c.csv");
  EXPECT_EQ(csv.rfind("pelvis_x,", 0), 0u);
  EXPECT_GT(std::count(csv.begin(), csv.end(), '\n'), 1);

  // Seed mode and text output.
  r = test::run_cli(args("--pelvis-from-femur " + (dir / "pose.json").string() + " --mode seed"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("impinging              yes"), std::string::npos) << r.out;
}

TEST_F(ImpingeCli, BadInputExitsTwoWithOneLine) {
  auto r = test::run_cli(args("--mode fast"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.err.rfind("orthosim: error: --mode", 0), 0u) << r.err;
  std::ofstream(dir / "bad.json") << "{\"pelvis_from_femur\": [[2,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}";
  r = test::run_cli(args("--pelvis-from-femur " + (dir / "bad.json").string()));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("bad.json"), std::string::npos) << r.err;
  // A number beyond double and a duplicate key are defects of the pose file, not internal errors.
  std::ofstream(dir / "huge.json") << "{\"pelvis_from_femur\": [[1,0,0,1e400],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}";
  r = test::run_cli(args("--pelvis-from-femur " + (dir / "huge.json").string()));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.err.rfind("orthosim: error: " + (dir / "huge.json").string() + ": not valid JSON", 0), 0u) << r.err;
  std::ofstream(dir / "twice.json") << "{\"pelvis_from_femur\": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]], "
                                       "\"pelvis_from_femur\": [[1,0,0,5],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}";
  r = test::run_cli(args("--pelvis-from-femur " + (dir / "twice.json").string()));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("duplicate key \"pelvis_from_femur\""), std::string::npos) << r.err;
  r = test::run_cli("impinge --pelvis " + (dir / "missing.stl").string() + " --femur " + (dir / "femur.stl").string());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("missing.stl"), std::string::npos) << r.err;
}

// Pose by landmarks and joint angles (Fig. 5-10): a left hip whose frames coincide with the
// mesh axes, so flexion φ is the rotation −φ about X (frames.hpp) — the same answer as a pose file.
TEST(ImpingeCliAnatomical, JointAnglesPoseTheFemurAboutTheHipCentre) {
  test::TempDir dir;
  mesh::write_mesh(dir / "cup.stl", mesh::make_spherical_shell(Eigen::Vector3d::Zero(), 11.5, 14, 96, 90));
  auto femur = mesh::make_icosphere(Eigen::Vector3d::Zero(), 10, 4);
  const auto neck = mesh::make_box(Eigen::Vector3d(-3, -3, -40), Eigen::Vector3d(3, 3, -8));
  const auto base = static_cast<std::int32_t>(femur.vertices.size());
  femur.vertices.insert(femur.vertices.end(), neck.vertices.begin(), neck.vertices.end());
  for (auto t : neck.triangles) femur.triangles.push_back({t[0] + base, t[1] + base, t[2] + base});
  mesh::write_mesh(dir / "femur.stl", femur);
  std::ofstream(dir / "lm.csv") << "name,x,y,z\nASIS_L,60,-40,50\nASIS_R,-140,-40,50\nPT_L,-20,-40,-40\n"
                                   "PT_R,-60,-40,-40\nHC,0,0,0\nFHC,0,0,0\nFE_MED,-20,0,-400\nFE_LAT,20,0,-400\n";
  const std::string meshes = "impinge --pelvis " + (dir / "cup.stl").string() + " --femur " + (dir / "femur.stl").string();
  auto run = [&](const std::string& extra) {
    const auto r = test::run_cli(meshes + " --json " + extra);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    return nlohmann::json::parse(r.out);
  };
  const auto neutral = run("--landmarks " + (dir / "lm.csv").string());
  EXPECT_FALSE(neutral["impinging"].get<bool>());
  EXPECT_NEAR(neutral["min_signed_distance_mm"].get<double>(), 1.5, 0.1);
  for (double flexion : {30.0, 80.0}) {
    const auto a = run("--landmarks " + (dir / "lm.csv").string() + " --flexion " + std::to_string(flexion));
    const double c = std::cos(-flexion * M_PI / 180), s = std::sin(-flexion * M_PI / 180);
    std::ofstream(dir / "pose.json") << "{\"pelvis_from_femur\": [[1,0,0,0],[0," << c << "," << -s << ",0],[0," << s
                                     << "," << c << ",0],[0,0,0,1]]}";
    const auto b = run("--pelvis-from-femur " + (dir / "pose.json").string());
    EXPECT_EQ(a["impinging"], b["impinging"]) << flexion;
    EXPECT_NEAR(a["min_signed_distance_mm"].get<double>(), b["min_signed_distance_mm"].get<double>(), 1e-4);  // the pose file holds 6 digits
    EXPECT_EQ(a["impinging"].get<bool>(), flexion > 60) << flexion;  // the neck reaches the rim
  }
  // The two ways of posing exclude each other.
  const auto both = test::run_cli(meshes + " --landmarks " + (dir / "lm.csv").string() + " --pelvis-from-femur " +
                                  (dir / "pose.json").string());
  EXPECT_EQ(both.exit_code, 2);
}

}  // namespace
}  // namespace orthosim
