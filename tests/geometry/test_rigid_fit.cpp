// Paired-point rigid fit: exact recovery of known rigid transforms, FRE under noise, the
// reflection case (planar and mirrored data must still give det +1), weights, bad input.
#include <gtest/gtest.h>

#include <vector>

#include "orthosim/core/error.hpp"
#include "orthosim/core/random.hpp"
#include "orthosim/core/transform.hpp"
#include "orthosim/core/units.hpp"
#include "orthosim/geometry/rigid_fit.hpp"

using Eigen::Vector3d;
using orthosim::geometry::fit_rigid;

namespace {

Vector3d gaussian(std::mt19937_64& rng, double sigma) {
  return sigma * Vector3d(orthosim::standard_normal(rng), orthosim::standard_normal(rng),
                          orthosim::standard_normal(rng));
}

Eigen::Isometry3d random_rigid(std::mt19937_64& rng) {
  const Vector3d angles(orthosim::uniform01(rng) * 6 - 3, orthosim::uniform01(rng) * 3 - 1.5,
                        orthosim::uniform01(rng) * 6 - 3);
  return orthosim::make_isometry(gaussian(rng, 50), angles);
}

TEST(RigidFit, RecoversKnownTransformsExactly) {
  auto rng = orthosim::make_stream_rng(1, 0);
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::Isometry3d truth = random_rigid(rng);
    std::vector<Vector3d> src, dst;
    const int n = 3 + trial % 10;
    for (int i = 0; i < n; ++i) {
      src.push_back(gaussian(rng, 30) + Vector3d(100, -50, 20));
      dst.push_back(truth * src.back());
    }
    const auto fit = fit_rigid(src, dst);
    EXPECT_LT((fit.target_from_source.matrix() - truth.matrix()).cwiseAbs().maxCoeff(), 1e-9);
    EXPECT_LT(fit.fre_rms, 1e-9);
    EXPECT_NEAR(fit.target_from_source.linear().determinant(), 1.0, 1e-12);
  }
}

TEST(RigidFit, NoiseGivesFreNearSigmaAndSmallError) {
  auto rng = orthosim::make_stream_rng(2, 0);
  const Eigen::Isometry3d truth = random_rigid(rng);
  std::vector<Vector3d> src, dst;
  const double sigma = 0.5;
  const int n = 4000;
  for (int i = 0; i < n; ++i) {
    src.push_back(gaussian(rng, 40));
    dst.push_back(truth * src.back() + gaussian(rng, sigma));
  }
  const auto fit = fit_rigid(src, dst);
  // E[FRE²] = σ²·3·(1 − 6/(3n)) for isotropic noise (Fitzpatrick 1998): ≈ 3σ².
  EXPECT_NEAR(fit.fre_rms, sigma * std::sqrt(3.0 * (1.0 - 2.0 / n)), 0.02);
  const Eigen::Isometry3d err = truth.inverse() * fit.target_from_source;
  EXPECT_LT(err.translation().norm(), 0.05);
  EXPECT_LT(orthosim::rotation_angle(err.linear()), orthosim::deg_to_rad(0.05));
}

TEST(RigidFit, NeverReturnsAReflection) {
  // Mirrored targets: the best proper rotation, not the reflection that would fit exactly.
  std::vector<Vector3d> src = {{0, 0, 0}, {10, 0, 0}, {0, 10, 0}, {0, 0, 10}, {5, 5, 5}};
  std::vector<Vector3d> dst;
  for (const auto& p : src) dst.emplace_back(-p.x(), p.y(), p.z());
  const auto fit = fit_rigid(src, dst);
  EXPECT_NEAR(fit.target_from_source.linear().determinant(), 1.0, 1e-12);
  EXPECT_GT(fit.fre_rms, 1.0);
  // Planar points with noise: the raw SVD solution can be a reflection; ours is not, and it
  // still recovers the rotation.
  auto rng = orthosim::make_stream_rng(3, 0);
  const Eigen::Isometry3d truth = random_rigid(rng);
  std::vector<Vector3d> ps, pt;
  for (int i = 0; i < 6; ++i) {
    ps.emplace_back(orthosim::uniform01(rng) * 20, orthosim::uniform01(rng) * 20, 0.0);
    pt.push_back(truth * ps.back() + gaussian(rng, 0.01));
  }
  const auto planar = fit_rigid(ps, pt);
  EXPECT_NEAR(planar.target_from_source.linear().determinant(), 1.0, 1e-12);
  EXPECT_LT(orthosim::rotation_angle(truth.linear().transpose() * planar.target_from_source.linear()),
            orthosim::deg_to_rad(0.5));
}

