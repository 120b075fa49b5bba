#include "orthosim/registration/icp.hpp"

#include <cmath>
#include <limits>
#include <optional>
#include <string>
#include <utility>

#include <Eigen/Cholesky>
#include <Eigen/QR>

#include "orthosim/core/error.hpp"
#include "orthosim/geometry/rigid_fit.hpp"

namespace orthosim::registration {

namespace {
using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;

// Pose parameters for the acceleration: the rotation vector of R and the image of the points'
// centroid c (not the translation, which couples with R through the frame's origin).
Vector6d parameters_of(const Eigen::Isometry3d& t, const Eigen::Vector3d& c) {
  const Eigen::AngleAxisd aa(t.linear());
  Vector6d u;
  u.head<3>() = aa.angle() * aa.axis();
  u.tail<3>() = t * c;
  return u;
}

Eigen::Isometry3d transform_of(const Vector6d& u, const Eigen::Vector3d& c) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  const Eigen::Vector3d w = u.head<3>();
  const double angle = w.norm();
  if (angle > 0.0) t.linear() = Eigen::AngleAxisd(angle, w / angle).toRotationMatrix();
  t.translation() = u.tail<3>() - t.linear() * c;
  return t;
}

// One Gauss–Newton step on E = Σ d_i², d_i the distance from the moved point q_i to its
// closest surface point x_i, each residual linearised along its gradient n_i = (q_i − x_i)/d_i:
//   min over (ω, τ) of Σ (n_i·(ω × (q_i − m) + τ) + d_i)²,   m the moved points' centroid.
// Its fixed points (zero step) are those of the point-to-point fit: Σ d_i n_i = 0 and
// Σ (q_i − m) × d_i n_i = 0 are the conditions for the fit to return the current pose.
// Returns the increment, applied after the current pose; nothing when the step is not finite.
std::optional<Eigen::Isometry3d> gauss_newton_step(std::span<const Eigen::Vector3d> moved,
                                                   std::span<const Eigen::Vector3d> closest) {
  const std::size_t n = moved.size();
  Eigen::Vector3d m = Eigen::Vector3d::Zero();
  for (const auto& q : moved) m += q;
  m /= static_cast<double>(n);
  double lever2 = 0;
  for (const auto& q : moved) lever2 += (q - m).squaredNorm();
  const double lever = std::sqrt(lever2 / static_cast<double>(n));
  if (!(lever > 0)) return std::nullopt;
  // The rotation unknowns are scaled by the lever arm, so that all six columns are in mm.
  Matrix6d a = Matrix6d::Zero();
  Vector6d b = Vector6d::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d r = moved[i] - closest[i];
    const double d = r.norm();
    if (!(d > 0)) continue;  // on the surface: no residual and no gradient
    const Eigen::Vector3d normal = r / d;
    Vector6d row;
    row.head<3>() = (moved[i] - m).cross(normal) / lever;
    row.tail<3>() = normal;
    a.selfadjointView<Eigen::Lower>().rankUpdate(row);
    b -= d * row;
  }
  a = a.selfadjointView<Eigen::Lower>();
  // Keeps the system positive definite. A direction that no residual constrains (sliding over
  // a sphere) has a zero right-hand side too, so it gets no motion, not an arbitrary one;
  // 1e-6 per point is far below the constrained directions' ≈ n/3.
  a.diagonal().array() += 1e-6 * static_cast<double>(n);
  const Vector6d x = a.ldlt().solve(b);
  if (!x.allFinite()) return std::nullopt;
  const Eigen::Vector3d w = x.head<3>() / lever;
  Eigen::Isometry3d step = Eigen::Isometry3d::Identity();
  const double angle = w.norm();
  if (angle > 0) step.linear() = Eigen::AngleAxisd(angle, w / angle).toRotationMatrix();
  step.translation() = m + x.tail<3>() - step.linear() * m;
  return step;
}
}  // namespace

const char* icp_step_name(IcpStep step) {
  switch (step) {
    case IcpStep::point_to_point: return "point-to-point";
    case IcpStep::anderson: return "anderson";
    case IcpStep::gauss_newton: return "gauss-newton";
  }
  return "?";
}

