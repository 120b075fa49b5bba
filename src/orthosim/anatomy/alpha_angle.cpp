// Alpha angle on a femur mesh (alpha_angle.hpp; Nötzli et al. 2002, dissertation Fig. 2-8;
// docs/anatomy.md).
#include "orthosim/anatomy/alpha_angle.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include <Eigen/Geometry>
#include <fmt/format.h>

#include "orthosim/core/error.hpp"
#include "orthosim/mesh/plane_section.hpp"

namespace orthosim::anatomy {
namespace {
constexpr double kAlphaDeg = std::numbers::pi / 180.0;

/// Direction angle of (x, y) in (−π, π], to within 2e-5 rad: a minimax polynomial for atan on
/// [0, 1] (error below 1e-5 rad), for choosing candidates only.
double alpha_direction_approx(double x, double y) {
  const double ax = std::abs(x), ay = std::abs(y);
  const double hi = std::max(ax, ay);
  if (!(hi > 0.0)) return 0.0;
  const double a = std::min(ax, ay) / hi, a2 = a * a;
  double t = a * (0.9998660 + a2 * (-0.3302995 + a2 * (0.1801410 + a2 * (-0.0851330 + a2 * 0.0208351))));
  if (ay > ax) t = 0.5 * std::numbers::pi - t;
  if (x < 0.0) t = std::numbers::pi - t;
  return y < 0.0 ? -t : t;
}

/// One clock plane's contour in polar form about the head centre: each segment with the range of
/// directions it spans, so that a ray tests only the segments it can hit (the same answer as
/// PlaneSection::first_crossing over every segment).
class RadialContour {
 public:
  /// Segments in the plane's (axis, hand) coordinates; only the half plane of the clock hand
  /// (v ≥ 0) is kept: the opposite clock is another profile.
  explicit RadialContour(const std::vector<std::array<Eigen::Vector2d, 2>>& segments) {
    for (const auto& seg : segments) {
      if (seg[0].y() < -1e-9 && seg[1].y() < -1e-9) continue;
      // The directions of the ends, to 2e-5 rad (the span only selects candidates; the crossing
      // test is exact).
      double a0 = alpha_direction_approx(seg[0].x(), seg[0].y());
      double a1 = alpha_direction_approx(seg[1].x(), seg[1].y());
      if (a0 > a1) std::swap(a0, a1);
      if (a1 - a0 > std::numbers::pi) {  // crosses the far side of the axis (θ = 180°)
        a0 = a1;
        a1 = std::numbers::pi;
      }
      segments_.push_back(seg);
      span_.push_back({a0 - 1e-4, a1 + 1e-4});
    }
  }

  std::optional<double> first_crossing(double angle_rad) const {
    const Eigen::Vector2d dir(std::cos(angle_rad), std::sin(angle_rad));
    double best = std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < segments_.size(); ++i) {
      if (angle_rad >= span_[i][0] && angle_rad <= span_[i][1]) best = std::min(best, crossing(i, dir));
    }
    if (!std::isfinite(best)) return std::nullopt;
    return best;
  }

  /// first_crossing at every θ of `theta_deg` (a decreasing grid of step `step_deg`), infinity
  /// where there is none: each segment visits the few grid rays it spans, instead of each ray
  /// searching its bucket. The same values, ray for ray.
  std::vector<double> sample(const std::vector<double>& theta_deg, double step_deg) const {
    const std::size_t n = theta_deg.size();
    std::vector<double> r(n, std::numeric_limits<double>::infinity());
    if (n == 0) return r;
    std::vector<Eigen::Vector2d> dir(n);
    for (std::size_t k = 0; k < n; ++k) {
      const double a = theta_deg[k] * kAlphaDeg;
      dir[k] = Eigen::Vector2d(std::cos(a), std::sin(a));
    }
    const double start = theta_deg.front();
    for (std::size_t i = 0; i < segments_.size(); ++i) {
      // Grid indices whose θ lies in the segment's span (with a sample of slack each way; the
      // crossing test below is exact).
      const double hi_deg = span_[i][1] / kAlphaDeg, lo_deg = span_[i][0] / kAlphaDeg;
      const long k0 = std::max(0L, static_cast<long>(std::floor((start - hi_deg) / step_deg)) - 1);
      const long k1 = std::min(static_cast<long>(n) - 1, static_cast<long>(std::ceil((start - lo_deg) / step_deg)) + 1);
      for (long k = k0; k <= k1; ++k) {
        const auto kk = static_cast<std::size_t>(k);
        const double a = theta_deg[kk] * kAlphaDeg;
        if (a < span_[i][0] || a > span_[i][1]) continue;
        r[kk] = std::min(r[kk], crossing(i, dir[kk]));
      }
    }
    return r;
  }

