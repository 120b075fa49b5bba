#include "orthosim/resection/sphericity.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <tbb/parallel_for.h>

#include "orthosim/anatomy/side.hpp"

namespace orthosim::resection {
namespace {

constexpr double kSphericityDegToRad = M_PI / 180.0;

double wrap_clock_deg(double a) {
  a = std::fmod(a, 360.0);
  return a < 0 ? a + 360.0 : a;
}

}  // namespace

double AlphaProfile::max_alpha_deg() const {
  double m = std::numeric_limits<double>::quiet_NaN();
  for (double a : alpha_deg)
    if (std::isfinite(a) && !(a <= m)) m = a;
  return m;
}

AlphaProfile measure_alpha_profile(const mesh::TriangleMesh& femur, const anatomy::HipFrames& frames,
                                   const std::optional<anatomy::AlphaAngleOptions::Frame>& frame,
                                   const std::string& source, std::optional<double> threshold_mm, int positions) {
  const Eigen::Matrix3d axes = frames.femur_from_femoral_frame.linear();
  const Eigen::Vector3d superior = axes.col(2);
  const Eigen::Vector3d anterior = -anatomy::side_sign(frames.side) * axes.col(1);
  anatomy::AlphaAngleOptions ao;
  ao.source = source;
  ao.frame = frame;
  ao.tolerance_mm = threshold_mm;
  ao.sweep_step_deg = 360.0 / positions;
  const auto r = anatomy::measure_alpha_angle(femur, frames.head_centre_mm, superior, anterior, ao);
  AlphaProfile out;
  out.frame = frame ? *frame : anatomy::AlphaAngleOptions::Frame{r.head_centre, r.head_radius, r.neck_axis};
  out.threshold_mm = r.threshold_mm;
  out.clock = anatomy::ClockFrame::make(out.frame.neck_axis, superior, anterior);
  for (const auto& c : r.sweep) {
    out.clock_deg.push_back(c.clock_h * 30.0);
    out.alpha_deg.push_back(c.alpha_deg);
  }
  return out;
}

double clock_distance_deg(double clock_deg, const std::vector<std::pair<double, double>>& ranges) {
  double best = std::numeric_limits<double>::infinity();
  const double c = wrap_clock_deg(clock_deg);
  for (const auto& [from, to] : ranges) {
    const double a = wrap_clock_deg(from);
    const double width = to - from;
    if (width >= 360.0) return 0.0;
    if (wrap_clock_deg(c - a) <= width) return 0.0;
    best = std::min({best, wrap_clock_deg(a - c), wrap_clock_deg(c - (a + width))});
  }
  return best;
}

SphericityGoal make_sphericity_goal(const AlphaProfile& before, double target_deg,
                                    const std::optional<std::pair<double, double>>& clock_limit_deg) {
  SphericityGoal g;
  g.target_deg = target_deg;
  g.cut_start_deg = target_deg - 1.0;
  g.allowance_mm = 0.5 * before.threshold_mm;
  g.frame = before.frame;
  g.clock = before.clock;
  g.clock_limit_deg = clock_limit_deg;
  const std::size_t n = before.alpha_deg.size();
  if (n == 0) return g;
  auto exceeds = [&](std::size_t i) { return std::isfinite(before.alpha_deg[i]) && before.alpha_deg[i] > target_deg; };
  std::size_t count = 0;
  for (std::size_t i = 0; i < n; ++i) count += exceeds(i) ? 1 : 0;
  const double spacing = 360.0 / static_cast<double>(n);
  if (count == n) {
    g.clock_ranges_deg.push_back({0.0, 360.0});
    return g;
  }
  // Runs of exceeding positions around the circle, starting after a position that does not.
  std::size_t start = 0;
  while (exceeds(start)) ++start;
  for (std::size_t k = 1; k <= n; ++k) {
    const std::size_t i = (start + k) % n;
    if (!exceeds(i)) continue;
    std::size_t len = 0;
    while (exceeds((i + len) % n)) ++len;
    const double from = before.clock_deg[i] - 0.5 * spacing;
    g.clock_ranges_deg.push_back({from, from + static_cast<double>(len) * spacing});
    k += len;
  }
  return g;
}

double sphericity_solid(const SphericityGoal& g, const Eigen::Vector3d& p) {
  constexpr double kFar = 1e3;
  if (g.clock_ranges_deg.empty()) return kFar;
  const Eigen::Vector3d v = p - g.frame.head_centre;
  const double r = v.norm();
  if (r < 1e-9) return g.frame.head_radius;
  const double along = v.dot(g.frame.neck_axis);
  const double theta = std::acos(std::clamp(along / r, -1.0, 1.0)) / kSphericityDegToRad;
  const double r_perp = std::sqrt(std::max(0.0, r * r - along * along));
  const double clock = g.clock.clock_of(v);
  const double off = clock_distance_deg(clock, g.clock_ranges_deg);
  const double clock_rise = g.taper_rise_mm * (off / g.taper_deg) * (off / g.taper_deg);
  const double sphere = g.frame.head_radius + g.allowance_mm + clock_rise;
  // Where the sphere at θt meets the neck cylinder (x along the axis, ρ from it).
  const double x_t = (g.frame.head_radius + g.allowance_mm) * std::cos(g.cut_start_deg * kSphericityDegToRad);
  const double rho_t = (g.frame.head_radius + g.allowance_mm) * std::sin(g.cut_start_deg * kSphericityDegToRad) + clock_rise;
  double outside_allowed;
  if (along <= x_t) {
    outside_allowed = r - sphere;
  } else {
    const double beyond = (along - x_t) / g.flare_length_mm;
    outside_allowed = r_perp - (rho_t + g.flare_rise_mm * beyond * beyond);
  }
  double e = -outside_allowed;
  // The articular cap is the head's own surface: never cut.
  if (theta > g.cap_edge_deg) e = std::max(e, r * std::sin(std::min(theta - g.cap_edge_deg, 90.0) * kSphericityDegToRad));
  e = std::max(e, r - g.reach_radius * g.frame.head_radius);
  if (g.clock_limit_deg) {
    const double outside = clock_distance_deg(clock, {*g.clock_limit_deg});
    if (outside > 0) e = std::max(e, r_perp * std::sin(std::min(outside, 90.0) * kSphericityDegToRad));
  }
  return e;
}

SweptField sample_sphericity(const collision::Body& femur, const SphericityGoal& goal, double voxel_mm,
                             double band_mm) {
  constexpr int B = SweptField::kBlock;
  if (goal.clock_ranges_deg.empty()) {
    SweptField empty;
    empty.voxel_mm = voxel_mm;
    empty.band_mm = band_mm;
    return empty;
  }
  const double reach = goal.reach_radius * goal.frame.head_radius;
  const Eigen::AlignedBox3d box(goal.frame.head_centre - Eigen::Vector3d::Constant(reach),
                                goal.frame.head_centre + Eigen::Vector3d::Constant(reach));
  const auto candidates = blocks_covering(box, voxel_mm);
  const double half_diag = 0.5 * std::sqrt(3.0) * B * voxel_mm;
  std::vector<std::uint8_t> keep(candidates.size(), 0);
  tbb::parallel_for(std::size_t{0}, candidates.size(), [&](std::size_t n) {
    const auto& b = candidates[n];
    const Eigen::Vector3d c = (Eigen::Vector3d(b[0], b[1], b[2]) * B + Eigen::Vector3d::Constant(B / 2.0 - 0.5)) * voxel_mm;
    // The solid's distance is only roughly 1-Lipschitz (the clock taper): twice the half
    // diagonal keeps every block that can hold a voxel in the band.
    const double reach_of_block = 2 * half_diag + band_mm;
    const double e = sphericity_solid(goal, c);
    if (!(e < reach_of_block)) return;
    // Near the femur surface; or deep in the bone where the solid's boundary (the cut floor) passes.
    if (std::isfinite(femur.signed_distance(c, half_diag + band_mm).distance)) {
      keep[n] = 1;
    } else if (e > -reach_of_block) {
      keep[n] = femur.signed_distance(c).distance < 0 ? 1 : 0;
    }
  });
  std::vector<std::array<std::int32_t, 3>> blocks;
  for (std::size_t n = 0; n < candidates.size(); ++n)
    if (keep[n]) blocks.push_back(candidates[n]);
  return sample_field(std::move(blocks), voxel_mm, band_mm, [&](const Eigen::Vector3d& p) {
    const double e = sphericity_solid(goal, p);
    // Beyond the band of the solid S = max(F, e) is outside whatever F is: F is only needed
    // (for the depth of the cut) where the solid is.
    if (e >= band_mm) return std::pair<double, double>{e, std::numeric_limits<double>::quiet_NaN()};
    const double f = femur.signed_distance(p).distance;
    return std::pair<double, double>{std::max(f, e), f};
  });
}

}  // namespace orthosim::resection
