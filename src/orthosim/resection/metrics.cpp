#include "orthosim/resection/metrics.hpp"

#include <algorithm>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <sstream>
#include <unordered_set>

#include <fmt/format.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_invoke.h>

#include "orthosim/anatomy/alpha_angle.hpp"
#include "orthosim/anatomy/head_neck.hpp"
#include "orthosim/core/atomic_file.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/geometry/closest_point_triangle.hpp"
#include "orthosim/rom/joint.hpp"
#include "orthosim/spatial/point_mesh_query.hpp"

namespace orthosim::resection {
namespace {

constexpr double kMetricsNan = std::numeric_limits<double>::quiet_NaN();
/// A vertex closer than this to the other mesh's surface is untouched (carve's refined facets
/// lie on the original ones to rounding, ~1e-12 mm).
constexpr double kUntouchedMm = 1e-3;
constexpr int kMetricClocks = 24;
constexpr int kMetricRays = 360;

struct MetricsVertexHash {
  std::size_t operator()(const Eigen::Vector3d& p) const {
    std::uint64_t h = 1469598103934665603ull;
    for (int k = 0; k < 3; ++k) {
      std::uint64_t b;
      const double v = p[k];
      std::memcpy(&b, &v, sizeof b);
      h = (h ^ b) * 1099511628211ull;
    }
    return static_cast<std::size_t>(h ^ (h >> 29));
  }
};

/// Distances of every vertex of `from` to the surface of `to`, in parallel. A vertex that is
/// also a vertex of `to` (bit for bit: what a carve leaves untouched) is at 0 without a query;
/// the closest-point hierarchy is built only for the others.
std::vector<double> distances_to_surface(const mesh::TriangleMesh& from, const mesh::TriangleMesh& to,
                                         const std::string& source) {
  std::unordered_set<Eigen::Vector3d, MetricsVertexHash> shared(to.vertices.begin(), to.vertices.end());
  std::vector<std::size_t> others;
  for (std::size_t v = 0; v < from.vertices.size(); ++v)
    if (!shared.count(from.vertices[v])) others.push_back(v);
  std::vector<double> d(from.vertices.size(), 0.0);
  if (others.empty()) return d;
  const spatial::PointMeshQuery query(to, {}, {}, source);
  tbb::parallel_for(std::size_t{0}, others.size(), [&](std::size_t i) {
    const std::size_t v = others[i];
    d[v] = std::sqrt(query.closest_point(from.vertices[v]).squared_distance);
  });
  return d;
}

/// A facet where the two surfaces differ, described in the frames the figures use.
struct ChangedFacet {
  double axial_min, axial_max;     ///< along the neck axis, from its head centre
  double arc_from, arc_width;      ///< clock arc (deg) about the neck axis; width 360: all
  double min_distance;             ///< from the head centre (closest point of the facet)
  double max_theta_deg;            ///< largest angle of a corner from the neck axis
};

/// The arc of clock angles (degrees) a facet spans about an axis: from its first corner's angle,
/// the signed offsets of the others; a facet around the axis (arc over 180°) spans everything.
void clock_arc(const anatomy::ClockFrame& f, const Eigen::Vector3d& centre, const Eigen::Vector3d (&p)[3],
               double& from, double& width) {
  double a[3];
  for (int k = 0; k < 3; ++k) a[k] = f.clock_of(p[k] - centre);
  double lo = 0, hi = 0;
  for (int k = 1; k < 3; ++k) {
    double d = a[k] - a[0];
    while (d > 180.0) d -= 360.0;
    while (d <= -180.0) d += 360.0;
    lo = std::min(lo, d);
    hi = std::max(hi, d);
  }
  if (hi - lo >= 180.0) {
    from = 0;
    width = 360;
    return;
  }
  from = a[0] + lo;
  if (from < 0) from += 360.0;
  width = hi - lo;
}

bool arc_contains(double from, double width, double clock_deg, double margin_deg) {
  if (width >= 360.0) return true;
  double d = clock_deg - (from - margin_deg);
  d = std::fmod(d, 360.0);
  if (d < 0) d += 360.0;
  return d <= width + 2 * margin_deg;
}

/// "12:00, 12:30 and 1:00" → ranges of consecutive half hours: "4:00–11:30".
std::string clock_ranges(const std::vector<bool>& on) {
  const int n = static_cast<int>(on.size());
  if (std::all_of(on.begin(), on.end(), [](bool b) { return b; })) return "every clock position";
  // Start after an "off" position so that a run across 12 o'clock stays one.
  int start = 0;
  while (start < n && on[static_cast<std::size_t>(start)]) ++start;
  std::vector<std::string> parts;
  for (int i = 1; i <= n; ++i) {
    const int k = (start + i) % n;
    if (!on[static_cast<std::size_t>(k)]) continue;
    int e = k;
    while (i < n && on[static_cast<std::size_t>((start + i + 1) % n)]) {
      ++i;
      e = (start + i) % n;
    }
    const double hk = 12.0 * k / n, he = 12.0 * e / n;
    parts.push_back(k == e ? rom::clock_text(hk) : rom::clock_text(hk) + "–" + rom::clock_text(he));
  }
  std::string s;
  for (std::size_t i = 0; i < parts.size(); ++i) s += (i ? ", " : "") + parts[i];
  return s;
}

struct AlphaRun {
  anatomy::AlphaAngleResult whole;  ///< hours 12:00, 1:00, … and the fine sweep's maximum
  anatomy::AlphaAngleResult half;   ///< the same frame turned by half an hour: 12:30, 1:30, …
  bool ok = false;
  std::string error;
};

}  // namespace

std::array<float, 3> depth_colour(double depth, double max_depth) {
  if (!(depth > kUntouchedMm)) return {0.86f, 0.80f, 0.70f};
  const double t = max_depth > 0 ? std::clamp(depth / max_depth, 0.0, 1.0) : 1.0;
  // Yellow (1, 0.9, 0.2) → orange → dark red (0.55, 0, 0).
  return {static_cast<float>(1.0 - 0.45 * t), static_cast<float>(0.9 * (1.0 - t)), static_cast<float>(0.2 * (1.0 - t))};
}

std::vector<float> resection_depth_map(const mesh::TriangleMesh& original, const mesh::TriangleMesh& resected) {
  const std::vector<double> d = distances_to_surface(resected, original, "original femur");
  std::vector<float> out(d.size());
  for (std::size_t v = 0; v < d.size(); ++v) out[v] = d[v] > kUntouchedMm ? static_cast<float>(d[v]) : 0.0f;
  return out;
}

ResectionMetrics measure_resection(const ResectionMetricsInput& in) {
  const auto t0 = std::chrono::steady_clock::now();
  if (!in.before || !in.after || in.before->triangles.empty() || in.after->triangles.empty())
    throw InputError(in.source, "the femur before and after the resection must both be non-empty meshes");
  const mesh::TriangleMesh& before = *in.before;
  const mesh::TriangleMesh& after = *in.after;
  ResectionMetrics m;
  const Eigen::Matrix3d axes = in.frames.femur_from_femoral_frame.linear();
  const Eigen::Vector3d superior = axes.col(2);
  const Eigen::Vector3d anterior = -anatomy::side_sign(in.frames.side) * axes.col(1);

  // --- Alpha angle: the pre-operative head sphere and neck axis, for both meshes ---------------
  anatomy::HeadNeckOptions hn_options;
  hn_options.source = in.source;
  const anatomy::HeadNeck hn = anatomy::measure_head_neck(before, in.frames.head_centre_mm, hn_options);
  anatomy::AlphaAngleOptions ao;
  ao.source = in.source;
  ao.frame = anatomy::AlphaAngleOptions::Frame{hn.head.centre, hn.head.radius_mm, hn.neck.axis};
  m.head_centre_mm = hn.head.centre;
  m.head_radius_mm = hn.head.radius_mm;
  m.neck_axis = hn.neck.axis;
  const anatomy::ClockFrame frame = anatomy::ClockFrame::make(hn.neck.axis, superior, anterior);
  // The half hours: the same measurement with 12 o'clock turned to 12:30 (the fine sweep, at
  // 5° steps, is the same set of clock planes).
  const Eigen::Vector3d half_up = frame.hand(15.0), half_front = frame.hand(105.0);
  AlphaRun runs[2];
  auto alpha_of = [&](const mesh::TriangleMesh& femur, AlphaRun& run) {
    try {
      run.whole = anatomy::measure_alpha_angle(femur, hn.head.centre, superior, anterior, ao);
      run.half = anatomy::measure_alpha_angle(femur, hn.head.centre, half_up, half_front, ao);
      run.ok = true;
    } catch (const InputError& e) {
      run.error = e.what();
    }
  };

  // --- Sections along the neck axis and the depth map, alongside ------------------------------
  const NeckAxis neck{hn.head.centre, hn.neck.axis, hn.head.radius_mm};
  const double R = neck.head_radius_mm;
  std::vector<double> grid;
  for (int k = 0;; ++k) {
    const double d = 0.5 * R + m.section_step_mm * k;
    if (d > 1.8 * R + 1e-9) break;
    grid.push_back(d);
  }
  NeckSections grid_before, grid_after;
  std::vector<double> depth_after, depth_before;
  tbb::parallel_invoke([&] { alpha_of(before, runs[0]); }, [&] { alpha_of(after, runs[1]); },
                       [&] { grid_before = neck_sections(before, neck, frame.up, frame.front, grid, kMetricRays); },
                       [&] { grid_after = neck_sections(after, neck, frame.up, frame.front, grid, kMetricRays); },
                       [&] { depth_after = distances_to_surface(after, before, in.source + " (original)"); },
                       [&] { depth_before = distances_to_surface(before, after, in.source + " (resected)"); });
  if (!runs[0].ok) throw InputError(in.source, "alpha angle of the original femur: " + runs[0].error);
  if (!runs[1].ok) m.alpha_warnings.push_back("after: alpha angle not measured: " + runs[1].error);
  for (int k = 0; k < 2; ++k) {
    if (!runs[k].ok) continue;
    for (const auto& w : runs[k].whole.warnings) m.alpha_warnings.push_back((k ? "after: " : "before: ") + w);
  }
  auto set = [](BeforeAfter& ba, int k, double v) { (k ? ba.after : ba.before) = v; };
  for (int k = 0; k < 2; ++k) {
    if (!runs[k].ok) continue;
    set(m.alpha_threshold_mm, k, runs[k].whole.threshold_mm);
    set(m.alpha_max_deg, k, runs[k].whole.max_alpha_deg);
    set(m.alpha_max_clock_h, k, runs[k].whole.max_clock_h);
  }
  m.clocks.resize(kMetricClocks);
  for (int c = 0; c < kMetricClocks; ++c) {
    ClockMetrics& cm = m.clocks[static_cast<std::size_t>(c)];
    cm.clock_h = 0.5 * c;
    for (int k = 0; k < 2; ++k) {
      if (!runs[k].ok) continue;
      const auto& r = c % 2 == 0 ? runs[k].whole : runs[k].half;
      const auto& clocks = r.clocks;
      if (static_cast<std::size_t>(c / 2) < clocks.size()) set(cm.alpha_deg, k, clocks[static_cast<std::size_t>(c / 2)].alpha_deg);
    }
  }

  // The junction: where the head's sphere meets a neck of the pre-operative waist's mean radius.
  double waist_area = std::numeric_limits<double>::infinity();
  for (std::size_t k = 0; k < grid.size(); ++k)
    if (std::isfinite(grid_before.area_mm2[k])) waist_area = std::min(waist_area, grid_before.area_mm2[k]);
  if (!std::isfinite(waist_area))
    throw InputError(in.source, fmt::format("no closed neck section found 0.5–1.8 head radii ({:.1f} mm) along the neck axis", R));
  m.waist_radius_mm = std::sqrt(waist_area / M_PI);
  m.junction_mm = m.waist_radius_mm < R ? std::max(0.5 * R, std::sqrt(R * R - m.waist_radius_mm * m.waist_radius_mm)) : 0.5 * R;

  // Extra planes: the junction and each region's centroid.
  std::vector<double> extra{m.junction_mm};
  for (const auto& c : in.region_centroids_mm) extra.push_back((c - neck.head_centre).dot(neck.axis));
  NeckSections extra_before, extra_after;
  tbb::parallel_invoke([&] { extra_before = neck_sections(before, neck, frame.up, frame.front, extra, kMetricRays); },
                       [&] { extra_after = neck_sections(after, neck, frame.up, frame.front, extra, kMetricRays); });
  m.sections.resize(grid.size());
  for (std::size_t k = 0; k < grid.size(); ++k)
    m.sections[k] = {grid[k], {grid_before.area_mm2[k], grid_after.area_mm2[k]}};
  m.at_junction = {m.junction_mm, {extra_before.area_mm2[0], extra_after.area_mm2[0]}};
  for (std::size_t r = 0; r < in.region_centroids_mm.size(); ++r)
    m.at_regions.push_back({extra[r + 1], {extra_before.area_mm2[r + 1], extra_after.area_mm2[r + 1]}});
  m.min_before.area_mm2 = {std::numeric_limits<double>::infinity(), kMetricsNan};
  m.min_after.area_mm2 = {kMetricsNan, std::numeric_limits<double>::infinity()};
  for (const auto& s : m.sections) {
    if (s.distance_mm < m.junction_mm - 1e-9) continue;
    if (s.area_mm2.before < m.min_before.area_mm2.before) m.min_before = s;
    if (s.area_mm2.after < m.min_after.area_mm2.after) m.min_after = s;
  }
  if (!std::isfinite(m.min_before.area_mm2.before)) m.min_before = {kMetricsNan, {}};
  if (!std::isfinite(m.min_after.area_mm2.after)) m.min_after = {kMetricsNan, {}};

  // Offsets: head radius − the neck's radius along each clock hand at its waist, beyond the
  // junction (Eijer et al. 2001).
  const int rays_per_clock = kMetricRays / kMetricClocks;
  for (int k = 0; k < 2; ++k) {
    const NeckSections& s = k ? grid_after : grid_before;
    for (int c = 0; c < kMetricClocks; ++c) {
      double best = std::numeric_limits<double>::infinity(), where = kMetricsNan;
      for (std::size_t p = 0; p < grid.size(); ++p) {
        if (grid[p] < m.junction_mm - 1e-9) continue;
        const double rho = s.rho_mm[p * kMetricRays + static_cast<std::size_t>(c * rays_per_clock)];
        if (rho < best) {
          best = rho;
          where = grid[p];
        }
      }
      ClockMetrics& cm = m.clocks[static_cast<std::size_t>(c)];
      if (!std::isfinite(best)) continue;
      set(cm.offset_mm, k, R - best);
      set(cm.offset_ratio, k, (R - best) / (2 * R));
      set(cm.waist_distance_mm, k, where);
    }
  }
  m.anterior = m.clocks[6];

  // --- Depth map ----------------------------------------------------------------------------
  m.depth_mm.resize(after.vertices.size());
  for (std::size_t v = 0; v < after.vertices.size(); ++v) {
    const double d = depth_after[v] > kUntouchedMm ? depth_after[v] : 0.0;
    m.depth_mm[v] = static_cast<float>(d);
    if (d > 0) ++m.changed_vertices_after;
    if (d > m.max_depth_mm) {
      m.max_depth_mm = d;
      m.max_depth_at_mm = after.vertices[v];
    }
  }
  for (double d : depth_before)
    if (d > kUntouchedMm) ++m.changed_vertices_before;

  // --- What cannot change by construction ---------------------------------------------------
  std::vector<ChangedFacet> changed;
  auto collect = [&](const mesh::TriangleMesh& mesh, const std::vector<double>& dist) {
    for (std::size_t t = 0; t < mesh.triangle_count(); ++t) {
      const auto& tri = mesh.triangles[t];
      if (!(dist[static_cast<std::size_t>(tri[0])] > kUntouchedMm || dist[static_cast<std::size_t>(tri[1])] > kUntouchedMm ||
            dist[static_cast<std::size_t>(tri[2])] > kUntouchedMm))
        continue;
      const Eigen::Vector3d p[3] = {mesh.corner(t, 0), mesh.corner(t, 1), mesh.corner(t, 2)};
      ChangedFacet f{};
      f.axial_min = std::numeric_limits<double>::infinity();
      f.axial_max = -f.axial_min;
      f.max_theta_deg = 0;
      for (const auto& q : p) {
        const double h = (q - neck.head_centre).dot(neck.axis);
        f.axial_min = std::min(f.axial_min, h);
        f.axial_max = std::max(f.axial_max, h);
        const Eigen::Vector3d v = q - hn.head.centre;
        const double theta = std::acos(std::clamp(v.normalized().dot(hn.neck.axis), -1.0, 1.0)) * 180.0 / M_PI;
        f.max_theta_deg = std::max(f.max_theta_deg, theta);
      }
      clock_arc(frame, neck.head_centre, p, f.arc_from, f.arc_width);
      f.min_distance = (geometry::closest_point_on_triangle(hn.head.centre, p[0], p[1], p[2]).point - hn.head.centre).norm();
      changed.push_back(f);
    }
  };
  collect(after, depth_after);
  collect(before, depth_before);
  auto& said = m.unchanged_by_construction;
  if (changed.empty()) {
    said.push_back("nothing removed: the resected femur's surface is the original's, so no figure can change");
    for (auto& c : m.clocks) c.alpha_unchanged = c.offset_unchanged = true;
    for (auto& s : m.sections) s.unchanged = true;
    m.anterior = m.clocks[6];
    m.at_junction.unchanged = m.min_before.unchanged = m.min_after.unchanged = true;
    for (auto& s : m.at_regions) s.unchanged = true;
  } else {
    // Alpha: a clock plane that no changed facet crosses, with the same exit threshold; or one
    // cut only beyond radius + max(threshold, lesion height), where every exceedance of the
    // contour keeps its extent and stays a lesion (point A cannot move).
    const bool same_threshold = runs[1].ok && m.alpha_threshold_mm.before == m.alpha_threshold_mm.after;
    const double reach = 3.0 * hn.head.radius_mm;  // the alpha contours' reach
    const double far = hn.head.radius_mm + std::max(m.alpha_threshold_mm.before, ao.min_lesion_height_mm);
    bool cap_touched = false;
    for (const auto& f : changed) cap_touched = cap_touched || (f.max_theta_deg > ao.theta_start_deg - 5.0 && f.min_distance < reach);
    std::vector<bool> alpha_same(kMetricClocks, false), alpha_far(kMetricClocks, false), offset_same(kMetricClocks, false);
    for (int c = 0; c < kMetricClocks; ++c) {
      const double deg = 15.0 * c;
      bool crossed = false, crossed_near = false, crossed_offset = false;
      for (const auto& f : changed) {
        if (f.min_distance < reach && arc_contains(f.arc_from, f.arc_width, deg, 0.01)) {
          crossed = true;
          crossed_near = crossed_near || f.min_distance <= far;
        }
        if (f.axial_max >= m.junction_mm - 1e-9 && f.axial_min <= grid.back() + 1e-9 &&
            arc_contains(f.arc_from, f.arc_width, deg, 0.01))
          crossed_offset = true;
      }
      ClockMetrics& cm = m.clocks[static_cast<std::size_t>(c)];
      cm.alpha_unchanged = same_threshold && !crossed_near;
      alpha_same[static_cast<std::size_t>(c)] = same_threshold && !crossed;
      alpha_far[static_cast<std::size_t>(c)] = same_threshold && crossed && !crossed_near;
      cm.offset_unchanged = !crossed_offset;
      offset_same[static_cast<std::size_t>(c)] = cm.offset_unchanged;
    }
    m.anterior = m.clocks[6];
    if (!cap_touched && same_threshold)
      said.push_back(fmt::format("the alpha angle's exit threshold ({:.2f} mm beyond the head radius, from the articular cap "
                                 "beyond {:.0f}° from the neck axis): no surface changed on the cap",
                                 m.alpha_threshold_mm.before, ao.theta_start_deg));
    if (std::any_of(alpha_same.begin(), alpha_same.end(), [](bool b) { return b; }))
      said.push_back("alpha angle at " + clock_ranges(alpha_same) + ": no surface changed in those clock planes");
    if (std::any_of(alpha_far.begin(), alpha_far.end(), [](bool b) { return b; }))
      said.push_back(fmt::format("alpha angle at {}: bone removed there only beyond {:.2f} mm from the head centre (radius + "
                                 "max(threshold, lesion height)), where the contour's exit point A cannot move",
                                 clock_ranges(alpha_far), far));
    if (std::any_of(offset_same.begin(), offset_same.end(), [](bool b) { return b; }))
      said.push_back("head–neck offset at " + clock_ranges(offset_same) +
                     ": no surface changed along those clock hands beyond the junction");
    auto plane_unchanged = [&](double d) {
      return std::none_of(changed.begin(), changed.end(),
                          [&](const ChangedFacet& f) { return f.axial_min <= d + 1e-9 && f.axial_max >= d - 1e-9; });
    };
    for (auto& s : m.sections) s.unchanged = plane_unchanged(s.distance_mm);
    m.at_junction.unchanged = plane_unchanged(m.junction_mm);
    for (auto& s : m.at_regions) s.unchanged = plane_unchanged(s.distance_mm);
    bool beyond = true;
    for (const auto& s : m.sections)
      if (s.distance_mm >= m.junction_mm - 1e-9) beyond = beyond && s.unchanged;
    m.min_before.unchanged = m.min_after.unchanged = beyond;
    // Runs of unchanged planes, as distance ranges.
    std::string runs_text;
    for (std::size_t k = 0; k < m.sections.size();) {
      if (!m.sections[k].unchanged) {
        ++k;
        continue;
      }
      std::size_t e = k;
      while (e + 1 < m.sections.size() && m.sections[e + 1].unchanged) ++e;
      runs_text += fmt::format("{}{:.1f}–{:.1f} mm ({:.2f}–{:.2f} R)", runs_text.empty() ? "" : ", ", m.sections[k].distance_mm,
                               m.sections[e].distance_mm, m.sections[k].distance_mm / R, m.sections[e].distance_mm / R);
      k = e + 1;
    }
    if (!runs_text.empty())
      said.push_back("neck sections at " + runs_text + " from the head centre: no surface changed in those planes");
    if (m.at_junction.unchanged)
      said.push_back(fmt::format("neck section at the junction ({:.1f} mm): no surface changed in its plane", m.junction_mm));
    if (beyond) said.push_back("smallest neck section beyond the junction: no surface changed in any plane beyond it");
  }
  m.time_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return m;
}

namespace {

nlohmann::json metric_number(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }
nlohmann::json metric_pair(const BeforeAfter& ba) {
  return {{"before", metric_number(ba.before)}, {"after", metric_number(ba.after)}};
}
nlohmann::json metric_vec(const Eigen::Vector3d& v) { return nlohmann::json::array({v.x(), v.y(), v.z()}); }
nlohmann::json metric_plane(const SectionPlane& s) {
  return {{"distance_mm", metric_number(s.distance_mm)}, {"area_mm2", metric_pair(s.area_mm2)}, {"unchanged", s.unchanged}};
}
nlohmann::json metric_clock(const ClockMetrics& c) {
  return {{"clock", rom::clock_text(c.clock_h)},
          {"clock_h", c.clock_h},
          {"alpha_deg", metric_pair(c.alpha_deg)},
          {"offset_mm", metric_pair(c.offset_mm)},
          {"offset_ratio", metric_pair(c.offset_ratio)},
          {"waist_distance_mm", metric_pair(c.waist_distance_mm)},
          {"alpha_unchanged", c.alpha_unchanged},
          {"offset_unchanged", c.offset_unchanged}};
}

}  // namespace

nlohmann::json metrics_to_json(const ResectionMetrics& m) {
  nlohmann::json j;
  j["frame"] = {{"head_centre_mm", metric_vec(m.head_centre_mm)},
                {"head_radius_mm", m.head_radius_mm},
                {"neck_axis", metric_vec(m.neck_axis)},
                {"source", "anatomy::measure_head_neck on the original femur"}};
  j["alpha"] = {{"threshold_mm", metric_pair(m.alpha_threshold_mm)},
                {"max_deg", metric_pair(m.alpha_max_deg)},
                {"max_clock", {{"before", std::isfinite(m.alpha_max_clock_h.before) ? nlohmann::json(rom::clock_text(m.alpha_max_clock_h.before)) : nlohmann::json(nullptr)},
                               {"after", std::isfinite(m.alpha_max_clock_h.after) ? nlohmann::json(rom::clock_text(m.alpha_max_clock_h.after)) : nlohmann::json(nullptr)}}},
                {"warnings", m.alpha_warnings}};
  j["clocks"] = nlohmann::json::array();
  for (const auto& c : m.clocks) j["clocks"].push_back(metric_clock(c));
  j["anterior"] = metric_clock(m.anterior);
  nlohmann::json planes = nlohmann::json::array();
  for (const auto& s : m.sections) planes.push_back(metric_plane(s));
  nlohmann::json regions = nlohmann::json::array();
  for (const auto& s : m.at_regions) regions.push_back(metric_plane(s));
  j["neck_sections"] = {{"step_mm", m.section_step_mm},
                        {"junction_mm", m.junction_mm},
                        {"waist_radius_mm", m.waist_radius_mm},
                        {"at_junction", metric_plane(m.at_junction)},
                        {"minimum_beyond_junction", {{"before", metric_plane(m.min_before)}, {"after", metric_plane(m.min_after)}}},
                        {"at_regions", regions},
                        {"planes", planes}};
  j["depth"] = {{"max_mm", m.max_depth_mm},
                {"max_at_mm", metric_vec(m.max_depth_at_mm)},
                {"changed_vertices", m.changed_vertices_after},
                {"vertices", m.depth_mm.size()},
                {"original_vertices_removed", m.changed_vertices_before},
                {"untouched_below_mm", kUntouchedMm}};
  j["unchanged_by_construction"] = m.unchanged_by_construction;
  j["time_ms"] = m.time_ms;
  return j;
}

// --- The depth map as PLY ------------------------------------------------------------------------

namespace {

static_assert(std::endian::native == std::endian::little, "the depth PLY is written and read as little-endian bytes");

constexpr const char* kDepthPlyVertexProperties =
    "property float x\nproperty float y\nproperty float z\nproperty float depth_mm\n"
    "property uchar red\nproperty uchar green\nproperty uchar blue\n";
constexpr std::size_t kDepthPlyVertexBytes = 4 * 4 + 3;
constexpr std::size_t kDepthPlyFaceBytes = 1 + 3 * 4;

template <typename T>
void put_bytes(std::string& out, T v) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  out.append(b, sizeof(T));
}

}  // namespace

