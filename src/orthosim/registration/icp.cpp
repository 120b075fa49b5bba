#include "orthosim/registration/icp.hpp"

#include <cmath>
#include <limits>

#include <Eigen/QR>

#include "orthosim/geometry/rigid_fit.hpp"

namespace orthosim::registration {

namespace {
using Vector6d = Eigen::Matrix<double, 6, 1>;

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
}  // namespace

IcpResult icp(const spatial::PointMeshQuery& model, std::span<const Eigen::Vector3d> points,
              const Eigen::Isometry3d& initial, const IcpCriteria& criteria, IcpWorkspace& ws) {
  const std::size_t n = points.size();
  ws.closest.resize(n);
  if (ws.neighbourhoods.size() < n) ws.neighbourhoods.resize(n);
  ws.g_history.clear();
  ws.f_history.clear();
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& p : points) c += p;
  c /= static_cast<double>(n);

  IcpResult result;
  // Steps 1–2 for pose t: closest facet and point of each transformed point (through the
  // point's remembered neighbourhood: points move little between iterations); returns the RMS
  // distance to the surface.
  auto correspond = [&](const Eigen::Isometry3d& t) {
    ++result.correspondence_passes;
    double e2 = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d q = t * points[i];
      spatial::NeighbourhoodCache& cache = ws.neighbourhoods[i];
      const spatial::MeshPointResult r =
          criteria.neighbourhood_cache ? model.closest_point(q, cache, 0.25)
          : criteria.candidate_grid    ? model.closest_point_near(q, cache.last_triangle)
                                       : model.closest_point(q, cache.last_triangle);
      cache.last_triangle = r.triangle;
      ws.closest[i] = r.point;
      e2 += r.squared_distance;
    }
    return std::sqrt(e2 / static_cast<double>(n));
  };

  Eigen::Isometry3d pose = initial;
  Vector6d u = parameters_of(pose, c);
  Vector6d last_plain = u;  // the plain ICP step behind the current (maybe accelerated) pose
  bool accelerated = false;
  double previous = std::numeric_limits<double>::infinity();
  const int depth = std::max(1, criteria.anderson_depth);
  for (int it = 1; it <= criteria.max_iterations; ++it) {
    double rms = correspond(pose);
    if (accelerated && rms > previous) {
      // Safeguard: the extrapolated pose is worse; take the plain step instead and restart
      // the history.
      u = last_plain;
      pose = transform_of(u, c);
      rms = correspond(pose);
      ws.g_history.clear();
      ws.f_history.clear();
    }
    result.transformation = pose;
    result.rms = rms;
    result.iterations = it;
    // Step 5 (checked for the current pose before the next fit).
    if (std::abs(previous - rms) < criteria.rms_change_mm) {
      result.converged = true;
      break;
    }
    previous = rms;
    // Steps 3–4: least squares between the registration points and their closest points.
    const geometry::RigidFitResult fit = geometry::fit_rigid(points, ws.closest, {}, "ICP");
    const Vector6d g = parameters_of(fit.target_from_source, c);
    last_plain = g;
    accelerated = false;
    Vector6d next = g;
    if (criteria.accelerate) {
      ws.g_history.push_back(g);
      ws.f_history.push_back(g - u);
      if (static_cast<int>(ws.g_history.size()) > depth + 1) {
        ws.g_history.erase(ws.g_history.begin());
        ws.f_history.erase(ws.f_history.begin());
      }
      const int m = static_cast<int>(ws.g_history.size()) - 1;
      if (m >= 1) {
        // Anderson (type II, Walker & Ni 2011): minimise |f_k − ΔF γ|, next = g_k − ΔG γ.
        Eigen::Matrix<double, 6, Eigen::Dynamic, 0, 6, 8> df(6, m), dg(6, m);
        for (int j = 0; j < m; ++j) {
          df.col(j) = ws.f_history[static_cast<std::size_t>(j + 1)] - ws.f_history[static_cast<std::size_t>(j)];
          dg.col(j) = ws.g_history[static_cast<std::size_t>(j + 1)] - ws.g_history[static_cast<std::size_t>(j)];
        }
        const Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 8, 1> gamma =
            df.colPivHouseholderQr().solve(ws.f_history.back());
        if (gamma.allFinite()) {
          next = g - dg * gamma;
          accelerated = true;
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
