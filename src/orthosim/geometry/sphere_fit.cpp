#include "orthosim/geometry/sphere_fit.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Dense>

#include "orthosim/core/error.hpp"

namespace orthosim::geometry {
namespace {

// Relative thickness below which a point set counts as coplanar (or collinear): the ratio of
// the smallest to the largest principal standard deviation. Rounding noise on exactly planar
// input sits near 1e-16; any physically sampled cap is many orders of magnitude above 1e-9.
constexpr double kDegenerateRatio = 1e-9;

struct Shape {
  Eigen::Vector3d mean;
  Eigen::Matrix3d axes;    // columns: principal directions, ascending spread
  Eigen::Vector3d spread;  // principal standard deviations, ascending
};

void check_points(const std::vector<Eigen::Vector3d>& points, const SphereFitOptions& options) {
  if (points.size() < 4) {
    throw InputError(options.source,
                     "sphere fit needs at least 4 points, got " + std::to_string(points.size()));
  }
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (!points[i].allFinite()) {
      throw InputError(options.source, "point " + std::to_string(i) + " is not finite");
    }
  }
}

Shape shape_of(const std::vector<Eigen::Vector3d>& points) {
  Shape s;
  s.mean.setZero();
  for (const auto& p : points) s.mean += p;
  s.mean /= static_cast<double>(points.size());
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (const auto& p : points) scatter += (p - s.mean) * (p - s.mean).transpose();
  scatter /= static_cast<double>(points.size());
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(scatter);
  s.axes = eig.eigenvectors();
  s.spread = eig.eigenvalues().cwiseMax(0.0).cwiseSqrt();
  return s;
}

bool coplanar(const Shape& s) { return s.spread(0) <= kDegenerateRatio * s.spread(2); }
bool collinear(const Shape& s) { return s.spread(1) <= kDegenerateRatio * s.spread(2); }

// Algebraic fit on centred coordinates q = p − mean: |q|² = 2 c'·q + k, r² = k + |c'|².
// Requires a non-coplanar set (the 4×4 normal matrix is then regular).
SphereFit algebraic(const std::vector<Eigen::Vector3d>& points, const Shape& s) {
  const auto n = static_cast<Eigen::Index>(points.size());
  Eigen::MatrixXd a(n, 4);
  Eigen::VectorXd b(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Vector3d q = points[static_cast<std::size_t>(i)] - s.mean;
    a.row(i) << 2.0 * q.transpose(), 1.0;
    b(i) = q.squaredNorm();
  }
  const Eigen::Vector4d x = a.colPivHouseholderQr().solve(b);
  SphereFit fit;
  fit.centre = s.mean + x.head<3>();
  fit.radius = std::sqrt(std::max(0.0, x(3) + x.head<3>().squaredNorm()));
  fit.rms = sphere_rms(points, fit.centre, fit.radius);
  fit.converged = true;
  return fit;
}

// Levenberg–Marquardt on Σ (|p_i − c| − r)², over (c, r) when N = 4 or c alone when N = 3.
// Marquardt's diagonal scaling; λ ÷10 after an accepted step and ×10 after a rejected one.
template <int N>
SphereFit refine(const std::vector<Eigen::Vector3d>& points, Eigen::Vector3d centre,
                 double radius, const SphereFitOptions& options) {
  using Vec = Eigen::Matrix<double, N, 1>;
  using Mat = Eigen::Matrix<double, N, N>;
  Vec x;
  x.template head<3>() = centre;
  if constexpr (N == 4) x(3) = radius;

  // Cost, gradient and Gauss–Newton matrix at x.
  auto evaluate = [&](const Vec& at, Mat* jtj, Vec* jtr) {
    const Eigen::Vector3d c = at.template head<3>();
    const double r = N == 4 ? at(N - 1) : radius;
    double cost = 0.0;
    if (jtj) jtj->setZero();
    if (jtr) jtr->setZero();
    for (const auto& p : points) {
      const Eigen::Vector3d v = p - c;
      const double d = v.norm();
      const double e = d - r;
      cost += e * e;
      if (jtj) {
        Vec row;
        // ∂e/∂c = −v/d; undefined for a point at the centre, which then contributes no slope.
        row.template head<3>() = d > 0.0 ? Eigen::Vector3d(-v / d) : Eigen::Vector3d::Zero();
        if constexpr (N == 4) row(3) = -1.0;
        *jtj += row * row.transpose();
        *jtr += row * e;
      }
    }
    return cost;
  };

  Mat jtj;
  Vec jtr;
  double cost = evaluate(x, &jtj, &jtr);
  double lambda = 1e-3;
  SphereFit fit;
  int it = 0;
  for (; it < options.max_iterations; ++it) {
    Mat damped = jtj;
    for (int k = 0; k < N; ++k) damped(k, k) += lambda * std::max(jtj(k, k), 1e-12);
    const Vec step = damped.ldlt().solve(-jtr);
    if (!step.allFinite()) break;
    const Vec trial = x + step;
    const double trial_cost = evaluate(trial, nullptr, nullptr);
    if (trial_cost < cost) {
      const double reduction = cost - trial_cost;
      x = trial;
      const double previous = cost;
      cost = evaluate(x, &jtj, &jtr);
      lambda = std::max(lambda / 10.0, 1e-12);
      if (step.norm() <= options.tolerance * (x.norm() + options.tolerance) ||
          reduction <= options.tolerance * previous) {
        fit.converged = true;
        ++it;
        break;
      }
    } else {
      lambda *= 10.0;
      // No decrease even with a vanishing step: x is a minimum to working precision.
      if (lambda > 1e12 || step.norm() <= options.tolerance * (x.norm() + options.tolerance)) {
        fit.converged = true;
        ++it;
        break;
      }
    }
  }
  fit.centre = x.template head<3>();
  fit.radius = N == 4 ? x(N - 1) : radius;
  fit.iterations = it;
  fit.rms = sphere_rms(points, fit.centre, fit.radius);
  return fit;
}

}  // namespace