 private:
  double crossing(std::size_t i, const Eigen::Vector2d& dir) const {
    const auto& s = segments_[i];
    const Eigen::Vector2d e = s[1] - s[0];
    const double denom = dir.x() * e.y() - dir.y() * e.x();
    if (std::abs(denom) < 1e-15) return std::numeric_limits<double>::infinity();
    const double t = (s[0].x() * e.y() - s[0].y() * e.x()) / denom;
    const double w = (s[0].x() * dir.y() - s[0].y() * dir.x()) / denom;
    return t > 0.0 && w >= 0.0 && w <= 1.0 ? t : std::numeric_limits<double>::infinity();
  }

  std::vector<std::array<Eigen::Vector2d, 2>> segments_;
  std::vector<std::array<double, 2>> span_;  ///< directions spanned (radians, with margin)
};

/// Clock angle (degrees in [0, 360)) of (x, y) to within 0.001°, for binning only — the bins
/// carry a wider margin.
double clock_angle_approx_deg(double x, double y) {
  const double t = alpha_direction_approx(x, y);
  return (t < 0.0 ? t + 2.0 * std::numbers::pi : t) / kAlphaDeg;
}

/// The triangles near the head binned by the clock angles they span about the neck axis, so
/// that a clock plane is cut from the few triangles that can reach it (each triangle once per
/// plane) instead of the whole femur for every plane.
class ClockBins {
 public:
  ClockBins(const mesh::TriangleMesh& soup, const Eigen::Vector3d& centre, const ClockFrame& frame)
      : soup_(soup), bins_(360) {
    for (std::size_t t = 0; t < soup.triangle_count(); ++t) {
      double angle[3];
      bool near_axis = false;
      for (int c = 0; c < 3; ++c) {
        const Eigen::Vector3d d = soup.corner(t, c) - centre;
        const double x = d.dot(frame.up), y = d.dot(frame.front);
        if (x * x + y * y < 1e-12) near_axis = true;
        angle[c] = clock_angle_approx_deg(x, y);
      }
      std::sort(angle, angle + 3);
      // The arc the triangle spans is the circle less its largest gap between corners.
      const double gaps[3] = {angle[1] - angle[0], angle[2] - angle[1], angle[0] + 360.0 - angle[2]};
      const int g = static_cast<int>(std::max_element(gaps, gaps + 3) - gaps);
      if (near_axis || gaps[g] < 180.0) {  // the triangle surrounds the axis: every plane
        everywhere_.push_back(t);
        continue;
      }
      const double start = angle[(g + 1) % 3] - 0.01;
      const double span = 360.0 - gaps[g] + 0.02;
      const int b0 = static_cast<int>(std::floor(start));
      const int b1 = static_cast<int>(std::floor(start + span));
      for (int b = b0; b <= b1; ++b) bins_[static_cast<std::size_t>(((b % 360) + 360) % 360)].push_back(t);
    }
  }

