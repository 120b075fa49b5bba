#include "orthosim/geometry/sphere_fit.hpp"

#include <cmath>
#include <numbers>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "orthosim/core/error.hpp"
#include "orthosim/core/random.hpp"

namespace orthosim::geometry {
namespace {

const Eigen::Vector3d kCentre(12.5, -40.25, 310.0);
constexpr double kRadius = 25.35;  // the dissertation's steel sphere phantom (§3.2)

// Points on the cap of half-angle `half_angle_deg` about `axis`, uniform in solid angle, with
// isotropic Gaussian noise of `sigma` mm on each coordinate.
std::vector<Eigen::Vector3d> cap_points(std::size_t n, double half_angle_deg, double sigma,
                                        std::uint64_t seed,
                                        Eigen::Vector3d axis = Eigen::Vector3d(0.3, -0.5, 0.8)) {
  axis.normalize();
  const Eigen::Quaterniond to_axis = Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), axis);
  auto rng = make_stream_rng(seed, 0);
  const double cos_min = std::cos(half_angle_deg * std::numbers::pi / 180.0);
  std::vector<Eigen::Vector3d> points;
  for (std::size_t i = 0; i < n; ++i) {
    const double z = cos_min + (1.0 - cos_min) * uniform01(rng);
    const double phi = 2.0 * std::numbers::pi * uniform01(rng);
    const double s = std::sqrt(std::max(0.0, 1.0 - z * z));
    const Eigen::Vector3d u(s * std::cos(phi), s * std::sin(phi), z);
    Eigen::Vector3d p = kCentre + kRadius * (to_axis * u);
    p += sigma * Eigen::Vector3d(standard_normal(rng), standard_normal(rng), standard_normal(rng));
    points.push_back(p);
  }
  return points;
}

TEST(SphereFit, ExactPointsOnTheWholeSphere) {
  const auto points = cap_points(30, 180.0, 0.0, 1);
  for (const SphereFit& fit :
       {fit_sphere(points), fit_sphere_algebraic(points), fit_sphere_fixed_radius(points, kRadius)}) {
    EXPECT_LT((fit.centre - kCentre).norm(), 1e-9);
    EXPECT_NEAR(fit.radius, kRadius, 1e-9);
    EXPECT_LT(fit.rms, 1e-9);
  }
}

TEST(SphereFit, ExactPointsOnASixtyDegreeCap) {
  // A probe sees a cap: 60° apex angle (30° half angle), 30 points (§3.2, §3.4).
  const auto points = cap_points(30, 30.0, 0.0, 2);
  const SphereFit free = fit_sphere(points);
  EXPECT_LT((free.centre - kCentre).norm(), 1e-8);
  EXPECT_NEAR(free.radius, kRadius, 1e-8);
  EXPECT_TRUE(free.converged);
  const SphereFit fixed = fit_sphere_fixed_radius(points, kRadius);
  EXPECT_LT((fixed.centre - kCentre).norm(), 1e-8);
  EXPECT_DOUBLE_EQ(fixed.radius, kRadius);
}

TEST(SphereFit, MinimumOfFourPointsIsExact) {
  const std::vector<Eigen::Vector3d> points = {
      kCentre + kRadius * Eigen::Vector3d::UnitX(), kCentre + kRadius * Eigen::Vector3d::UnitY(),
      kCentre + kRadius * Eigen::Vector3d::UnitZ(), kCentre - kRadius * Eigen::Vector3d::UnitX()};
  const SphereFit fit = fit_sphere(points);
  EXPECT_LT((fit.centre - kCentre).norm(), 1e-9);
  EXPECT_NEAR(fit.radius, kRadius, 1e-9);
}

TEST(SphereFit, RmsIsEquation3_7) {
  // Two points at distance r + 0.3 and two at r − 0.1 from the centre: sqrt((2·0.09+2·0.01)/4).
  const Eigen::Vector3d c(1, 2, 3);
  const std::vector<Eigen::Vector3d> points = {
      c + (kRadius + 0.3) * Eigen::Vector3d::UnitX(), c + (kRadius + 0.3) * Eigen::Vector3d::UnitY(),
      c + (kRadius - 0.1) * Eigen::Vector3d::UnitZ(), c - (kRadius - 0.1) * Eigen::Vector3d::UnitX()};
  EXPECT_NEAR(sphere_rms(points, c, kRadius), std::sqrt(0.2 / 4.0), 1e-12);
}

TEST(SphereFit, GeometricRefinementLowersTheOrthogonalResidual) {
  const auto points = cap_points(30, 30.0, 0.25, 3);
  const SphereFit algebraic_fit = fit_sphere_algebraic(points);
  const SphereFit refined = fit_sphere(points);
  EXPECT_LE(refined.rms, algebraic_fit.rms + 1e-15);
  // The refined fit is a stationary point of Σ(D_i − r)²: Σ(D_i − r) = 0 (∂/∂r).
  double sum = 0.0;
  for (const auto& p : points) sum += (p - refined.centre).norm() - refined.radius;
  EXPECT_NEAR(sum, 0.0, 1e-8);
}

