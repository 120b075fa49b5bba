// Femoral head sphere and neck axis on a femur mesh (head_neck.hpp, docs/anatomy.md).
#include "orthosim/anatomy/head_neck.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <fmt/format.h>

#include "orthosim/core/error.hpp"
#include "orthosim/mesh/plane_section.hpp"

namespace orthosim::anatomy {
namespace {

constexpr double kHeadNeckDeg = std::numbers::pi / 180.0;
/// Reach of the first head fit around the guess (mm): any femoral head (radius 15–35 mm) with a
/// guess a few mm off.
constexpr double kFirstHeadReach = 40.0;
/// A cap with fewer facets than this is not a head.
constexpr std::size_t kMinCapFacets = 20;

/// Facets of a triangle soup as the fit sees them: centroid, area and shape. A flat facet whose
/// corners lie on a sphere of radius r has its centroid inside it, at distance
/// sqrt(r² − inset) from the centre, inset = ρ² − d² (ρ the circumradius, d the distance from
/// the circumcentre to the centroid): the fit compares each centroid with that distance, so that
/// the sphere is the one through the mesh's vertices (which lie on the segmented surface), not
/// one shrunk by the tessellation.
struct HeadFacets {
  std::vector<Eigen::Vector3d> centroid;
  std::vector<double> area;
  std::vector<double> inset;   ///< ρ² − d² (mm²)
  std::vector<double> chord;   ///< ρ² (mm²): the facet's chord error is chord / (2 r)
};

HeadFacets head_facets_of(const mesh::TriangleMesh& soup) {
  HeadFacets f;
  const std::size_t n = soup.triangle_count();
  f.centroid.resize(n);
  f.area.resize(n);
  f.inset.resize(n);
  f.chord.resize(n);
  for (std::size_t t = 0; t < n; ++t) {
    const Eigen::Vector3d& a = soup.corner(t, 0);
    const Eigen::Vector3d u = soup.corner(t, 1) - a;
    const Eigen::Vector3d v = soup.corner(t, 2) - a;
    const Eigen::Vector3d w = u.cross(v);
    const double w2 = w.squaredNorm();
    f.centroid[t] = a + (u + v) / 3.0;
    f.area[t] = 0.5 * std::sqrt(w2);
    f.inset[t] = 0.0;
    f.chord[t] = 0.0;
    if (w2 > 0.0) {
      // Circumcentre relative to a: (|u|² v × w + |v|² w × u) / (2 |w|²).
      const Eigen::Vector3d cc = (u.squaredNorm() * v.cross(w) + v.squaredNorm() * w.cross(u)) / (2.0 * w2);
      const double rho2 = cc.squaredNorm();
      f.chord[t] = rho2;
      f.inset[t] = std::max(rho2 - (cc - (u + v) / 3.0).squaredNorm(), 0.0);
    }
  }
  return f;
}

/// Weighted quantile q of `values` (all ≥ 0) by a histogram of `bin` mm up to `top` mm (values
/// beyond fall in the last bin), linear within the bin: O(n), and continuous in the values, so
/// that round-off in the input moves it by round-off.
double head_weighted_quantile(const std::vector<double>& values, const std::vector<double>& weights, double q,
                              double bin = 0.002, double top = 20.0) {
  const std::size_t bins = static_cast<std::size_t>(top / bin) + 1;
  std::vector<double> hist(bins, 0.0);
  double total = 0.0;
  for (std::size_t i = 0; i < values.size(); ++i) {
    const std::size_t k = std::min(bins - 1, static_cast<std::size_t>(std::max(values[i], 0.0) / bin));
    hist[k] += weights[i];
    total += weights[i];
  }
  if (!(total > 0.0)) return 0.0;
  const double target = q * total;
  double below = 0.0;
  for (std::size_t k = 0; k < bins; ++k) {
    if (below + hist[k] >= target && hist[k] > 0.0) {
      return (static_cast<double>(k) + (target - below) / hist[k]) * bin;
    }
    below += hist[k];
  }
  return static_cast<double>(bins) * bin;
}

struct HeadBall {
  Eigen::Vector3d centre;
  double radius;
};

/// Signed deviation of facet i from sphere b (outside positive): its centroid's distance from
/// the centre less where the centroid would be if the facet's corners lay on the sphere.
double head_facet_deviation(const HeadFacets& f, std::size_t i, const HeadBall& b) {
  return (f.centroid[i] - b.centre).norm() - std::sqrt(std::max(b.radius * b.radius - f.inset[i], 0.0));
}

/// Weighted geometric least-squares sphere through the selected facets: Gauss–Newton on
/// Σ w_i e_i² with e_i = |p_i − c| − sqrt(r² − inset_i) (dissertation eq. 3-5 with facet areas
/// as weights and the tessellation's inset), started from `start`.
HeadBall head_fit_weighted(const HeadFacets& f, const std::vector<std::size_t>& idx, HeadBall s,
                           double tolerance_mm = 1e-7) {
  for (int it = 0; it < 50; ++it) {
    // Normal equations of J = [−u, −g] (u the unit direction from the centre, g = r / sqrt(r² −
    // inset) ≈ 1): the symmetric 4×4 JᵀWJ accumulated by its ten distinct entries.
    double sxx = 0, sxy = 0, sxz = 0, syy = 0, syz = 0, szz = 0, sx = 0, sy = 0, sz = 0, sg = 0;
    double ex = 0, ey = 0, ez = 0, eg = 0;
    const double r2 = s.radius * s.radius;
    for (std::size_t i : idx) {
      const Eigen::Vector3d d = f.centroid[i] - s.centre;
      const double dist = d.norm();
      const double target = std::sqrt(std::max(r2 - f.inset[i], 1e-12));
      if (dist < 1e-12) continue;
      const double w = f.area[i];
      const Eigen::Vector3d u = d / dist;
      const double g = s.radius / target;
      const double e = dist - target;
      sxx += w * u.x() * u.x();
      sxy += w * u.x() * u.y();
      sxz += w * u.x() * u.z();
      syy += w * u.y() * u.y();
      syz += w * u.y() * u.z();
      szz += w * u.z() * u.z();
      sx += w * g * u.x();
      sy += w * g * u.y();
      sz += w * g * u.z();
      sg += w * g * g;
      ex += w * e * u.x();
      ey += w * e * u.y();
      ez += w * e * u.z();
      eg += w * e * g;
    }
    Eigen::Matrix4d jtj;
    jtj << sxx, sxy, sxz, sx, sxy, syy, syz, sy, sxz, syz, szz, sz, sx, sy, sz, sg;
    // JᵀWe = −(Σ w e u, Σ w e g); the Gauss–Newton step solves JᵀWJ δ = −JᵀWe.
    const Eigen::Vector4d rhs(ex, ey, ez, eg);
    const Eigen::Vector4d step = jtj.ldlt().solve(rhs);
    if (!step.allFinite()) break;
    s.centre += step.head<3>();
    s.radius += step(3);
    if (step.norm() < tolerance_mm) break;
  }
  return s;
}

/// Weighted algebraic sphere (|p|² = 2 c·p + k, on coordinates centred at `origin`): the start
/// of the first fit.
HeadBall head_fit_algebraic(const HeadFacets& f, const std::vector<std::size_t>& idx, const Eigen::Vector3d& origin) {
  Eigen::Matrix4d ata = Eigen::Matrix4d::Zero();
  Eigen::Vector4d atb = Eigen::Vector4d::Zero();
  for (std::size_t i : idx) {
    const Eigen::Vector3d p = f.centroid[i] - origin;
    Eigen::Vector4d a;
    a << 2.0 * p, 1.0;
    ata.noalias() += f.area[i] * a * a.transpose();
    atb.noalias() += f.area[i] * p.squaredNorm() * a;
  }
  const Eigen::Vector4d x = ata.ldlt().solve(atb);
  HeadBall s{origin + x.head<3>(), std::sqrt(std::max(x(3) + x.head<3>().squaredNorm(), 0.0))};
  return s;
}

/// The cap: facets within `reach` of `centre` whose direction is more than `cap_angle_deg` from
/// the neck `axis`.
std::vector<std::size_t> head_cap(const HeadFacets& f, const Eigen::Vector3d& centre, double reach,
                                  const Eigen::Vector3d& axis, double cap_angle_deg) {
  std::vector<std::size_t> cap;
  const double cos_max = std::cos(cap_angle_deg * kHeadNeckDeg);
  for (std::size_t i = 0; i < f.centroid.size(); ++i) {
    const Eigen::Vector3d d = f.centroid[i] - centre;
    const double r = d.norm();
    if (r > reach || r < 1e-9 || !(f.area[i] > 0.0)) continue;
    if (d.dot(axis) / r < cos_max) cap.push_back(i);
  }
  return cap;
}

/// Deviations, robust trimming and the statistics of HeadSphere, about sphere `s` over `cap`;
/// refits (and re-trims) unless `fixed`.
/// `rough`: an intermediate fit between neck steps, whose centre only needs to be good to a few
/// micrometres (two trimming passes, steps to 10 µm); the final fit runs to 0.1 µm.
HeadSphere head_robust_sphere(const HeadFacets& f, const std::vector<std::size_t>& cap, HeadBall s, bool fixed,
                              double cap_angle_deg, const HeadNeckOptions& options, bool rough = false) {
  if (cap.size() < kMinCapFacets) {
    throw InputError(options.source, fmt::format("femoral head not found near the head centre guess ({} head facets)",
                                                 cap.size()));
  }
  std::vector<double> cap_weight(cap.size()), absdev(cap.size()), chords(cap.size());
  for (std::size_t k = 0; k < cap.size(); ++k) cap_weight[k] = f.area[cap[k]];
  auto deviations = [&](const HeadBall& b) {
    for (std::size_t k = 0; k < cap.size(); ++k) absdev[k] = std::abs(head_facet_deviation(f, cap[k], b));
  };
  std::vector<std::size_t> inliers = cap;
  std::vector<char> member(cap.size(), 1);
  double band = 0.0, total_area = 0.0, inlier_area = 0.0;
  for (double w : cap_weight) total_area += w;
  inlier_area = total_area;
  const double tolerance = rough ? 1e-5 : 1e-7;
  const int passes = rough ? 2 : 8;
  if (!fixed) s = head_fit_weighted(f, cap, s, tolerance);
  // Trim and refit until the inliers' area settles (iterated trimming creeps on by ever smaller
  // amounts as the scale shrinks with the fit; 0.1 % of the cap is well below what moves the
  // sphere by a micrometre).
  for (int it = 0; it < passes; ++it) {
    deviations(s);
    // Robust scale: 1.4826 × median |residual| is the standard deviation for normal residuals
    // (the MAD's consistency factor) and ignores the fovea and osteophytes.
    const double sigma = 1.4826 * head_weighted_quantile(absdev, cap_weight, 0.5);
    band = std::max(options.trim_sigmas * sigma, 0.02);
    std::vector<char> next(cap.size());
    std::vector<std::size_t> kept;
    double kept_area = 0.0;
    for (std::size_t k = 0; k < cap.size(); ++k) {
      next[k] = absdev[k] <= band ? 1 : 0;
      if (next[k]) {
        kept.push_back(cap[k]);
        kept_area += cap_weight[k];
      }
    }
    if (kept.size() < kMinCapFacets) break;  // keep the previous set
    const bool settled = std::abs(kept_area - inlier_area) <= 1e-3 * total_area;
    member = std::move(next);
    inliers = std::move(kept);
    inlier_area = kept_area;
    if (fixed || (settled && it > 0)) break;
    s = head_fit_weighted(f, inliers, s, tolerance);
  }
  deviations(s);
  HeadSphere h;
  h.centre = s.centre;
  h.radius_mm = s.radius;
  h.cap_angle_deg = cap_angle_deg;
  h.inlier_band_mm = band;
  h.points = cap.size();
  h.inliers = inliers.size();
  double sum_all = 0.0, w_all = 0.0, sum_in = 0.0, w_in = 0.0;
  std::vector<double> in_dev, in_weight;
  in_dev.reserve(inliers.size());
  in_weight.reserve(inliers.size());
  for (std::size_t k = 0; k < cap.size(); ++k) {
    const std::size_t i = cap[k];
    const double dev = head_facet_deviation(f, i, s);
    sum_all += f.area[i] * dev * dev;
    w_all += f.area[i];
    h.max_outward_mm = std::max(h.max_outward_mm, dev);
    h.max_inward_mm = std::max(h.max_inward_mm, -dev);
    chords[k] = f.chord[i] / (2.0 * s.radius);
    if (member[k]) {
      sum_in += f.area[i] * dev * dev;
      w_in += f.area[i];
      in_dev.push_back(std::abs(dev));
      in_weight.push_back(f.area[i]);
    }
  }
  h.rms_all_mm = std::sqrt(sum_all / w_all);
  h.rms_mm = w_in > 0.0 ? std::sqrt(sum_in / w_in) : h.rms_all_mm;
  h.faceting_error_mm = head_weighted_quantile(chords, cap_weight, 0.95, 0.0005, 5.0);
  h.surface_tolerance_mm =
      std::max(h.faceting_error_mm, head_weighted_quantile(in_dev, in_weight, options.surface_percentile));
  return h;
}

// ---- the neck axis: Nötzli's hc → nc, nc the centre of the neck at its narrowest.

std::optional<NeckAxis> neck_coarse_step(const mesh::TriangleMesh& soup, const std::vector<double>& extent,
                                         const Eigen::Vector3d& centre, double radius, const Eigen::Vector3d& axis_in);

/// Planes of the neck search: perpendicular to the axis at 0.6–1.8 head radii from the centre
/// (real necks are narrowest at 0.9–1.05 radii, the phantoms' at 0.95–1.4), 0.1 radii apart.
constexpr int kNeckPlanes = 13;
constexpr double kNeckFirst = 0.6, kNeckStep = 0.1;
/// How far from the axis point a section's wall may be (head radii).
constexpr double kNeckRayReach = 1.5;
/// Fixed-point steps of the axis per call: a fixed count (not a tolerance) keeps the answer an
/// exact function of the input, hence invariant under rigid transforms to round-off; from 20°
/// off the steps contract to below 0.01° within five (measure_head_neck makes six, between
/// head fits, after two coarse ones).
constexpr int kNeckSteps = 5;

struct NeckSection {
  bool valid = false;
  double area = 0.0;
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
};

/// A monotonic stand-in for the direction angle of unit `d`, in [0, 4) (the "diamond angle"):
/// orders directions around the circle without trigonometry.
double neck_pseudo_angle(const Eigen::Vector2d& d) {
  if (d.y() >= 0.0) return d.x() >= 0.0 ? d.y() / (d.x() + d.y()) : 1.0 - d.x() / (d.y() - d.x());
  return d.x() < 0.0 ? 2.0 - d.y() / (-d.x() - d.y()) : 3.0 + d.x() / (d.x() - d.y());
}

/// Working storage of neck_visible_region, kept across planes so that the bins are not
/// reallocated for every section.
struct NeckScratch {
  struct Event {
    double pseudo;
    Eigen::Vector2d dir;
  };
  struct Wall {
    double pp, pq;
    Eigen::Vector2d dp, dq;
    int b0, b1;
  };
  std::vector<Wall> walls;
  std::vector<int> wall_start, event_start;  // bins' offsets into wall_ids / events (CSR)
  std::vector<std::size_t> wall_ids;
  std::vector<Event> events;
};

/// The part of a section's solid seen from the axis point (the plane's origin): the region out
/// to the first wall in every direction — the neck's own cortex, not a trochanter farther out in
/// the same plane. Exact for the piecewise-linear contour: between consecutive directions of
/// segment ends the nearest segment does not change (contour segments do not cross), and each
/// such piece adds the triangle it makes with the origin, so the answer does not depend on the
/// plane's basis. Area (mm²) and centroid; nullopt when some direction meets no wall within
/// `reach`, or enters the solid instead of leaving it (the origin is not inside the neck).
std::optional<std::pair<double, Eigen::Vector2d>> neck_visible_region(
    const std::vector<std::array<Eigen::Vector2d, 2>>& segs, double reach, double radius, NeckScratch& w) {
  if (segs.size() < 3) return std::nullopt;
  // Directions are binned by pseudo-angle: segments by the arc they subtend (candidates for a
  // ray), segment ends for a bucket sort of the events.
  constexpr int kBins = 256;
  auto bin_of = [](double pseudo) { return std::clamp(static_cast<int>(pseudo * (kBins / 4.0)), 0, kBins - 1); };
  w.walls.resize(segs.size());
  w.wall_start.assign(kBins + 1, 0);
  w.event_start.assign(kBins + 1, 0);
  for (std::size_t i = 0; i < segs.size(); ++i) {
    const Eigen::Vector2d& p = segs[i][0];
    const Eigen::Vector2d& q = segs[i][1];
    const Eigen::Vector2d e = q - p;
    const double len = e.norm();
    const double across = p.x() * e.y() - p.y() * e.x();
    // A wall through the origin: the axis point is on the surface, not inside the neck.
    if (!(len > 0.0) || std::abs(across) / len < 1e-9 * radius) return std::nullopt;
    NeckScratch::Wall& wall = w.walls[i];
    wall.dp = p.normalized();
    wall.dq = q.normalized();
    wall.pp = neck_pseudo_angle(wall.dp);
    wall.pq = neck_pseudo_angle(wall.dq);
    // The arc it subtends runs counter-clockwise from the end that precedes the other.
    wall.b0 = bin_of(across > 0.0 ? wall.pp : wall.pq);
    wall.b1 = bin_of(across > 0.0 ? wall.pq : wall.pp);
    if (wall.b1 < wall.b0) wall.b1 += kBins;
    for (int b = wall.b0; b <= wall.b1; ++b) ++w.wall_start[static_cast<std::size_t>(b % kBins) + 1];
    ++w.event_start[static_cast<std::size_t>(bin_of(wall.pp)) + 1];
    ++w.event_start[static_cast<std::size_t>(bin_of(wall.pq)) + 1];
  }
  for (int b = 0; b < kBins; ++b) {
    w.wall_start[static_cast<std::size_t>(b) + 1] += w.wall_start[static_cast<std::size_t>(b)];
    w.event_start[static_cast<std::size_t>(b) + 1] += w.event_start[static_cast<std::size_t>(b)];
  }
  w.wall_ids.resize(static_cast<std::size_t>(w.wall_start[kBins]));
  w.events.resize(static_cast<std::size_t>(w.event_start[kBins]));
  {
    std::vector<int> wall_fill(w.wall_start.begin(), w.wall_start.end() - 1);
    std::vector<int> event_fill(w.event_start.begin(), w.event_start.end() - 1);
    for (std::size_t i = 0; i < segs.size(); ++i) {
      const NeckScratch::Wall& wall = w.walls[i];
      for (int b = wall.b0; b <= wall.b1; ++b) w.wall_ids[static_cast<std::size_t>(wall_fill[static_cast<std::size_t>(b % kBins)]++)] = i;
      w.events[static_cast<std::size_t>(event_fill[static_cast<std::size_t>(bin_of(wall.pp))]++)] = {wall.pp, wall.dp};
      w.events[static_cast<std::size_t>(event_fill[static_cast<std::size_t>(bin_of(wall.pq))]++)] = {wall.pq, wall.dq};
    }
  }
  for (int b = 0; b < kBins; ++b) {
    std::sort(w.events.begin() + w.event_start[static_cast<std::size_t>(b)],
              w.events.begin() + w.event_start[static_cast<std::size_t>(b) + 1],
              [](const NeckScratch::Event& x, const NeckScratch::Event& y) { return x.pseudo < y.pseudo; });
  }
  const auto& order = w.events;
  double area = 0.0;
  Eigen::Vector2d moment = Eigen::Vector2d::Zero();
  for (std::size_t k = 0; k < order.size(); ++k) {
    const NeckScratch::Event& a = order[k];
    const NeckScratch::Event& b = order[(k + 1) % order.size()];
    const double gap = k + 1 < order.size() ? b.pseudo - a.pseudo : b.pseudo + 4.0 - a.pseudo;
    if (!(gap > 1e-12)) continue;
    // Consecutive ends half a turn apart or more: some direction between them meets no wall.
    if (!(a.dir.x() * b.dir.y() - a.dir.y() * b.dir.x() > 0.0)) return std::nullopt;
    const Eigen::Vector2d mid = (a.dir + b.dir).normalized();
    double best = std::numeric_limits<double>::infinity();
    std::size_t nearest = segs.size();
    const auto bin = static_cast<std::size_t>(bin_of(neck_pseudo_angle(mid)));
    for (int j = w.wall_start[bin]; j < w.wall_start[bin + 1]; ++j) {
      const std::size_t i = w.wall_ids[static_cast<std::size_t>(j)];
      const Eigen::Vector2d e = segs[i][1] - segs[i][0];
      const double den = mid.x() * e.y() - mid.y() * e.x();
      if (std::abs(den) < 1e-15) continue;
      const double t = (segs[i][0].x() * e.y() - segs[i][0].y() * e.x()) / den;
      const double u = (segs[i][0].x() * mid.y() - segs[i][0].y() * mid.x()) / den;
      if (t > 0.0 && u >= 0.0 && u <= 1.0 && t < best) {
        best = t;
        nearest = i;
      }
    }
    if (nearest == segs.size() || best > reach) return std::nullopt;
    const Eigen::Vector2d s0 = segs[nearest][0], e = segs[nearest][1] - s0;
    // Leaving the solid: the wall runs counter-clockwise about the origin (solid on its left).
    if (!(mid.x() * e.y() - mid.y() * e.x() > 0.0)) return std::nullopt;
    // The piece of the nearest wall between the two directions, and its triangle with the origin.
    const double across = s0.x() * e.y() - s0.y() * e.x();
    const Eigen::Vector2d pa = across / (a.dir.x() * e.y() - a.dir.y() * e.x()) * a.dir;
    const Eigen::Vector2d pb = across / (b.dir.x() * e.y() - b.dir.y() * e.x()) * b.dir;
    const double tri = 0.5 * (pa.x() * pb.y() - pa.y() * pb.x());
    area += tri;
    moment += tri * (pa + pb) / 3.0;
  }
  if (!(area > 0.0)) return std::nullopt;
  return std::make_pair(area, Eigen::Vector2d(moment / area));
}

using NeckSegments = std::vector<std::vector<std::array<Eigen::Vector2d, 2>>>;

/// The sections of `soup` by `planes` planes perpendicular to the unit `axis` at (first + k ·
/// step) radii from `centre`, as segments in the (e1, e2) coordinates of each plane about its
/// axis point, oriented as mesh::section_mesh orients them (solid on the left). One pass: each
/// facet's axial range picks the planes it crosses; `extent` (neck_facet_extents) lets most
/// facets, which lie between two planes, be skipped from their first corner.
NeckSegments neck_plane_segments(const mesh::TriangleMesh& soup, const std::vector<double>& extent,
                                 const Eigen::Vector3d& centre, double radius, const Eigen::Vector3d& axis,
                                 const Eigen::Vector3d& e1, const Eigen::Vector3d& e2, double first_f, double step_f,
                                 int planes) {
  NeckSegments segments(static_cast<std::size_t>(planes));
  const double inv_radius = 1.0 / radius, base = centre.dot(axis);
  const double first = first_f * radius, last = (first_f + step_f * (planes - 1)) * radius;
  const double spacing = step_f * radius;
  for (std::size_t t = 0; t < soup.triangle_count(); ++t) {
    const Eigen::Vector3d& c0 = soup.corner(t, 0);
    const double h0 = c0.dot(axis) - base, size = extent[t];
    if (h0 + size < first || h0 - size > last) continue;
    if (std::floor((h0 - size - first) / spacing) == std::floor((h0 + size - first) / spacing)) continue;
    const Eigen::Vector3d& c1 = soup.corner(t, 1);
    const Eigen::Vector3d& c2 = soup.corner(t, 2);
    const double h1 = c1.dot(axis) - base, h2 = c2.dot(axis) - base;
    const double lo = std::min({h0, h1, h2}) * inv_radius, hi = std::max({h0, h1, h2}) * inv_radius;
    const int k0 = std::max(0, static_cast<int>(std::ceil((lo - first_f) / step_f)));
    const int k1 = std::min(planes - 1, static_cast<int>(std::floor((hi - first_f) / step_f)));
    if (k0 > k1) continue;
    const Eigen::Vector3d p[3] = {c0 - centre, c1 - centre, c2 - centre};
    const double h[3] = {h0, h1, h2};
    for (int k = k0; k <= k1; ++k) {
      const double level = (first_f + step_f * k) * radius;
      const double d[3] = {h[0] - level, h[1] - level, h[2] - level};
      Eigen::Vector3d q[2];
      if (!mesh::triangle_plane_segment(p, d, axis, q)) continue;
      // Relative to the plane's axis point (p is relative to the centre, on the axis).
      segments[static_cast<std::size_t>(k)].push_back({Eigen::Vector2d(q[0].dot(e1), q[0].dot(e2)),
                                                       Eigen::Vector2d(q[1].dot(e1), q[1].dot(e2))});
    }
  }
  return segments;
}

/// One step: the neck's cross-sections perpendicular to `axis`, each the region seen from the
/// axis point (neck_visible_region); the narrowest by area, refined by a parabola through its
/// neighbours; nc its centroid (interpolated); the axis hc → nc.
std::optional<NeckAxis> neck_step(const mesh::TriangleMesh& soup, const std::vector<double>& soup_extent,
                                  const Eigen::Vector3d& centre, double radius, const Eigen::Vector3d& axis_in) {
  const Eigen::Vector3d axis = axis_in.normalized();
  const auto [e1, e2] = mesh::plane_basis(axis);
  const auto segments = neck_plane_segments(soup, soup_extent, centre, radius, axis, e1, e2, kNeckFirst, kNeckStep,
                                            kNeckPlanes);
  const double reach = kNeckRayReach * radius;
  std::vector<NeckSection> sections(kNeckPlanes);
  NeckScratch scratch;
  for (int k = 0; k < kNeckPlanes; ++k) {
    const auto region = neck_visible_region(segments[static_cast<std::size_t>(k)], reach, radius, scratch);
    if (!region) continue;
    NeckSection& sec = sections[static_cast<std::size_t>(k)];
    sec.valid = true;
    sec.area = region->first;
    sec.centroid = centre + (kNeckFirst + kNeckStep * k) * radius * axis + region->second.x() * e1 +
                   region->second.y() * e2;
  }
  int best = -1, count = 0;
  for (int k = 0; k < kNeckPlanes; ++k) {
    if (!sections[static_cast<std::size_t>(k)].valid) continue;
    ++count;
    if (best < 0 || sections[static_cast<std::size_t>(k)].area < sections[static_cast<std::size_t>(best)].area) best = k;
  }
  if (count < 3) return std::nullopt;
  // Parabola through the narrowest and its neighbours: the isthmus between the planes, and its
  // centroid interpolated — continuous in the input, where the bare minimum would jump.
  Eigen::Vector3d nc = sections[static_cast<std::size_t>(best)].centroid;
  if (best > 0 && best + 1 < kNeckPlanes && sections[static_cast<std::size_t>(best - 1)].valid &&
      sections[static_cast<std::size_t>(best + 1)].valid) {
    const auto& lo = sections[static_cast<std::size_t>(best - 1)];
    const auto& mid = sections[static_cast<std::size_t>(best)];
    const auto& hi = sections[static_cast<std::size_t>(best + 1)];
    const double curvature = lo.area - 2.0 * mid.area + hi.area;
    const double offset = curvature > 0.0 ? std::clamp(0.5 * (lo.area - hi.area) / curvature, -0.5, 0.5) : 0.0;
    nc = offset >= 0.0 ? Eigen::Vector3d(mid.centroid + offset * (hi.centroid - mid.centroid))
                       : Eigen::Vector3d(mid.centroid - offset * (lo.centroid - mid.centroid));
  }
  NeckAxis out;
  out.centre = nc;
  out.axis = (nc - centre).normalized();
  if (!out.axis.allFinite()) return std::nullopt;
  return out;
}

/// A coarse step for a rough start (the direction of the surface's centroid can be 30° off):
/// planes at 1.0–1.6 radii, the length-weighted centroid of each section's contour within 1.1
/// radii of the plane's axis point, a line through them, and hc → its point at the narrowest
/// section. Tolerant of an axis point outside the neck, which the star sections are not.
std::optional<NeckAxis> neck_coarse_step(const mesh::TriangleMesh& soup, const std::vector<double>& extent,
                                         const Eigen::Vector3d& centre, double radius, const Eigen::Vector3d& axis_in) {
  const Eigen::Vector3d axis = axis_in.normalized();
  const auto [e1, e2] = mesh::plane_basis(axis);
  constexpr int kPlanes = 13;
  const auto segments = neck_plane_segments(soup, extent, centre, radius, axis, e1, e2, 1.0, 0.05, kPlanes);
  std::vector<Eigen::Vector3d> centroids;
  std::vector<double> perimeters;
  for (int k = 0; k < kPlanes; ++k) {
    const Eigen::Vector3d o = centre + (1.0 + 0.05 * k) * radius * axis;
    Eigen::Vector2d sum = Eigen::Vector2d::Zero();
    double length = 0.0;
    for (const auto& seg : segments[static_cast<std::size_t>(k)]) {
      const Eigen::Vector2d m = 0.5 * (seg[0] + seg[1]);
      if (m.norm() > 1.1 * radius) continue;  // other bone (trochanter) in the same plane
      const double l = (seg[1] - seg[0]).norm();
      sum += l * m;
      length += l;
    }
    if (length < radius) continue;  // no closed neck contour here
    const Eigen::Vector2d c = sum / length;
    centroids.push_back(o + c.x() * e1 + c.y() * e2);
    perimeters.push_back(length);
  }
  if (centroids.size() < 3) return std::nullopt;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& c : centroids) mean += c;
  mean /= static_cast<double>(centroids.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& c : centroids) cov += (c - mean) * (c - mean).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  Eigen::Vector3d dir = eig.eigenvectors().col(2);
  if (dir.dot(axis) < 0) dir = -dir;
  const std::size_t narrowest = static_cast<std::size_t>(
      std::min_element(perimeters.begin(), perimeters.end()) - perimeters.begin());
  NeckAxis out;
  out.centre = mean + (centroids[narrowest] - mean).dot(dir) * dir;
  out.axis = (out.centre - centre).normalized();
  if (!out.axis.allFinite()) return std::nullopt;
  return out;
}

/// The longest edge from each facet's first corner (bounds how far the facet reaches along any
/// axis from that corner).
std::vector<double> neck_facet_extents(const mesh::TriangleMesh& soup) {
  std::vector<double> out(soup.triangle_count());
  for (std::size_t t = 0; t < soup.triangle_count(); ++t) {
    out[t] = std::max((soup.corner(t, 1) - soup.corner(t, 0)).norm(), (soup.corner(t, 2) - soup.corner(t, 0)).norm());
  }
  return out;
}

/// The star sections of axes within this angle of a region's axis lie inside the region.
constexpr double kNeckRegionDeg = 10.0;

/// The triangles of `soup` that can meet a star section (0.6–1.8 radii along the axis, walls
/// within 1.5 radii of it) for any axis within kNeckRegionDeg of `axis`: a facet that meets the
/// region has its first corner within its `extent` (neck_facet_extents) of it.
mesh::TriangleMesh neck_region(const mesh::TriangleMesh& soup, const std::vector<double>& extent,
                               const Eigen::Vector3d& centre, double radius, const Eigen::Vector3d& axis) {
  const double margin = 2.4 * radius * std::sin(kNeckRegionDeg * kHeadNeckDeg);
  const double lo = kNeckFirst * radius - margin, hi = (kNeckFirst + kNeckStep * (kNeckPlanes - 1)) * radius + margin;
  const double wall = kNeckRayReach * radius + margin;
  mesh::TriangleMesh out;
  for (std::size_t t = 0; t < soup.triangle_count(); ++t) {
    const Eigen::Vector3d d = soup.corner(t, 0) - centre;
    const double h = d.dot(axis);
    if (h < lo - extent[t] || h > hi + extent[t]) continue;
    if ((d - h * axis).norm() > wall + extent[t]) continue;
    const auto base = static_cast<std::int32_t>(out.vertices.size());
    for (int c = 0; c < 3; ++c) out.vertices.push_back(soup.corner(t, c));
    out.triangles.push_back({base, base + 1, base + 2});
  }
  return out;
}

/// `steps` fixed-point steps from `axis`; a step whose star sections do not bracket a neck (the
/// axis point outside the bone in most planes: a start far off) is a coarse step instead.
std::optional<NeckAxis> neck_axis_from_soup(const mesh::TriangleMesh& soup, const std::vector<double>& extents,
                                            const Eigen::Vector3d& centre, double radius, const Eigen::Vector3d& axis,
                                            int steps = kNeckSteps) {
  std::optional<NeckAxis> neck;
  Eigen::Vector3d a = axis;
  for (int i = 0; i < steps; ++i) {
    neck = neck_step(soup, extents, centre, radius, a);
    if (!neck) neck = neck_coarse_step(soup, extents, centre, radius, a);
    if (!neck) return std::nullopt;
    a = neck->axis;
  }
  return neck;
}

/// Reach that holds every triangle the neck sections (up to 2.0 radii out, 1.5 radii wide) and
/// the alpha-angle planes (3 radii) can touch, with margin for the guess.
double head_neck_reach(double radius) { return 3.2 * radius + 10.0; }

void head_sphere_warnings(const HeadSphere& h, const HeadNeckOptions& options, std::vector<std::string>& warnings) {
  if (h.rms_mm > options.aspherical_rms_mm) {
    warnings.push_back(fmt::format(
        "head far from spherical: inlier RMS {:.2f} mm over the articular cap (largest deviation {:.2f} mm out, "
        "{:.2f} mm in)",
        h.rms_mm, h.max_outward_mm, h.max_inward_mm));
  }
  if (h.faceting_error_mm > options.coarse_faceting_mm) {
    warnings.push_back(fmt::format(
        "mesh coarse for the head: its facets lie up to {:.2f} mm inside the sphere through their corners "
        "(chord error, 95th percentile); sphericity and the alpha angle are limited by the tessellation",
        h.faceting_error_mm));
  }
  if (static_cast<double>(h.inliers) < 0.7 * static_cast<double>(h.points)) {
    warnings.push_back(fmt::format("only {} of {} articular-cap facets fit the head sphere within {:.2f} mm",
                                   h.inliers, h.points, h.inlier_band_mm));
  }
}

}  // namespace