  /// The section, by the plane through `origin` spanned by the unit `e1` (the neck axis) and
  /// `e2` (the clock hand at `clock_deg`), of the triangles that can meet its half plane, in mesh
  /// order: segments in (e1, e2) coordinates, oriented as mesh::section_mesh orients them.
  std::vector<std::array<Eigen::Vector2d, 2>> section(double clock_deg, const Eigen::Vector3d& origin,
                                                     const Eigen::Vector3d& e1, const Eigen::Vector3d& e2) const {
    double c = std::fmod(clock_deg, 360.0);
    if (c < 0.0) c += 360.0;
    const auto& bin = bins_[static_cast<std::size_t>(std::min(359, static_cast<int>(std::floor(c))))];
    const Eigen::Vector3d n = e1.cross(e2).normalized();
    std::vector<std::array<Eigen::Vector2d, 2>> out;
    auto cut = [&](std::size_t t) {
      const Eigen::Vector3d p[3] = {soup_.corner(t, 0) - origin, soup_.corner(t, 1) - origin,
                                    soup_.corner(t, 2) - origin};
      const double d[3] = {n.dot(p[0]), n.dot(p[1]), n.dot(p[2])};
      Eigen::Vector3d q[2];
      if (!mesh::triangle_plane_segment(p, d, n, q)) return;
      out.push_back({Eigen::Vector2d(q[0].dot(e1), q[0].dot(e2)), Eigen::Vector2d(q[1].dot(e1), q[1].dot(e2))});
    };
    std::size_t i = 0, j = 0;
    while (i < bin.size() || j < everywhere_.size()) {
      if (j == everywhere_.size() || (i < bin.size() && bin[i] < everywhere_[j])) cut(bin[i++]);
      else cut(everywhere_[j++]);
    }
    return out;
  }

 private:
  const mesh::TriangleMesh& soup_;
  std::vector<std::vector<std::size_t>> bins_;
  std::vector<std::size_t> everywhere_;
};

std::string alpha_clock_list(const std::vector<double>& hours) {
  std::string s;
  for (double h : hours) {
    double hh = std::fmod(h, 12.0);
    if (hh < 0.0) hh += 12.0;
    int minutes = static_cast<int>(std::lround(hh * 60.0)) % 720;
    if (!s.empty()) s += ", ";
    s += fmt::format("{}:{:02d}", minutes / 60 == 0 ? 12 : minutes / 60, minutes % 60);
  }
  return s;
}

}  // namespace

ClockFrame ClockFrame::make(const Eigen::Vector3d& axis, const Eigen::Vector3d& superior,
                            const Eigen::Vector3d& anterior) {
  ClockFrame f;
  f.axis = axis.normalized();
  f.up = (superior - superior.dot(f.axis) * f.axis).normalized();
  Eigen::Vector3d a = anterior - anterior.dot(f.axis) * f.axis;
  a -= a.dot(f.up) * f.up;
  f.front = a.normalized();
  return f;
}

Eigen::Vector3d ClockFrame::hand(double clock_deg) const {
  return std::cos(clock_deg * kAlphaDeg) * up + std::sin(clock_deg * kAlphaDeg) * front;
}

double ClockFrame::clock_of(const Eigen::Vector3d& v) const {
  double c = std::atan2(v.dot(front), v.dot(up)) / kAlphaDeg;
  if (c < 0.0) c += 360.0;
  return c;
}