double sphere_rms(const std::vector<Eigen::Vector3d>& points, const Eigen::Vector3d& centre,
                  double radius) {
  if (points.empty()) return 0.0;
  double sum = 0.0;
  for (const auto& p : points) {
    const double e = (p - centre).norm() - radius;
    sum += e * e;
  }
  return std::sqrt(sum / static_cast<double>(points.size()));
}

SphereFit fit_sphere_algebraic(const std::vector<Eigen::Vector3d>& points,
                               const SphereFitOptions& options) {
  check_points(points, options);
  const Shape s = shape_of(points);
  if (coplanar(s)) {
    throw InputError(options.source,
                     "sphere fit with a free radius needs points that are not all coplanar");
  }
  return algebraic(points, s);
}

SphereFit fit_sphere(const std::vector<Eigen::Vector3d>& points, const SphereFitOptions& options) {
  check_points(points, options);
  const Shape s = shape_of(points);
  if (coplanar(s)) {
    throw InputError(options.source,
                     "sphere fit with a free radius needs points that are not all coplanar");
  }
  const SphereFit start = algebraic(points, s);
  const Eigen::Vector3d c0 = options.initial_centre.value_or(start.centre);
  const double r0 = options.initial_centre ? (s.mean - c0).norm() : start.radius;
  return refine<4>(points, c0, r0, options);
}

SphereFit fit_sphere_fixed_radius(const std::vector<Eigen::Vector3d>& points, double radius,
                                  const SphereFitOptions& options) {
  check_points(points, options);
  if (!(radius > 0.0) || !std::isfinite(radius)) {
    throw InputError(options.source, "sphere radius must be positive and finite");
  }
  const Shape s = shape_of(points);
  if (s.spread(2) == 0.0 || collinear(s)) {
    throw InputError(options.source,
                     "sphere fit with a fixed radius needs points that are not all collinear");
  }
  Eigen::Vector3d c0;
  if (options.initial_centre) {
    c0 = *options.initial_centre;
  } else if (coplanar(s)) {
    // A planar circle lies on two mirror spheres of radius r: refuse to guess between them.
    throw InputError(options.source,
                     "coplanar points lie on two mirror spheres of the given radius; give an "
                     "initial centre to choose one");
  } else {
    c0 = algebraic(points, s).centre;
  }
  if (coplanar(s)) {
    // Start from the in-plane circle centre, on the side of the given initial centre.
    const Eigen::Vector3d normal = s.axes.col(0);
    double h2 = radius * radius;
    double mean_r2 = 0.0;
    for (const auto& p : points) mean_r2 += (p - s.mean).squaredNorm();
    mean_r2 /= static_cast<double>(points.size());
    h2 -= mean_r2;
    const double side = (c0 - s.mean).dot(normal) >= 0.0 ? 1.0 : -1.0;
    c0 = s.mean + side * std::sqrt(std::max(h2, 0.0)) * normal;
  }
  return refine<3>(points, c0, radius, options);
}

}  // namespace orthosim::geometry