IcpStep parse_icp_step(const std::string& name, const std::string& source) {
  for (IcpStep s : {IcpStep::point_to_point, IcpStep::anderson, IcpStep::gauss_newton}) {
    if (name == icp_step_name(s)) return s;
  }
  throw InputError(source, "unknown ICP step '" + name + "' (expected point-to-point, anderson or gauss-newton)");
}

void IcpCriteria::validate() const {
  if (max_iterations < 1) {
    throw InputError("IcpCriteria::max_iterations", "must be ≥ 1 (got " + std::to_string(max_iterations) + ")");
  }
  if (!(rms_change_mm >= 0) || !std::isfinite(rms_change_mm)) {
    throw InputError("IcpCriteria::rms_change_mm", "must be finite and ≥ 0");
  }
  if (step != IcpStep::point_to_point && step != IcpStep::anderson && step != IcpStep::gauss_newton) {
    throw InputError("IcpCriteria::step", "is not an IcpStep");
  }
  if (anderson_depth < 1 || anderson_depth > kMaxAndersonDepth) {
    throw InputError("IcpCriteria::anderson_depth", "must be from 1 to " + std::to_string(kMaxAndersonDepth) +
                                                        " (got " + std::to_string(anderson_depth) + ")");
  }
  if (!(neighbourhood_margin_mm >= 0) || !std::isfinite(neighbourhood_margin_mm)) {
    throw InputError("IcpCriteria::neighbourhood_margin_mm", "must be finite and ≥ 0");
  }
  if (neighbourhood_rebuilds < 0) {
    throw InputError("IcpCriteria::neighbourhood_rebuilds",
                     "must be ≥ 0 (got " + std::to_string(neighbourhood_rebuilds) + ")");
  }
}

