// The verification phantom (§5.2, Fig. 5-9) and the in-silico Tables 5-2 / 5-3.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "orthosim/collision/collision.hpp"
#include "orthosim/mesh/io.hpp"
#include "orthosim/phantom/verification_phantom.hpp"
#include "support/cli.hpp"

namespace orthosim::phantom {
namespace {

TEST(VerificationPhantom, TipWhereTheDissertationMeasuredIt) {
  const auto ph = make_verification_phantom();
  EXPECT_NEAR(ph.tip_angle_deg(), 16.16, 0.01);
  EXPECT_TRUE(ph.tip.isApprox(Eigen::Vector3d(29.38, 0.02, 101.35)));
  // The tip is a vertex of the base mesh.
  bool found = false;
  for (const auto& v : ph.base.vertices) found |= (v - ph.tip).norm() < 1e-9;
  EXPECT_TRUE(found);
  EXPECT_NEAR(ph.approach.dot(ph.tip), 0, 1e-9);
}

// The analytic clearance |T| sin φ − r agrees with the engine's distance, within the shaft's
// chord error (its facets lie inside the true cylinder by at most r(1 − cos(π/segments))).
TEST(VerificationPhantom, ShaftPoseClearanceMatchesTheEngine) {
  const auto ph = make_verification_phantom();
  const double sag = ph.options.shaft_radius_mm * (1 - std::cos(M_PI / ph.options.segments));
  const auto base = collision::make_body(ph.base);
  const auto shaft = collision::make_body(ph.shaft);
  for (double clearance : {0.3, 1.0, 4.0}) {
    for (double spin : {0.0, 0.7, 2.9}) {
      const auto d = collision::distance(*base, *shaft, ph.shaft_pose(clearance, spin));
      EXPECT_GE(d.distance_mm, clearance - 1e-9) << clearance;
      EXPECT_LE(d.distance_mm, clearance + sag + 1e-9) << clearance;
      EXPECT_LT((d.point_on_pelvis - ph.tip).norm(), 1e-6);  // the closest point is the tip
    }
  }
  collision::CollisionRequest rq;
  EXPECT_TRUE(collision::collide(*base, *shaft, ph.shaft_pose(-0.2), rq).penetrating);
  EXPECT_FALSE(collision::collide(*base, *shaft, ph.shaft_pose(0.5), rq).impinging);
}

TEST(ImpingementVerification, WithoutNoiseEveryPoseIsClassifiedCorrectly) {
  const auto ph = make_verification_phantom();
  ImpingementVerificationOptions o;
  o.tracking_rms_mm = 0;
  o.precision_poses = 5;
  o.accuracy_poses = 10;
  const auto v = run_impingement_verification(ph, o);
  for (const auto& r : v.precision) {
    EXPECT_EQ(r.detected, 5);
    // Pressed 0.25 mm onto the tip: the contact lies within the spike's buried part.
    EXPECT_LT(r.distance_error_mm, 0.5);
  }
  for (double a : v.accuracy_percent) EXPECT_EQ(a, 100.0);
}

TEST(ImpingementVerification, DeterministicForASeedAndNoiseCostsAccuracy) {
  const auto ph = make_verification_phantom();
  ImpingementVerificationOptions o;
  o.precision_poses = 20;
  o.accuracy_poses = 20;
  const auto a = run_impingement_verification(ph, o);
  const auto b = run_impingement_verification(ph, o);
  EXPECT_EQ(a.precision_mean.mean_location, b.precision_mean.mean_location);
  EXPECT_EQ(a.accuracy_percent[2], b.accuracy_percent[2]);
  EXPECT_EQ(a.accuracy_percent[0], 100.0);  // 5 mm away: noise of 0.25 mm never reaches
  o.seed = 2;
  const auto c = run_impingement_verification(ph, o);
  EXPECT_NE(a.precision_mean.mean_location, c.precision_mean.mean_location);
}

TEST(ImpingementVerification, CliWritesBothTables) {
  test::TempDir dir;
  const auto r = test::run_cli("verify impingement --seed 3 --poses 10 --out " + (dir / "v").string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto prec = nlohmann::json::parse(test::slurp(dir / "v" / "precision.json"));
  EXPECT_EQ(prec["tests"].size(), 5u);
  EXPECT_EQ(prec["seed"].get<int>(), 3);
  EXPECT_TRUE(prec.contains("orthosim_version"));
  const auto acc = nlohmann::json::parse(test::slurp(dir / "v" / "accuracy.json"));
  EXPECT_EQ(acc["tests"].size(), 3u);
  EXPECT_EQ(acc["tests"][0]["far"]["TN"].get<int>() + acc["tests"][0]["far"]["FP"].get<int>(), 30);
  EXPECT_NE(test::slurp(dir / "v" / "accuracy.csv").find("contact"), std::string::npos);
  EXPECT_NE(test::slurp(dir / "v" / "precision.csv").find("measured,29.38"), std::string::npos);
  const auto bad = test::run_cli("verify impingement --mode fast --out " + (dir / "v").string());
  EXPECT_EQ(bad.exit_code, 2);
}

TEST(VerificationPhantom, CliWritesMeshesAndTruth) {
  test::TempDir dir;
  const auto r = test::run_cli("phantom verify --out " + (dir / "p").string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto base = mesh::read_mesh(dir / "p" / "base.stl");
  const auto shaft = mesh::read_mesh(dir / "p" / "shaft.stl");
  EXPECT_GT(base.triangle_count(), 100u);
  EXPECT_GT(shaft.triangle_count(), 100u);
  const auto doc = nlohmann::json::parse(test::slurp(dir / "p" / "phantom.json"));
  EXPECT_NEAR(doc["tip_angle_from_z_deg"].get<double>(), 16.16, 0.01);
}

}  // namespace
}  // namespace orthosim::phantom
