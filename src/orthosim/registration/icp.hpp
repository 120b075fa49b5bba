#pragma once
// Iterative closest point (Besl & McKay 1992; Fig. 4-1, steps 1–5), shaped like Open3D's
// pipelines/registration: a criteria struct in, a result struct out, no global state.
// Correspondences are exact closest points on the model's triangles (spatial/point_mesh_query).
#include <span>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "orthosim/spatial/point_mesh_query.hpp"

namespace orthosim::registration {

/// How ICP moves from one pose to the next (step 3 of Fig. 4-1). All three stop at the same
/// poses: those where the paired least-squares fit to the closest points is the current pose,
/// i.e. the stationary points of the sum of squared point-to-surface distances.
enum class IcpStep {
  /// Fig. 4-1 exactly: the paired least-squares rigid fit of the points to their closest
  /// points. Converges linearly: the points creep along the surface (a 3°/3 mm offset is not
  /// recovered to 0.01° in 100 iterations).
  point_to_point,
  /// The point-to-point fit as a fixed-point map on the pose, Anderson-accelerated (Pavlov et
  /// al. 2018, "AA-ICP"): the last `anderson_depth` steps are mixed.
  anderson,
  /// A Gauss–Newton step on the point-to-surface distances themselves: each point's residual
  /// is measured along the distance's gradient (q − x)/|q − x|, the point-to-plane step of
  /// Chen & Medioni (1992) with the exact closest point's direction as the normal. Far from
  /// the surface it moves the points onto it in one step where the point-to-point fit creeps;
  /// near the minimum it converges as fast as the residuals allow. Once the safeguard rejects
  /// one of its steps (the surface curves strongly within the residuals) the registration
  /// goes on with `anderson`. The default.
  gauss_newton,
};

struct IcpCriteria {
  /// The largest anderson_depth. The pose has six parameters, so beyond six previous steps the
  /// differences mixed by Anderson are linearly dependent and add nothing; the bound lets the
  /// mixing live in fixed-size storage (no allocation per iteration).
  static constexpr int kMaxAndersonDepth = 8;
  int max_iterations = 100;
  /// Stop when |RMS_k − RMS_{k−1}| falls below this (mm; §4.2: 1e-5).
  double rms_change_mm = 1e-5;
  /// Every step but point_to_point is safeguarded: a pose whose RMS is worse than the last
  /// accepted one is replaced by the plain point-to-point step from that pose.
  IcpStep step = IcpStep::gauss_newton;
  int anderson_depth = 5;  ///< previous steps mixed by IcpStep::anderson, 1..kMaxAndersonDepth
  /// Answer settled points from their remembered neighbourhood (spatial::NeighbourhoodCache).
  /// Exact either way: a speed switch only (docs/registration.md, "Closest points").
  bool neighbourhood_cache = true;
  /// How far beyond a settled point's distance its neighbourhood reaches (mm, ≥ 0).
  double neighbourhood_margin_mm = 0.5;
  /// A point that has built its neighbourhood this many times since its cache was last cleared
  /// (once per Monte-Carlo trial) slides along the surface rather than coming back: its later
  /// queries go through the candidate grid (or the hierarchy without it). ≥ 0.
  int neighbourhood_rebuilds = 2;
  /// Answer through the model's candidate grid (PointMeshQuery::closest_point_near) where the
  /// neighbourhood cache does not, rather than through the warm-started hierarchy. Exact
  /// either way: a speed switch only.
  bool candidate_grid = true;
  /// Throws InputError naming the first field out of range ("IcpCriteria::anderson_depth: …").
  void validate() const;
  bool operator==(const IcpCriteria&) const = default;
};

/// "point-to-point", "anderson", "gauss-newton" (as the CLI and study files spell them).
const char* icp_step_name(IcpStep step);
/// The step named `name`; throws InputError naming `source` for any other name.
IcpStep parse_icp_step(const std::string& name, const std::string& source);

struct IcpResult {
  /// model_from_points: maps the registration points onto the model.
  Eigen::Isometry3d transformation = Eigen::Isometry3d::Identity();
  /// RMS distance (mm) from the transformed points to the model surface.
  double rms = 0;
  int iterations = 0;
  /// Closest-point passes over all the points: one per iteration, plus one for each
  /// guarded pose the safeguard rejected (the cost of the registration: ≈ all its time).
  int correspondence_passes = 0;
  bool converged = false;
};

/// Reusable per-thread buffers so that repeated registrations do not allocate.
struct IcpWorkspace {
  std::vector<Eigen::Vector3d> closest;
  std::vector<Eigen::Vector3d> moved;  ///< the points at the pose of the last pass
  /// The closest points behind the last Gauss–Newton step, kept for the safeguard's plain step.
  std::vector<Eigen::Vector3d> step_closest;
  /// One neighbourhood per registration point; kept between calls, since the starts and the
  /// Monte-Carlo iterations revisit the same places (exactness does not depend on it).
  std::vector<spatial::NeighbourhoodCache> neighbourhoods;
  std::vector<Eigen::Matrix<double, 6, 1>> g_history, f_history;
};

/// Registers `points` (e.g. camera coordinates) onto `model`, starting from `initial`
/// (model_from_points). Step 1–2: closest triangle and point per registration point; 3: the
/// next pose (criteria.step: the paired least-squares rigid fit of the original points to
/// those closest points, accelerated or not, or a Gauss–Newton step on their distances);
/// 4: transform and RMS; 5: repeat until the RMS change is below the criteria or the
/// iteration limit.
/// The RMS of each iteration is measured at correspondence time: the distance from the current
/// pose's points to their closest surface points.
/// The points must be registrable (≥ 3, not collinear): check_registrable first.
IcpResult icp(const spatial::PointMeshQuery& model, std::span<const Eigen::Vector3d> points,
              const Eigen::Isometry3d& initial, const IcpCriteria& criteria, IcpWorkspace& workspace);

/// Convenience overload with its own workspace.
IcpResult icp(const spatial::PointMeshQuery& model, std::span<const Eigen::Vector3d> points,
              const Eigen::Isometry3d& initial = Eigen::Isometry3d::Identity(),
              const IcpCriteria& criteria = {});

/// RMS distance (mm) from `transform * points` to the surface.
double rms_to_surface(const spatial::PointMeshQuery& model, std::span<const Eigen::Vector3d> points,
                      const Eigen::Isometry3d& transform);

}  // namespace orthosim::registration