mesh::TriangleMesh triangles_near(const mesh::TriangleMesh& femur, const Eigen::Vector3d& centre, double reach_mm) {
  mesh::TriangleMesh out;
  // Reserving the worst case costs address space only: pages are touched as they fill.
  out.vertices.reserve(3 * femur.triangle_count());
  out.triangles.reserve(femur.triangle_count());
  const double r2 = reach_mm * reach_mm;
  for (std::size_t t = 0; t < femur.triangle_count(); ++t) {
    const Eigen::Vector3d& a = femur.corner(t, 0);
    const Eigen::Vector3d& b = femur.corner(t, 1);
    const Eigen::Vector3d& c = femur.corner(t, 2);
    if ((a - centre).squaredNorm() > r2 && (b - centre).squaredNorm() > r2 && (c - centre).squaredNorm() > r2) continue;
    const auto base = static_cast<std::int32_t>(out.vertices.size());
    out.vertices.push_back(a);
    out.vertices.push_back(b);
    out.vertices.push_back(c);
    out.triangles.push_back({base, base + 1, base + 2});
  }
  return out;
}

std::optional<NeckAxis> estimate_neck_axis(const mesh::TriangleMesh& femur, const Eigen::Vector3d& centre,
                                           double radius, const Eigen::Vector3d& axis) {
  const mesh::TriangleMesh soup = triangles_near(femur, centre, head_neck_reach(radius));
  return neck_axis_from_soup(soup, neck_facet_extents(soup), centre, radius, axis);
}