void write_depth_ply(const std::filesystem::path& path, const mesh::TriangleMesh& mesh, const std::vector<float>& depth) {
  if (depth.size() != mesh.vertices.size())
    throw InputError(path.string(), fmt::format("{} depths for {} vertices", depth.size(), mesh.vertices.size()));
  double max_depth = 0;
  for (float d : depth) max_depth = std::max(max_depth, static_cast<double>(d));
  std::string out = fmt::format(
      "ply\nformat binary_little_endian 1.0\ncomment orthosim resection depth map: depth_mm = distance to the original "
      "femur surface (mm), colour yellow to dark red up to {:.3f} mm\nelement vertex {}\n{}element face {}\n"
      "property list uchar int vertex_indices\nend_header\n",
      max_depth, mesh.vertices.size(), kDepthPlyVertexProperties, mesh.triangles.size());
  out.reserve(out.size() + mesh.vertices.size() * kDepthPlyVertexBytes + mesh.triangles.size() * kDepthPlyFaceBytes);
  for (std::size_t v = 0; v < mesh.vertices.size(); ++v) {
    for (int k = 0; k < 3; ++k) put_bytes(out, static_cast<float>(mesh.vertices[v][k]));
    put_bytes(out, depth[v]);
    const auto rgb = depth_colour(depth[v], max_depth);
    for (float c : rgb) put_bytes(out, static_cast<std::uint8_t>(std::lround(std::clamp(c, 0.0f, 1.0f) * 255.0f)));
  }
  for (const auto& t : mesh.triangles) {
    put_bytes(out, std::uint8_t{3});
    for (int k = 0; k < 3; ++k) put_bytes(out, static_cast<std::int32_t>(t[static_cast<std::size_t>(k)]));
  }
  write_file_atomically(path, [&](std::ostream& s) { s.write(out.data(), static_cast<std::streamsize>(out.size())); }, true);
}