IcpResult icp(const spatial::PointMeshQuery& model, std::span<const Eigen::Vector3d> points,
              const Eigen::Isometry3d& initial, const IcpCriteria& criteria, IcpWorkspace& ws) {
  criteria.validate();
  const std::size_t n = points.size();
  ws.closest.resize(n);
  ws.moved.resize(n);
  ws.step_closest.resize(n);
  if (ws.neighbourhoods.size() < n) ws.neighbourhoods.resize(n);
  ws.g_history.clear();
  ws.f_history.clear();
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& p : points) c += p;
  c /= static_cast<double>(n);

  IcpResult result;
  const spatial::TrackedQueryPolicy policy{criteria.neighbourhood_cache, criteria.neighbourhood_margin_mm,
                                           criteria.neighbourhood_rebuilds, criteria.candidate_grid};
  // Steps 1–2 for pose t: closest facet and point of each transformed point (through the
  // point's remembered neighbourhood: points move little between iterations); returns the RMS
  // distance to the surface.
  auto correspond = [&](const Eigen::Isometry3d& t) {
    ++result.correspondence_passes;
    double e2 = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d q = t * points[i];
      ws.moved[i] = q;
      const spatial::MeshPointResult r = model.closest_point_tracked(q, ws.neighbourhoods[i], policy);
      ws.closest[i] = r.point;
      e2 += r.squared_distance;
    }
    return std::sqrt(e2 / static_cast<double>(n));
  };
  // Step 3 of Fig. 4-1: least squares between the registration points and their closest points.
  auto plain_step = [&](std::span<const Eigen::Vector3d> closest) {
    return parameters_of(geometry::fit_rigid(points, closest, {}, "ICP").target_from_source, c);
  };

  Eigen::Isometry3d pose = initial;
  Vector6d u = parameters_of(pose, c);
  // The current pose came from a guarded step (Anderson or Gauss–Newton). Its plain
  // alternative is `last_plain`, or, after a Gauss–Newton step, the fit to ws.step_closest
  // (made only when the safeguard needs it: it rarely does).
  bool guarded = false;
  bool plain_pending = false;
  // Gauss–Newton until the safeguard first rejects one of its steps, then Anderson: where the
  // surface curves strongly within the residuals (a point 0.3 mm off a crest of 1 mm radius),
  // the linearised distances overshoot step after step, and every rejected step costs a pass.
  IcpStep step = criteria.step;
  Vector6d last_plain = u;
  double previous = std::numeric_limits<double>::infinity();
  const int depth = criteria.anderson_depth;
  for (int it = 1; it <= criteria.max_iterations; ++it) {
    double rms = correspond(pose);
    if (guarded && rms > previous) {
      // Safeguard: the guarded pose is worse; take the plain step instead and restart the
      // acceleration's history.
      u = plain_pending ? plain_step(ws.step_closest) : last_plain;
      if (step == IcpStep::gauss_newton) step = IcpStep::anderson;
      pose = transform_of(u, c);
      rms = correspond(pose);
      ws.g_history.clear();
      ws.f_history.clear();
    }
    result.transformation = pose;
    result.rms = rms;
    result.iterations = it;
    // Step 5 (checked for the current pose before the next step).
    if (std::abs(previous - rms) < criteria.rms_change_mm) {
      result.converged = true;
      break;
    }
    previous = rms;
    guarded = false;
    plain_pending = false;
    if (step == IcpStep::gauss_newton) {
      if (const std::optional<Eigen::Isometry3d> increment = gauss_newton_step(ws.moved, ws.closest)) {
        // Keep these closest points for the safeguard's plain step; the next pass refills
        // the other buffer.
        std::swap(ws.closest, ws.step_closest);
        guarded = true;
        plain_pending = true;
        u = parameters_of(*increment * pose, c);
        pose = transform_of(u, c);
        continue;
      }
    }
    // Steps 3–4: the plain fit, then Anderson's extrapolation from it (IcpStep::anderson).
    const Vector6d g = plain_step(ws.closest);
    last_plain = g;
    Vector6d next = g;
    if (step == IcpStep::anderson) {
      ws.g_history.push_back(g);
      ws.f_history.push_back(g - u);
      if (static_cast<int>(ws.g_history.size()) > depth + 1) {
        ws.g_history.erase(ws.g_history.begin());
        ws.f_history.erase(ws.f_history.begin());
      }
      const int m = static_cast<int>(ws.g_history.size()) - 1;
      if (m >= 1) {
        // Anderson (type II, Walker & Ni 2011): minimise |f_k − ΔF γ|, next = g_k − ΔG γ.
        constexpr int kCols = IcpCriteria::kMaxAndersonDepth;  // m ≤ depth ≤ kCols (validate)
        Eigen::Matrix<double, 6, Eigen::Dynamic, 0, 6, kCols> df(6, m), dg(6, m);
        for (int j = 0; j < m; ++j) {
          df.col(j) = ws.f_history[static_cast<std::size_t>(j + 1)] - ws.f_history[static_cast<std::size_t>(j)];
          dg.col(j) = ws.g_history[static_cast<std::size_t>(j + 1)] - ws.g_history[static_cast<std::size_t>(j)];
        }
        const Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kCols, 1> gamma =
            df.colPivHouseholderQr().solve(ws.f_history.back());
        if (gamma.allFinite()) {
          next = g - dg * gamma;
          guarded = true;
        }
      }
    }
    u = next;
    pose = transform_of(u, c);
  }
  return result;
}

IcpResult icp(const spatial::PointMeshQuery& model, std::span<const Eigen::Vector3d> points,
              const Eigen::Isometry3d& initial, const IcpCriteria& criteria) {
  IcpWorkspace ws;
  return icp(model, points, initial, criteria, ws);
}

double rms_to_surface(const spatial::PointMeshQuery& model, std::span<const Eigen::Vector3d> points,
                      const Eigen::Isometry3d& transform) {
  double e2 = 0;
  for (const auto& p : points) e2 += model.closest_point(transform * p).squared_distance;
  return points.empty() ? 0.0 : std::sqrt(e2 / static_cast<double>(points.size()));
}

}  // namespace orthosim::registration
