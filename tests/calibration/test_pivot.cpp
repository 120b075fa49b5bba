#include "orthosim/calibration/pivot.hpp"

#include <cmath>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "orthosim/core/error.hpp"
#include "orthosim/phantom/us_session.hpp"
#include "support/cli.hpp"

namespace orthosim::calibration {
namespace {

const Eigen::Vector3d kTip(2.0, -1.0, 180.0);
const Eigen::Vector3d kPivot(20.0, -10.0, -1100.0);

TEST(Pivot, ExactPosesGiveTheExactTip) {
  const auto poses = phantom::simulate_pivot_poses(kTip, kPivot, 20, 30.0, 0.0, 1);
  const PivotCalibrationResult r = calibrate_pivot(poses);
  EXPECT_LT((r.tip_marker_mm - kTip).norm(), 1e-9);
  EXPECT_LT((r.pivot_camera_mm - kPivot).norm(), 1e-9);
  EXPECT_LT(r.rms_mm, 1e-9);
  EXPECT_TRUE(r.warnings.empty());
  EXPECT_GT(r.max_rotation_deg, 20.0);
}

TEST(Pivot, NoisyPosesGiveTheTipWithinItsStandardError) {
  // 0.25 mm 3-D RMS on each pose: the residual RMS estimates it (less the 6 fitted dofs).
  double rms = 0.0;
  for (std::uint64_t seed = 1; seed <= 10; ++seed) {
    const auto poses = phantom::simulate_pivot_poses(kTip, kPivot, 40, 30.0, 0.25, seed);
    const PivotCalibrationResult r = calibrate_pivot(poses);
    for (int k = 0; k < 3; ++k) {
      EXPECT_LT(std::abs(r.tip_marker_mm(k) - kTip(k)), 4.0 * r.tip_std_mm(k) + 1e-6) << seed;
    }
    rms += r.rms_mm / 10.0;
  }
  EXPECT_NEAR(rms, 0.25 * std::sqrt((120.0 - 6.0) / 120.0), 0.05);
}

TEST(Pivot, DegenerateAndWeakPoses) {
  // All rotations about one axis: the tip's component along it is free → refused.
  std::vector<Eigen::Isometry3d> poses;
  for (int i = 0; i < 8; ++i) {
    Eigen::Isometry3d m = Eigen::Isometry3d::Identity();
    m.linear() = Eigen::AngleAxisd(0.2 * i, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    m.translation() = kPivot - m.linear() * kTip;
    poses.push_back(m);
  }
  EXPECT_THROW(calibrate_pivot(poses), InputError);
  EXPECT_THROW(calibrate_pivot({poses.begin(), poses.begin() + 3}), InputError);
  // A small pivoting range works but warns.
  const auto small = phantom::simulate_pivot_poses(kTip, kPivot, 20, 3.0, 0.0, 2);
  const PivotCalibrationResult r = calibrate_pivot(small);
  EXPECT_FALSE(r.warnings.empty());
  EXPECT_LT((r.tip_marker_mm - kTip).norm(), 1e-6);
}

TEST(Pivot, CsvReaderNamesTheLine) {
  const auto poses = phantom::simulate_pivot_poses(kTip, kPivot, 5, 30.0, 0.0, 3);
  const std::string text = pivot_poses_to_csv(poses);
  const auto back = parse_pivot_poses_csv("# header comment\n" + text, "p.csv");
  ASSERT_EQ(back.size(), 5u);
  for (std::size_t i = 0; i < 5; ++i) EXPECT_TRUE(back[i].matrix().isApprox(poses[i].matrix(), 1e-15));
  try {
    parse_pivot_poses_csv(text + "1,0,0,1,0,1,0,2,0,0,1,3,0,0,0\n", "p.csv");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("p.csv: line 7: transform row has 15 numbers"), std::string::npos) << e.what();
  }
  EXPECT_THROW(parse_pivot_poses_csv("", "p.csv"), InputError);
}

TEST(PivotCli, SimulateThenCalibrate) {
  test::TempDir dir;
  auto r = test::run_cli("simulate pivot-poses --tip 2,-1,180 --pivot 20,-10,-1100 --poses 40 --seed 4 --out " +
                         (dir / "p.csv").string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = test::run_cli("calibrate pivot --poses " + (dir / "p.csv").string() + " --out " + (dir / "tip.json").string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto doc = nlohmann::json::parse(test::slurp(dir / "tip.json"));
  EXPECT_EQ(doc["schema"], "orthosim.pivot_calibration/1");
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(doc["tip_mm"][k].get<double>(), kTip(k), 0.5);
  EXPECT_EQ(doc["poses"], 40);
  std::ofstream(dir / "bad.csv") << "1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1\n1,2\n";
  r = test::run_cli("calibrate pivot --poses " + (dir / "bad.csv").string() + " --out " + (dir / "t.json").string());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("bad.csv: line 2:"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace orthosim::calibration
