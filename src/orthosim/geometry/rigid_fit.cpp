#include "orthosim/geometry/rigid_fit.hpp"

#include <cmath>
#include <string>

#include <Eigen/SVD>

#include "orthosim/core/error.hpp"

namespace orthosim::geometry {

namespace {
// Ratio of the second to the first principal spread below which a point set is a line.
constexpr double kCollinearRatio = 1e-10;
}  // namespace

RigidFitResult fit_rigid(std::span<const Eigen::Vector3d> source,
                         std::span<const Eigen::Vector3d> target, std::span<const double> weights,
                         std::string_view source_name_view) {
  auto source_name = [&] { return std::string(source_name_view); };
  const std::size_t n = source.size();
  if (target.size() != n) {
    throw InputError(source_name(), "rigid fit needs paired points: " + std::to_string(n) +
                                      " source vs " + std::to_string(target.size()) + " target");
  }
  if (!weights.empty() && weights.size() != n) {
    throw InputError(source_name(), "rigid fit has " + std::to_string(weights.size()) +
                                      " weights for " + std::to_string(n) + " point pairs");
  }
  auto w_of = [&](std::size_t i) { return weights.empty() ? 1.0 : weights[i]; };

  double wsum = 0;
  std::size_t used = 0;
  Eigen::Vector3d cs = Eigen::Vector3d::Zero(), ct = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    const double w = w_of(i);
    if (!(w >= 0.0) || !std::isfinite(w)) {
      throw InputError(source_name(), "weight " + std::to_string(i) + " is negative or not finite");
    }
    if (!source[i].allFinite() || !target[i].allFinite()) {
      throw InputError(source_name(), "point pair " + std::to_string(i) + " has a non-finite coordinate");
    }
    if (w > 0.0) ++used;
    wsum += w;
    cs += w * source[i];
    ct += w * target[i];
  }
  if (used < 3) {
    throw InputError(source_name(), "rigid fit needs at least 3 points, got " + std::to_string(used));
  }
  cs /= wsum;
  ct /= wsum;

  // Weighted cross-covariance H = Σ w (s − s̄)(t − t̄)ᵀ and the source scatter (its trace and
  // the principal spreads decide coincident / collinear input).
  Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d ss = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d tt = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    const double w = w_of(i);
    if (w == 0.0) continue;
    const Eigen::Vector3d ds = source[i] - cs;
    const Eigen::Vector3d dt = target[i] - ct;
    h.noalias() += (w * ds) * dt.transpose();
    ss.noalias() += (w * ds) * ds.transpose();
    tt.noalias() += (w * dt) * dt.transpose();
  }
  auto check_spread = [&](const Eigen::Matrix3d& scatter, const Eigen::Vector3d& centroid,
                          const char* which) {
    // Coincident: the spread is rounding noise against the coordinates' magnitude.
    const double scale2 = 1.0 + centroid.squaredNorm();
    if (!(scatter.trace() / wsum > 1e-20 * scale2)) {
      throw InputError(source_name(), std::string("rigid fit: the ") + which + " points are coincident");
    }
    Eigen::JacobiSVD<Eigen::Matrix3d> sv(scatter);
    const Eigen::Vector3d s = sv.singularValues();  // descending
    if (!(s(1) > kCollinearRatio * s(0))) {
      throw InputError(source_name(), std::string("rigid fit: the ") + which +
                                        " points are collinear (rotation about their line is undetermined)");
    }
  };
  check_spread(ss, cs, "source");
  check_spread(tt, ct, "target");

  // R = V diag(1, 1, det(V Uᵀ)) Uᵀ for H = U Σ Vᵀ: the proper rotation maximising tr(R H).
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Matrix3d& u = svd.matrixU();
  const Eigen::Matrix3d& v = svd.matrixV();
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  if ((v * u.transpose()).determinant() < 0.0) d(2, 2) = -1.0;
  const Eigen::Matrix3d r = v * d * u.transpose();

  RigidFitResult result;
  result.target_from_source.linear() = r;
  result.target_from_source.translation() = ct - r * cs;
  double e2 = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const double w = w_of(i);
    if (w == 0.0) continue;
    e2 += w * (result.target_from_source * source[i] - target[i]).squaredNorm();
  }
  result.fre_rms = std::sqrt(e2 / wsum);
  return result;
}

}  // namespace orthosim::geometry