namespace {

/// Point A on the sampled profile `r` (distances at θ_start, θ_start − step, …): the first run
/// of samples beyond `limit` that reaches the end of the scan (the neck), or that spans the
/// minimum arc and rises to a lesion's height; every other run is the head's relief.
struct SampledExit {
  std::size_t k = std::numeric_limits<std::size_t>::max();  ///< first sample of A's run; max: none
  bool to_neck = false;
  int ignored = 0;
  double ignored_max_mm = 0.0;
};

SampledExit sampled_exit(const std::vector<double>& r, double radius, double limit, const AlphaAngleOptions& options) {
  const auto min_samples =
      static_cast<std::size_t>(std::ceil(options.min_exceedance_arc_deg / options.theta_step_deg - 1e-9));
  const std::size_t n = r.size();
  SampledExit out;
  std::size_t k = 0;
  while (k < n) {
    if (!(r[k] > limit)) {
      ++k;
      continue;
    }
    std::size_t k1 = k;
    double peak = r[k];
    while (k1 + 1 < n && r[k1 + 1] > limit) peak = std::max(peak, r[++k1]);
    const bool to_neck = k1 + 1 == n;
    const bool lesion = k1 - k >= min_samples && peak - radius >= options.min_lesion_height_mm;
    if (to_neck || lesion) {
      out.k = k;
      out.to_neck = to_neck;
      return out;
    }
    ++out.ignored;
    if (std::isfinite(peak)) out.ignored_max_mm = std::max(out.ignored_max_mm, peak - radius);
    k = k1 + 1;
  }
  return out;
}

/// The scan's θ grid (degrees), from theta_start down to theta_stop.
std::vector<double> alpha_theta_grid(const AlphaAngleOptions& options) {
  std::vector<double> theta;
  for (double t = options.theta_start_deg; t >= options.theta_stop_deg - 1e-9; t -= options.theta_step_deg) {
    theta.push_back(t);
  }
  return theta;
}

/// profile_exit from the profile sampled on the grid (`r`, infinity where no contour) and the
/// profile itself for bisection.
template <class Distance>
ProfileExit exit_from_samples(const std::vector<double>& theta, const std::vector<double>& r, const Distance& distance,
                              double radius, double threshold_mm, const AlphaAngleOptions& options) {
  const double limit = radius + threshold_mm;
  constexpr std::size_t kNone = std::numeric_limits<std::size_t>::max();
  ProfileExit result;
  const SampledExit e = sampled_exit(r, radius, limit, options);
  result.ignored_exceedances = e.ignored;
  result.ignored_max_mm = e.ignored_max_mm;
  if (e.k == kNone) return result;
  result.returns_inside = !e.to_neck;
  if (e.k == 0) {
    result.outside_at_start = true;
    result.alpha_deg = theta[0];
  } else {
    double hi = theta[e.k - 1], lo = theta[e.k];  // hi: within the circle, lo: beyond it
    for (int i = 0; i < 20 && hi - lo > 0.005; ++i) {
      const double mid = 0.5 * (hi + lo);
      (distance(mid) > limit ? lo : hi) = mid;
    }
    result.alpha_deg = 0.5 * (hi + lo);
  }
  // Sensitivity: where A moves (at the samples' resolution) when the threshold moves by ±δ.
  const double d = options.sensitivity_mm;
  const SampledExit below = sampled_exit(r, radius, limit - d, options);
  const SampledExit above = sampled_exit(r, radius, limit + d, options);
  if (d > 0.0 && below.k != kNone && above.k != kNone) {
    result.threshold_sensitivity_deg = 0.5 * std::abs(theta[below.k] - theta[above.k]);
  }
  return result;
}

}  // namespace

ProfileExit profile_exit(const std::function<std::optional<double>(double)>& first_crossing, double radius,
                         double threshold_mm, const AlphaAngleOptions& options) {
  // No contour within reach: the ray runs inside bone (down the neck), far outside the circle.
  auto distance = [&](double theta_deg) {
    return first_crossing(theta_deg * kAlphaDeg).value_or(std::numeric_limits<double>::infinity());
  };
  const std::vector<double> theta = alpha_theta_grid(options);
  std::vector<double> r(theta.size());
  for (std::size_t k = 0; k < theta.size(); ++k) r[k] = distance(theta[k]);
  return exit_from_samples(theta, r, distance, radius, threshold_mm, options);
}

double alpha_from_profile(const std::function<std::optional<double>(double)>& first_crossing,
                          double radius, const AlphaAngleOptions& options) {
  return profile_exit(first_crossing, radius, options.tolerance_mm.value_or(options.min_tolerance_mm), options)
      .alpha_deg;
}

