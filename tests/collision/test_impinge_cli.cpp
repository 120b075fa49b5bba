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
  r = test::run_cli("impinge --pelvis " + (dir / "missing.stl").string() + " --femur " + (dir / "femur.stl").string());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("missing.stl"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace orthosim