HeadSphere head_sphericity(const mesh::TriangleMesh& femur, const Eigen::Vector3d& centre, double radius_mm,
                           const Eigen::Vector3d& neck_axis, const HeadNeckOptions& options) {
  if (!(radius_mm > 0.0) || !centre.allFinite() || !(neck_axis.norm() > 0.0)) {
    throw InputError(options.source, "the given head sphere or neck axis is not valid");
  }
  const HeadFacets f = head_facets_of(triangles_near(femur, centre, 1.4 * radius_mm));
  const auto cap = head_cap(f, centre, 1.4 * radius_mm, neck_axis.normalized(), options.cap_angle_deg);
  return head_robust_sphere(f, cap, HeadBall{centre, radius_mm}, true, options.cap_angle_deg, options);
}

HeadNeck measure_head_neck(const mesh::TriangleMesh& femur, const Eigen::Vector3d& head_centre_guess,
                           const HeadNeckOptions& options) {
  if (femur.triangle_count() == 0) throw InputError(options.source, "mesh has no triangles");
  if (!head_centre_guess.allFinite()) throw InputError(options.source, "the head centre guess is not finite");
  // Initial neck direction: the surface within 45 mm of the head centre leans towards the neck
  // (area-weighted centroid of the facets there).
  const HeadFacets near = head_facets_of(triangles_near(femur, head_centre_guess, 45.0));
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  double area = 0.0;
  std::size_t n = 0;
  for (std::size_t i = 0; i < near.centroid.size(); ++i) {
    if ((near.centroid[i] - head_centre_guess).norm() >= 45.0) continue;
    sum += near.area[i] * near.centroid[i];
    area += near.area[i];
    ++n;
  }
  if (n < 50 || !(area > 0.0)) throw InputError(options.source, "no femoral head near the head centre guess");
  Eigen::Vector3d axis = (sum / area - head_centre_guess).normalized();
  if (!axis.allFinite()) throw InputError(options.source, "no femoral neck direction from the head centre guess");

  // Round 0 on the facets near the guess with a narrow cap (the direction is rough); then the
  // facets within reach of the head, the articular cap and the neck axis alternating.
  const auto cap0 = head_cap(near, head_centre_guess, kFirstHeadReach, axis, 120.0);
  if (cap0.size() < kMinCapFacets) {
    throw InputError(options.source, fmt::format("femoral head not found near the head centre guess ({} head facets)",
                                                 cap0.size()));
  }
  HeadSphere head = head_robust_sphere(near, cap0, head_fit_algebraic(near, cap0, head_centre_guess), false, 120.0,
                                       options, true);
  if (!(head.radius_mm > 5.0 && head.radius_mm < 80.0) || !head.centre.allFinite() ||
      (head.centre - head_centre_guess).norm() > 40.0) {
    throw InputError(options.source, fmt::format("no femoral head sphere near the head centre guess (fit radius "
                                                 "{:.1f} mm, {:.1f} mm from the guess)",
                                                 head.radius_mm, (head.centre - head_centre_guess).norm()));
  }
  const mesh::TriangleMesh local = triangles_near(femur, head.centre, head_neck_reach(head.radius_mm));
  // The facets the head fits and the rough direction look at (within 1.7 radii).
  const HeadFacets f = head_facets_of(triangles_near(local, head.centre, 1.7 * head.radius_mm + 2.0));
  // The rough direction again, now from the fitted centre (a guess several mm off tilts the
  // first one).
  {
    Eigen::Vector3d moment = Eigen::Vector3d::Zero();
    double weight = 0.0;
    for (std::size_t i = 0; i < f.centroid.size(); ++i) {
      if ((f.centroid[i] - head.centre).norm() >= 1.7 * head.radius_mm) continue;
      moment += f.area[i] * f.centroid[i];
      weight += f.area[i];
    }
    const Eigen::Vector3d again = (moment / weight - head.centre).normalized();
    if (weight > 0.0 && again.allFinite()) axis = again;
  }
  HeadNeck out;
  // Into the neck from the rough direction, then 2, 2 and 1 steps between head fits (the head's
  // cap needs the axis only roughly) and one from the final centre: the axis then moves by less
  // than 0.001° per step.
  const std::vector<double> local_extents = neck_facet_extents(local);
  for (int i = 0; i < 2; ++i) {
    const auto coarse = neck_coarse_step(local, local_extents, head.centre, head.radius_mm, axis);
    if (!coarse) throw InputError(options.source, "femoral neck not found (no neck cross-sections)");
    axis = coarse->axis;
  }
  // The triangles the star sections can meet while the axis stays within kNeckRegionDeg of
  // where they were gathered (gathered again when it moves farther).
  Eigen::Vector3d region_axis = axis;
  mesh::TriangleMesh neck_soup = neck_region(local, local_extents, head.centre, head.radius_mm, region_axis);
  std::vector<double> extents = neck_facet_extents(neck_soup);
  for (int round = 0; round < 3; ++round) {
    if (std::acos(std::clamp(axis.dot(region_axis), -1.0, 1.0)) > 0.5 * kNeckRegionDeg * kHeadNeckDeg) {
      region_axis = axis;
      neck_soup = neck_region(local, local_extents, head.centre, head.radius_mm, region_axis);
      extents = neck_facet_extents(neck_soup);
    }
    const auto neck = neck_axis_from_soup(neck_soup, extents, head.centre, head.radius_mm, axis, round < 2 ? 2 : 1);
    if (!neck) throw InputError(options.source, "femoral neck not found (no neck cross-sections)");
    axis = neck->axis;
    const auto cap = head_cap(f, head.centre, 1.4 * head.radius_mm, axis, options.cap_angle_deg);
    head = head_robust_sphere(f, cap, HeadBall{head.centre, head.radius_mm}, false, options.cap_angle_deg, options,
                              round < 2);
  }
  if (std::acos(std::clamp(axis.dot(region_axis), -1.0, 1.0)) > 0.5 * kNeckRegionDeg * kHeadNeckDeg) {
    region_axis = axis;
    neck_soup = neck_region(local, local_extents, head.centre, head.radius_mm, region_axis);
    extents = neck_facet_extents(neck_soup);
  }
  // The neck again from the final centre (the cap above was chosen about its axis).
  const auto neck = neck_axis_from_soup(neck_soup, extents, head.centre, head.radius_mm, axis, 1);
  if (!neck) throw InputError(options.source, "femoral neck not found (no neck cross-sections)");
  out.neck = *neck;
  out.head = head;
  head_sphere_warnings(head, options, out.warnings);
  return out;
}

std::string head_radius_finding(double r) {
  if (r >= 15.0 && r <= 35.0) return "";
  if (r < 0.1) return fmt::format("femoral head radius {:.4g} mm: these look like metres (pass --units m)", r);
  if (r > 1000.0) return fmt::format("femoral head radius {:.4g} mm: these look like millimetres read as metres", r);
  return fmt::format("femoral head radius {:.1f} mm is outside the adult range 15-35 mm", r);
}

}  // namespace orthosim::anatomy