TEST(RigidFit, WeightsSelectPairs) {
  auto rng = orthosim::make_stream_rng(4, 0);
  const Eigen::Isometry3d truth = random_rigid(rng);
  std::vector<Vector3d> src, dst;
  std::vector<double> w;
  for (int i = 0; i < 8; ++i) {
    src.push_back(gaussian(rng, 20));
    dst.push_back(truth * src.back());
    w.push_back(1.0 + i);
  }
  // Outliers with zero weight do not move the fit.
  for (int i = 0; i < 3; ++i) {
    src.push_back(gaussian(rng, 20));
    dst.push_back(gaussian(rng, 200));
    w.push_back(0.0);
  }
  const auto fit = fit_rigid(src, dst, w);
  EXPECT_LT((fit.target_from_source.matrix() - truth.matrix()).cwiseAbs().maxCoeff(), 1e-9);
  // Doubling every weight changes nothing; the weighted FRE is a weighted mean.
  std::vector<double> w2 = w;
  for (double& x : w2) x *= 2;
  EXPECT_NEAR(fit_rigid(src, dst, w2).fre_rms, fit.fre_rms, 1e-12);
}

TEST(RigidFit, WeightedFreMatchesDefinition) {
  std::vector<Vector3d> src = {{0, 0, 0}, {10, 0, 0}, {0, 10, 0}, {0, 0, 10}};
  std::vector<Vector3d> dst = src;
  dst[0] += Vector3d(0.3, -0.2, 0.1);
  std::vector<double> w = {3, 1, 1, 2};
  const auto fit = fit_rigid(src, dst, w);
  double e2 = 0, ws = 0;
  for (std::size_t i = 0; i < src.size(); ++i) {
    e2 += w[i] * (fit.target_from_source * src[i] - dst[i]).squaredNorm();
    ws += w[i];
  }
  EXPECT_NEAR(fit.fre_rms, std::sqrt(e2 / ws), 1e-12);
}

void expect_refused(const std::vector<Vector3d>& src, const std::vector<Vector3d>& dst,
                    const std::string& fragment, std::vector<double> w = {}) {
  try {
    fit_rigid(src, dst, w, "pattern.csv");
    FAIL() << "accepted " << fragment;
  } catch (const orthosim::InputError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("pattern.csv: "), std::string::npos) << what;
    EXPECT_NE(what.find(fragment), std::string::npos) << what;
  }
}

TEST(RigidFit, RefusesDegenerateInput) {
  expect_refused({{0, 0, 0}, {1, 0, 0}}, {{0, 0, 0}, {1, 0, 0}}, "at least 3 points");
  expect_refused({{0, 0, 0}, {1, 0, 0}, {2, 0, 0}, {5, 0, 0}}, {{0, 0, 0}, {0, 1, 0}, {0, 2, 0}, {0, 5, 0}},
                 "collinear");
  const Vector3d p(10, 20, 30);
  expect_refused({p, p, p, p}, {p, p, p, p}, "coincident");
  expect_refused({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, {{0, 0, 0}, {1, 0, 0}}, "paired");
  expect_refused({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}}, {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}},
                 "at least 3 points", {1, 1, 0, 0});
  expect_refused({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, "negative",
                 {1, -1, 1});
}

}  // namespace