AlphaAngleResult measure_alpha_angle(const mesh::TriangleMesh& femur,
                                     const Eigen::Vector3d& head_centre_guess,
                                     const Eigen::Vector3d& superior,
                                     const Eigen::Vector3d& anterior,
                                     const AlphaAngleOptions& options,
                                     std::optional<double> only_clock_h) {
  if (femur.triangle_count() == 0) throw InputError(options.source, "mesh has no triangles");
  if (options.tolerance_mm && !(*options.tolerance_mm > 0.0)) {
    throw InputError(options.source, "the alpha-angle tolerance must be positive");
  }
  if (!(options.theta_step_deg > 0.0) || !(options.theta_start_deg > options.theta_stop_deg)) {
    throw InputError(options.source, "the alpha-angle scan must run from a larger to a smaller angle");
  }
  HeadNeckOptions head_options = options.head;
  head_options.source = options.source;
  AlphaAngleResult result;
  Eigen::Vector3d centre, axis;
  double radius = 0.0;
  if (options.frame) {
    centre = options.frame->head_centre;
    radius = options.frame->head_radius;
    axis = options.frame->neck_axis.normalized();
    if (!(radius > 0) || !axis.allFinite() || !centre.allFinite()) {
      throw InputError(options.source, "the given head/neck frame is not valid");
    }
    result.head = head_sphericity(femur, centre, radius, axis, head_options);
    result.neck_centre = centre + radius * axis;  // not measured: a point on the given axis
  } else {
    HeadNeck hn = measure_head_neck(femur, head_centre_guess, head_options);
    centre = hn.head.centre;
    radius = hn.head.radius_mm;
    axis = hn.neck.axis;
    result.head = hn.head;
    result.neck_centre = hn.neck.centre;
    result.warnings = std::move(hn.warnings);
  }
  result.head_centre = centre;
  result.head_radius = radius;
  result.neck_axis = axis;
  result.head_fit_rms = result.head.rms_mm;
  result.head_fit_points = result.head.inliers;
  if (options.tolerance_mm) {
    result.threshold_mm = *options.tolerance_mm;
    result.threshold_source = fmt::format("given: {:.2f} mm", *options.tolerance_mm);
    if (*options.tolerance_mm < result.head.surface_tolerance_mm) {
      result.warnings.push_back(fmt::format(
          "the tolerance {:.2f} mm is below this head's own deviation from its sphere ({:.2f} mm, 99th percentile "
          "over the articular cap): the contour may leave the circle on the head itself",
          *options.tolerance_mm, result.head.surface_tolerance_mm));
    }
  } else {
    result.threshold_mm = std::max(options.min_tolerance_mm, result.head.surface_tolerance_mm);
    result.threshold_source =
        result.head.surface_tolerance_mm > options.min_tolerance_mm
            ? fmt::format("derived: the head's surface tolerance {:.2f} mm ({:.0f}th percentile of |deviation| "
                          "over the articular cap)",
                          result.head.surface_tolerance_mm, 100.0 * head_options.surface_percentile)
            : fmt::format("derived: the {:.2f} mm floor (the head's surface tolerance is {:.2f} mm)",
                          options.min_tolerance_mm, result.head.surface_tolerance_mm);
  }

  // The clock face needs superior and anterior directions that are neither along the neck axis
  // nor along each other once projected onto the face.
  const Eigen::Vector3d sup_face = superior - superior.dot(axis) * axis;
  Eigen::Vector3d ant_face = anterior - anterior.dot(axis) * axis;
  if (sup_face.norm() > 0.0) ant_face -= ant_face.dot(sup_face.normalized()) * sup_face.normalized();
  if (!(sup_face.norm() > 1e-3 * superior.norm()) || !(ant_face.norm() > 1e-3 * anterior.norm())) {
    throw InputError(options.source,
                     "the superior and anterior directions must not be parallel to the neck axis or to each other");
  }
  const ClockFrame frame = ClockFrame::make(axis, superior, anterior);
  const double reach = 3.0 * radius;  // the plane sections' reach
  const mesh::TriangleMesh local = triangles_near(femur, centre, reach);
  const ClockBins bins(local, centre, frame);
  const std::vector<double> theta = alpha_theta_grid(options);
  auto exit_at = [&](double clock_deg) {
    const RadialContour contour(bins.section(clock_deg, centre, axis, frame.hand(clock_deg)));
    auto distance = [&](double theta_deg) {
      return contour.first_crossing(theta_deg * kAlphaDeg).value_or(std::numeric_limits<double>::infinity());
    };
    return exit_from_samples(theta, contour.sample(theta, options.theta_step_deg), distance, radius,
                             result.threshold_mm, options);
  };
  result.max_alpha_deg = -std::numeric_limits<double>::infinity();
  auto consider = [&](double clock_deg, const ProfileExit& e) {
    if (std::isfinite(e.alpha_deg) && e.alpha_deg > result.max_alpha_deg) {
      result.max_alpha_deg = e.alpha_deg;
      result.max_clock_h = clock_deg / 30.0;
      result.max_exit = e;
    }
  };
  if (only_clock_h) {
    const ProfileExit e = exit_at(*only_clock_h * 30.0);
    result.clocks.push_back({*only_clock_h, e.alpha_deg, e});
    consider(*only_clock_h * 30.0, e);
  } else {
    for (int h = 0; h < 12; ++h) {
      const ProfileExit e = exit_at(h * 30.0);
      result.clocks.push_back({static_cast<double>(h), e.alpha_deg, e});
      consider(h * 30.0, e);
    }
    for (int k = 0;; ++k) {
      const double c = k * options.sweep_step_deg;
      if (c >= 360.0 - 1e-9) break;
      if (std::fmod(c, 30.0) == 0.0) {
        result.sweep.push_back(result.clocks[static_cast<std::size_t>(std::lround(c / 30.0))]);
        continue;
      }
      const ProfileExit e = exit_at(c);
      result.sweep.push_back({c / 30.0, e.alpha_deg, e});
      consider(c, e);
    }
  }
  if (!std::isfinite(result.max_alpha_deg)) result.max_alpha_deg = std::nan("");

  // Where the contour is ambiguous, say so (the listed clocks and the maximum).
  std::vector<ClockAlpha> reported = result.clocks;
  if (std::isfinite(result.max_alpha_deg) &&
      std::none_of(reported.begin(), reported.end(), [&](const ClockAlpha& c) { return c.clock_h == result.max_clock_h; })) {
    reported.push_back({result.max_clock_h, result.max_alpha_deg, result.max_exit});
  }
  std::vector<double> at_start, transient, returning, no_neck, sensitive;
  double ignored_max = 0.0, most_sensitive = 0.0;
  for (const auto& c : reported) {
    if (c.exit.outside_at_start) at_start.push_back(c.clock_h);
    if (c.exit.ignored_exceedances > 0) {
      transient.push_back(c.clock_h);
      ignored_max = std::max(ignored_max, c.exit.ignored_max_mm);
    }
    if (c.exit.returns_inside) returning.push_back(c.clock_h);
    if (!std::isfinite(c.alpha_deg)) no_neck.push_back(c.clock_h);
    if (c.exit.threshold_sensitivity_deg > options.sensitive_deg) {
      sensitive.push_back(c.clock_h);
      most_sensitive = std::max(most_sensitive, c.exit.threshold_sensitivity_deg);
    }
  }
  if (!at_start.empty()) {
    result.warnings.push_back(fmt::format(
        "at {} the contour is beyond radius + {:.2f} mm already at {:.0f} deg from the neck axis, the edge of the "
        "fitted cap: the head is not spherical there, or the lesion reaches beyond the scan (alpha = {:.0f} deg)",
        alpha_clock_list(at_start), result.threshold_mm, options.theta_start_deg, options.theta_start_deg));
  }
  if (!transient.empty()) {
    result.warnings.push_back(fmt::format(
        "at {} the contour leaves the circle (radius + {:.2f} mm) and comes back before point A (shorter than {:.0f} "
        "deg or lower than {:.1f} mm; up to {:.2f} mm here): ignored as the head's own relief",
        alpha_clock_list(transient), result.threshold_mm, options.min_exceedance_arc_deg,
        options.min_lesion_height_mm, ignored_max));
  }
  if (!returning.empty()) {
    result.warnings.push_back(fmt::format(
        "at {} the contour comes back inside the circle after point A, before the neck: the exceedance at A is a "
        "lesion with a waist behind it (alpha is where it starts)",
        alpha_clock_list(returning)));
  }
  if (!sensitive.empty()) {
    result.warnings.push_back(fmt::format(
        "at {} the contour leaves the circle gradually: a threshold {:.2f} mm higher or lower moves alpha by up to "
        "{:.1f} deg there",
        alpha_clock_list(sensitive), options.sensitivity_mm, most_sensitive));
  }
  if (!no_neck.empty()) {
    result.warnings.push_back(fmt::format(
        "at {} no neck was found: the contour stays within radius + {:.2f} mm down to {:.0f} deg from the neck axis",
        alpha_clock_list(no_neck), result.threshold_mm, options.theta_stop_deg));
  }
  return result;
}

}  // namespace orthosim::anatomy