// Mean centre error over `trials` noisy caps.
double mean_centre_error(double sigma, double half_angle, bool fixed, int trials = 40) {
  double sum = 0.0;
  for (int t = 0; t < trials; ++t) {
    const auto points = cap_points(30, half_angle, sigma, 1000 + static_cast<std::uint64_t>(t));
    const SphereFit fit = fixed ? fit_sphere_fixed_radius(points, kRadius) : fit_sphere(points);
    sum += (fit.centre - kCentre).norm();
  }
  return sum / trials;
}

TEST(SphereFit, NoisyCapErrorGrowsLinearlyWithNoise) {
  // Small-noise regime: the estimator is locally linear, so 4× the noise gives ≈ 4× the error.
  const double low_fixed = mean_centre_error(0.05, 30.0, true);
  const double high_fixed = mean_centre_error(0.2, 30.0, true);
  EXPECT_GT(high_fixed / low_fixed, 3.2);
  EXPECT_LT(high_fixed / low_fixed, 4.8);
  const double low_free = mean_centre_error(0.05, 30.0, false);
  const double high_free = mean_centre_error(0.2, 30.0, false);
  EXPECT_GT(high_free / low_free, 3.0);
  EXPECT_LT(high_free / low_free, 5.0);
  // The known radius is what makes a 60° cap usable: the free radius trades along the axis.
  EXPECT_LT(high_fixed * 2.0, high_free);
}

TEST(SphereFit, NoisyCapAtTrackingNoise) {
  // 0.25 mm per coordinate (the Polaris' RMS, §3.2) on a 60° cap with 30 points.
  const double fixed = mean_centre_error(0.25, 30.0, true);
  EXPECT_LT(fixed, 0.5);
  for (std::uint64_t seed = 0; seed < 5; ++seed) {
    const auto points = cap_points(30, 30.0, 0.25, 50 + seed);
    const SphereFit fit = fit_sphere_fixed_radius(points, kRadius);
    EXPECT_TRUE(fit.converged);
    // The radial residual is one of three noise components: RMS ≈ σ (less the fitted dofs).
    EXPECT_GT(fit.rms, 0.12);
    EXPECT_LT(fit.rms, 0.40);
  }
}

TEST(SphereFit, WholeSphereWithNoiseIsAccurate) {
  const double err = mean_centre_error(0.25, 180.0, false);
  EXPECT_LT(err, 0.15);  // ≈ σ·sqrt(3/N)
}

TEST(SphereFit, RefusesTooFewPoints) {
  const auto points = cap_points(3, 90.0, 0.0, 4);
  EXPECT_THROW(fit_sphere(points), InputError);
  EXPECT_THROW(fit_sphere_fixed_radius(points, kRadius), InputError);
  try {
    SphereFitOptions options;
    options.source = "probe.json";
    fit_sphere(points, options);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("probe.json: sphere fit needs at least 4 points, got 3"),
              std::string::npos);
  }
}

TEST(SphereFit, RefusesCoplanarPointsForAFreeRadius) {
  // A circle of latitude: all points on the sphere, yet the sphere is not determined.
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 12; ++i) {
    const double phi = 2.0 * std::numbers::pi * i / 12.0;
    points.push_back(kCentre + Eigen::Vector3d(20.0 * std::cos(phi), 20.0 * std::sin(phi),
                                               std::sqrt(kRadius * kRadius - 400.0)));
  }
  EXPECT_THROW(fit_sphere(points), InputError);
  EXPECT_THROW(fit_sphere_algebraic(points), InputError);
  // Fixed radius: two mirror solutions; refused without a hint, resolved with one.
  EXPECT_THROW(fit_sphere_fixed_radius(points, kRadius), InputError);
  SphereFitOptions options;
  options.initial_centre = kCentre + Eigen::Vector3d(1.0, -1.0, 2.0);
  const SphereFit fit = fit_sphere_fixed_radius(points, kRadius, options);
  EXPECT_LT((fit.centre - kCentre).norm(), 1e-8);
}

TEST(SphereFit, RefusesCollinearAndNonFinitePoints) {
  std::vector<Eigen::Vector3d> line;
  for (int i = 0; i < 6; ++i) line.emplace_back(i, 2.0 * i, -i);
  EXPECT_THROW(fit_sphere(line), InputError);
  EXPECT_THROW(fit_sphere_fixed_radius(line, kRadius), InputError);
  auto points = cap_points(10, 90.0, 0.0, 5);
  EXPECT_THROW(fit_sphere_fixed_radius(points, -1.0), InputError);
  points[4].y() = std::nan("");
  EXPECT_THROW(fit_sphere(points), InputError);
}

}  // namespace
}  // namespace orthosim::geometry