DepthMesh read_depth_ply(const std::filesystem::path& path) {
  const std::string bytes = read_file(path);
  const std::string src = path.string();
  const auto end = bytes.find("end_header\n");
  if (bytes.rfind("ply\n", 0) != 0 || end == std::string::npos) throw InputError(src, "not a PLY file with a header");
  std::istringstream header(bytes.substr(0, end));
  std::string line, vertex_props;
  std::size_t vertices = 0, faces = 0;
  bool format_ok = false, in_vertex = false, face_ok = false;
  auto count_of = [&](const std::string& text) {
    std::size_t used = 0;
    unsigned long long n = 0;
    try {
      n = std::stoull(text, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != text.size() || text.empty()) throw InputError(src, "bad element count '" + text + "'");
    return static_cast<std::size_t>(n);
  };
  while (std::getline(header, line)) {
    if (line == "ply" || line.rfind("comment", 0) == 0) continue;
    if (line == "format binary_little_endian 1.0") {
      format_ok = true;
    } else if (line.rfind("element vertex ", 0) == 0) {
      vertices = count_of(line.substr(15));
      in_vertex = true;
    } else if (line.rfind("element face ", 0) == 0) {
      faces = count_of(line.substr(13));
      in_vertex = false;
    } else if (line.rfind("property ", 0) == 0 && in_vertex) {
      vertex_props += line + "\n";
    } else if (line == "property list uchar int vertex_indices" && !in_vertex) {
      face_ok = true;
    } else {
      throw InputError(src, "unexpected header line '" + line + "' (not a depth map written by orthosim)");
    }
  }
  if (!format_ok || !face_ok || vertex_props != kDepthPlyVertexProperties)
    throw InputError(src, "the header is not that of an orthosim depth map (binary x, y, z, depth_mm, red, green, blue)");
  const std::size_t body = end + 11;
  // Sizes checked before anything is allocated for the counts the header claims.
  if (vertices > bytes.size() / kDepthPlyVertexBytes || faces > bytes.size() / kDepthPlyFaceBytes ||
      bytes.size() - body != vertices * kDepthPlyVertexBytes + faces * kDepthPlyFaceBytes)
    throw InputError(src, fmt::format("{} bytes of data for {} vertices and {} faces", bytes.size() - body, vertices, faces));
  DepthMesh out;
  out.mesh.vertices.resize(vertices);
  out.depth_mm.resize(vertices);
  const char* p = bytes.data() + body;
  for (std::size_t v = 0; v < vertices; ++v, p += kDepthPlyVertexBytes) {
    float f[4];
    std::memcpy(f, p, sizeof f);
    if (!std::isfinite(f[0]) || !std::isfinite(f[1]) || !std::isfinite(f[2]) || !std::isfinite(f[3]))
      throw InputError(src, fmt::format("vertex {} is not finite", v));
    out.mesh.vertices[v] = Eigen::Vector3d(f[0], f[1], f[2]);
    out.depth_mm[v] = f[3];
  }
  out.mesh.triangles.resize(faces);
  for (std::size_t t = 0; t < faces; ++t, p += kDepthPlyFaceBytes) {
    if (static_cast<unsigned char>(*p) != 3) throw InputError(src, fmt::format("face {} is not a triangle", t));
    std::int32_t idx[3];
    std::memcpy(idx, p + 1, sizeof idx);
    for (int k = 0; k < 3; ++k) {
      if (idx[k] < 0 || static_cast<std::size_t>(idx[k]) >= vertices)
        throw InputError(src, fmt::format("face {} refers to vertex {} of {}", t, idx[k], vertices));
      out.mesh.triangles[t][static_cast<std::size_t>(k)] = idx[k];
    }
  }
  return out;
}

}  // namespace orthosim::resection
