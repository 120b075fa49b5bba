#include "orthosim/resection/resection.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <limits>
#include <cmath>
#include <map>
#include <set>
#include <tuple>
#include <unordered_set>

#include <fmt/format.h>
#include <tbb/parallel_for.h>

#include "orthosim/anatomy/alpha_angle.hpp"
#include "orthosim/collision/collision.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/core/parse_number.hpp"
#include "orthosim/mesh/checks.hpp"
#include "orthosim/mesh/measures.hpp"
#include "orthosim/resection/metrics.hpp"
#include "orthosim/resection/seed_method.hpp"
#include "orthosim/resection/sphericity.hpp"
#include "orthosim/resection/swept_volume.hpp"
#include "orthosim/rom/motion.hpp"
#include "orthosim/spatial/point_mesh_query.hpp"

namespace orthosim::resection {

Method parse_method(const std::string& text, const std::string& source) {
  if (text == "volume") return Method::volume;
  if (text == "seed") return Method::seed;
  throw InputError(source, "must be volume or seed, got '" + text + "'");
}

std::string to_string(Method m) { return m == Method::volume ? "volume" : "seed"; }

Target parse_target(const std::string& text, const std::string& source) {
  const auto colon = text.find(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 >= text.size())
    throw InputError(source, "expected MOTION:ANGLE (e.g. ir90:14), got '" + text + "'");
  Target t;
  t.motion = text.substr(0, colon);
  if (!t.sphericity()) (void)rom::builtin_motion(t.motion, source);  // validates the name
  const auto angle = parse_double(std::string_view(text).substr(colon + 1));
  if (!angle) throw InputError(source, "the angle of '" + text + "' is not a finite number of degrees");
  t.angle_deg = *angle;
  if (t.sphericity() && !(t.angle_deg >= 30 && t.angle_deg <= 90))
    throw InputError(source, fmt::format("alpha:{} — an alpha angle to restore must be 30–90°", t.angle_deg));
  return t;
}

std::pair<double, double> parse_clock_range(const std::string& text, const std::string& source) {
  auto clock = [&](const std::string& part) {
    const auto colon = part.find(':');
    const std::string_view view(part);
    const auto hours = parse_integer(view.substr(0, colon));
    const auto minutes = colon == std::string::npos ? std::optional<long long>(0) : parse_integer(view.substr(colon + 1));
    const long long h = hours && minutes ? *hours : -1, m = minutes.value_or(-1);
    if (h < 1 || h > 12 || m < 0 || m > 59)
      throw InputError(source, "expected a clock range FROM-TO such as 11:00-3:30, got '" + text + "'");
    return (h % 12) * 30.0 + m * 0.5;
  };
  const auto dash = text.find('-');
  if (dash == std::string::npos) throw InputError(source, "expected a clock range FROM-TO such as 11:00-3:30, got '" + text + "'");
  const double from = clock(text.substr(0, dash));
  double to = clock(text.substr(dash + 1));
  if (to <= from) to += 360.0;
  return {from, to};
}

void ResectionOptions::validate() const {
  auto positive_upto = [](double v, double hi, const char* field, const char* what) {
    if (!(v > 0) || !(v <= hi)) throw InputError(field, fmt::format("must be in (0, {}] {}, got {}", hi, what, v));
  };
  if (!(margin_mm >= 0) || !std::isfinite(margin_mm))
    throw InputError("ResectionOptions::margin_mm", fmt::format("must be a finite distance ≥ 0 mm, got {}", margin_mm));
  if (!(registration_margin_mm >= 0) || !(registration_margin_mm <= 10))
    throw InputError("ResectionOptions::registration_margin_mm",
                     fmt::format("must be 0–10 mm, got {}", registration_margin_mm));
  positive_upto(voxel_mm, 5, "ResectionOptions::voxel_mm", "mm");
  positive_upto(sweep_step_deg, 5, "ResectionOptions::sweep_step_deg", "degrees");
  positive_upto(seed_step_deg, 10, "ResectionOptions::seed_step_deg", "degrees");
  positive_upto(limits.max_depth_mm, 30, "ResectionLimits::max_depth_mm", "mm");
  if (limits.min_neck_section_mm2 && !(*limits.min_neck_section_mm2 >= 0))
    throw InputError("ResectionLimits::min_neck_section_mm2", "must be ≥ 0 mm²");
  if (limits.min_neck_section_fraction &&
      !(*limits.min_neck_section_fraction >= 0 && *limits.min_neck_section_fraction < 1))
    throw InputError("ResectionLimits::min_neck_section_fraction", "must be in [0, 1)");
}

std::vector<Eigen::Isometry3d> sweep_poses(const anatomy::HipFrames& frames, const rom::Motion& motion,
                                           double from, double to, double max_step) {
  const int n = std::max(1, static_cast<int>(std::ceil((to - from) / max_step - 1e-9)));
  std::vector<Eigen::Isometry3d> poses;
  poses.reserve(static_cast<std::size_t>(n) + 1);
  for (int k = 0; k <= n; ++k) poses.push_back(frames.pelvis_from_femur(motion.at(from + (to - from) * k / n)));
  return poses;
}

namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

struct Joint {
  std::shared_ptr<const collision::Body> pelvis, femur;
  std::unique_ptr<rom::CollisionEvaluator> evaluator;
  rom::JointModel model;
};

std::unique_ptr<Joint> make_joint(const mesh::TriangleMesh& pelvis, std::shared_ptr<const collision::Body> pelvis_body,
                                  const mesh::TriangleMesh& femur, const anatomy::HipFrames& frames,
                                  const std::shared_ptr<const rom::ArticularSurfaces>& articular) {
  auto j = std::make_unique<Joint>();
  if (pelvis_body) {
    j->pelvis = std::move(pelvis_body);
  } else {
    collision::BodyOptions pb;
    pb.rotation_centre = frames.joint_centre_mm;
    if (articular) {
      pb.articular_triangles = articular->acetabulum.articular_triangles;
      pb.keep_ungrouped_tree = false;
    }
    j->pelvis = collision::make_body(pelvis, pb);
  }
  collision::BodyOptions fb;
  fb.rotation_centre = frames.head_centre_mm;
  if (articular) {
    // This femur's own triangles on the head sphere: after a resection the reshaped junction
    // that lies on the sphere moves in the socket like the head.
    fb.articular_triangles = rom::head_triangles(femur, articular->head, articular->head_tolerance_mm);
    fb.keep_ungrouped_tree = false;
  }
  j->femur = collision::make_body(femur, fb);
  j->evaluator = std::make_unique<rom::CollisionEvaluator>(j->pelvis, j->femur);
  j->model.evaluator = j->evaluator.get();
  j->model.frames = frames;
  rom::estimate_joint_radii(j->model, pelvis, femur);
  if (articular) {
    auto a = std::make_shared<rom::ArticularSurfaces>(*articular);
    a->femur_triangles = j->femur->has_articular_flags() ? fb.articular_triangles : std::vector<std::uint8_t>{};
    j->model.articular = std::move(a);
  }
  return j;
}

Region describe_region(const VoxelRegion& vr, mesh::TriangleMesh mesh, const NeckAxis& neck,
                       const anatomy::HipFrames& frames) {
  Region r;
  r.mesh = std::move(mesh);
  r.volume_mm3 = mesh::signed_volume(r.mesh);
  r.max_depth_mm = vr.max_depth_mm;
  r.centroid_mm = vr.centroid;
  r.bbox = vr.bbox;
  r.voxels = vr.voxels.size();
  r.clock_hours = neck_clock_hours(vr.centroid, neck, frames);
  r.clock = rom::clock_text(r.clock_hours);
  return r;
}


void report_progress(const ResectionOptions& o, const std::string& line) {
  if (o.progress) o.progress(line);
}

/// The current ROM of every motion the plan involves (targets, then the six).
std::map<std::string, rom::MotionResult> simulate_before(const Joint& before, const std::vector<Target>& targets,
                                                         const ResectionOptions& options) {
  std::vector<std::string> motions;
  for (const auto& t : targets)
    if (!t.sphericity() && std::find(motions.begin(), motions.end(), t.motion) == motions.end()) motions.push_back(t.motion);
  if (options.closed_loop_all_six)
    for (const auto& m : rom::six_movement_names())
      if (std::find(motions.begin(), motions.end(), m) == motions.end()) motions.push_back(m);
  std::map<std::string, rom::MotionResult> out;
  for (const auto& m : motions) out.emplace(m, rom::simulate_motion(before.model, rom::builtin_motion(m), options.rom));
  return out;
}

/// One sweep per motion target: from the current ROM θp to the target, unless within it.
std::vector<TargetSweep> target_sweeps(const std::vector<Target>& targets,
                                       const std::map<std::string, rom::MotionResult>& rom_before,
                                       const ResectionOptions& options, std::vector<std::string>& messages) {
  std::vector<TargetSweep> sweeps;
  for (const auto& t : targets) {
    if (t.sphericity()) continue;
    const auto& r = rom_before.at(t.motion);
    const double limit = std::min(options.rom.search.limit_deg, rom::builtin_motion(t.motion).limit_deg);
    if (t.angle_deg > limit)
      throw InputError("--target", fmt::format("{}:{} is beyond the search limit of {}°", t.motion, t.angle_deg, limit));
    TargetSweep s;
    s.target = t;
    s.pathologic_deg = r.search.impinged ? r.search.rom_deg : limit;
    s.pathologic_step_deg = r.search.rom_deg_seed_steps;
    s.needs_resection = r.search.impinged && t.angle_deg > s.pathologic_deg;
    s.swept_to_deg = s.needs_resection ? t.angle_deg : s.pathologic_deg;
    if (!s.needs_resection)
      messages.push_back(fmt::format("{}: the target {:.2f}° is within the current ROM ({:.2f}°{}); "
                                     "no resection needed for it",
                                     t.motion, t.angle_deg, s.pathologic_deg,
                                     r.search.impinged ? "" : ", free up to the search limit"));
    sweeps.push_back(s);
  }
  return sweeps;
}

/// The depth limit along each sweep: the pelvis's deepest reach into the femur (plus the
/// margin) at 1° steps; where it passes the limit the sweep stops at the last angle within it
/// (bisected to 0.1°). This bounds the work too: an unreachable target is found in a second.
void apply_depth_limit(const Joint& before, const anatomy::HipFrames& frames, double margin_mm,
                       const ResectionOptions& options, std::vector<TargetSweep>& sweeps, ResectionPlan& plan) {
  collision::CollisionRequest rq;
  rq.touching_threshold_mm = options.rom.search.threshold_mm;
  rq.want_penetration_depth = true;
  for (auto& s : sweeps) {
    if (!s.needs_resection) continue;
    const auto motion = rom::builtin_motion(s.target.motion);
    auto depth_at = [&](double a) {
      const auto r = collision::collide(*before.pelvis, *before.femur, frames.pelvis_from_femur(motion.at(a)), rq);
      return r.penetrating ? r.penetration.depth_mm + margin_mm : (r.touching ? margin_mm : 0.0);
    };
    double last_ok = s.pathologic_deg;
    bool stopped = false;
    for (double a = s.pathologic_deg + 1.0;; a += 1.0) {
      const double at = std::min(a, s.target.angle_deg);
      const double d = depth_at(at);
      if (d > options.limits.max_depth_mm) {
        double lo = last_ok, hi = at;
        while (hi - lo > 0.1) {
          const double mid = 0.5 * (lo + hi);
          (depth_at(mid) > options.limits.max_depth_mm ? hi : lo) = mid;
        }
        last_ok = lo;
        s.needed_depth_mm = std::max(s.needed_depth_mm, d);
        stopped = true;
        break;
      }
      s.needed_depth_mm = std::max(s.needed_depth_mm, d);
      last_ok = at;
      if (at >= s.target.angle_deg) break;
    }
    if (!stopped) continue;
    s.swept_to_deg = last_ok;
    if (std::find(plan.stopped_by.begin(), plan.stopped_by.end(), "max-depth") == plan.stopped_by.end())
      plan.stopped_by.push_back("max-depth");
    plan.messages.push_back(fmt::format(
        "{}: the target {:.2f}° is not reachable within the depth limit of {:.1f} mm (the pelvis reaches {:.1f} mm "
        "into the femur); the resection stops at {:.2f}°",
        s.target.motion, s.target.angle_deg, options.limits.max_depth_mm, s.needed_depth_mm, last_ok));
    if (last_ok <= s.pathologic_deg + 1e-9) s.needs_resection = false;
  }
}

/// The limits as a cap on a solid: nothing deeper than the limit below the femur surface, and
/// (for the motion targets) nothing outside the clock range.
struct SolidLimits {
  const collision::Body* femur = nullptr;
  const SweptField* field = nullptr;  ///< the plan's field (F sampled), to skip needless distances
  double max_depth_mm = 0;
  std::optional<std::pair<double, double>> clock_range_deg;
  anatomy::ClockFrame clock;
  Eigen::Vector3d head_centre = Eigen::Vector3d::Zero();

  double cap(const Eigen::Vector3d& p, double solid, double femur_distance) const {
    double e = std::max(solid, -(femur_distance + max_depth_mm));
    if (clock_range_deg) {
      const Eigen::Vector3d v = p - head_centre;
      const double outside = clock_distance_deg(clock.clock_of(v), {*clock_range_deg});
      if (outside > 0) {
        const double r_perp = (v - v.dot(clock.axis) * clock.axis).norm();
        e = std::max(e, r_perp * std::sin(std::min(outside, 90.0) * M_PI / 180.0));
      }
    }
    return e;
  }
};

/// S = max(S, cap) voxel by voxel (F is stored with the field).
void cap_field(SweptField& field, const SolidLimits& limits) {
  constexpr int B = SweptField::kBlock;
  tbb::parallel_for(std::size_t{0}, field.blocks.size(), [&](std::size_t n) {
    auto& blk = field.blocks[n];
    for (int a = 0; a < B; ++a)
      for (int b = 0; b < B; ++b)
        for (int c = 0; c < B; ++c) {
          const std::size_t li = static_cast<std::size_t>((a * B + b) * B + c);
          if (!(blk.s[li] < 0)) continue;
          const Eigen::Vector3d p = Eigen::Vector3d(blk.origin[0] + a, blk.origin[1] + b, blk.origin[2] + c) * field.voxel_mm;
          const double capped = limits.cap(p, blk.s[li], blk.f[li]);
          blk.s[li] = static_cast<float>(std::clamp(capped, -field.band_mm, field.band_mm));
        }
  });
}

/// A solid field whose exact value is the capped minimum of its parts. The gradient is the
/// active part's (the part attaining the minimum, or the depth cap: −∇F), so that carving costs
/// one evaluation of each part per Newton step.
SolidField capped_union(std::vector<SolidField> parts, SolidLimits limits) {
  return [parts = std::move(parts), limits](const Eigen::Vector3d& p, Eigen::Vector3d* g) {
    double best = std::numeric_limits<double>::infinity();
    Eigen::Vector3d best_gradient = Eigen::Vector3d::UnitZ();
    for (const auto& part : parts) {
      Eigen::Vector3d pg;
      const double v = part(p, g ? &pg : nullptr);
      if (v < best) {
        best = v;
        best_gradient = pg;
      }
    }
    // The depth cap can only be active deeper than the limit below the surface: the plan's
    // field (F at the nearest voxel) tells cheaply where that cannot be.
    collision::Body::SignedDistance f;
    f.distance = 0;
    if (!limits.field || !(limits.field->f_at_point(p) >= -limits.max_depth_mm + 2 * limits.field->voxel_mm))
      f = limits.femur->signed_distance(p);
    const double depth_cap = -(f.distance + limits.max_depth_mm);
    if (depth_cap > best) {
      best = depth_cap;
      if (g) {
        Eigen::Vector3d grad_f = (p - f.closest) * (f.distance < 0 ? -1.0 : 1.0);
        best_gradient = grad_f.norm() > 1e-12 ? Eigen::Vector3d(-grad_f.normalized()) : best_gradient;
      }
    }
    const double value = limits.cap(p, best, f.distance);
    if (value > best && g) {
      // The clock cap is active: its gradient by central differences (an analytic function).
      constexpr double h = 0.02;
      Eigen::Vector3d d;
      for (int k = 0; k < 3; ++k) {
        Eigen::Vector3d e = Eigen::Vector3d::Zero();
        e[k] = h;
        d[k] = (limits.cap(p + e, -1e9, f.distance) - limits.cap(p - e, -1e9, f.distance)) / (2 * h);
      }
      if (d.norm() > 1e-12) best_gradient = d.normalized();
    }
    if (g) *g = best_gradient;
    return value;
  };
}

/// Whether the voxel grid of `field` marks p as near the resection (8 voxels around p).
std::function<bool(const Eigen::Vector3d&)> near_field(const SweptField& f) {
  return [&f](const Eigen::Vector3d& p) {
    const Eigen::Vector3d q = p / f.voxel_mm;
    const int i = static_cast<int>(std::floor(q.x())), j = static_cast<int>(std::floor(q.y())),
              k = static_cast<int>(std::floor(q.z()));
    for (int a = 0; a < 2; ++a)
      for (int b = 0; b < 2; ++b)
        for (int c = 0; c < 2; ++c)
          if (f.s_at(i + a, j + b, k + c) < f.band_mm * 0.999) return true;
    return false;
  };
}

}  // namespace

ResectionPlan plan_resection(const HipModel& hip, const std::vector<Target>& targets,
                             const ResectionOptions& options) {
  if (!hip.pelvis || !hip.femur) throw InputError(hip.source, "the planner needs both bones");
  if (targets.empty()) throw InputError("--target", "at least one target (e.g. ir90:14 or alpha:50) is needed");
  options.validate();

  ResectionPlan plan;
  plan.method = options.method;
  plan.options = options;
  const anatomy::HipFrames& frames = hip.frames;
  const mesh::TriangleMesh& femur = *hip.femur;
  // The sphericity goal: the smallest alpha asked for (a plain flag and value: GCC 12 warns
  // spuriously about an optional<double> read through fmt below).
  bool alpha_target = false;
  double alpha_deg = 0;
  for (const auto& t : targets) {
    if (!t.sphericity()) continue;
    alpha_deg = alpha_target ? std::min(alpha_deg, t.angle_deg) : t.angle_deg;
    alpha_target = true;
  }

  // Before: the current ROM of every motion involved.
  auto t0 = Clock::now();
  report_progress(options, "resect: range of motion before");
  auto before = make_joint(*hip.pelvis, nullptr, femur, frames, hip.articular);
  rom::check_neutral_pose(before->model, options.rom, hip.source);
  const auto rom_before = simulate_before(*before, targets, options);
  plan.time_rom_before_ms = ms_since(t0);
  plan.sweeps = target_sweeps(targets, rom_before, options, plan.messages);
  const double rom_margin = options.margin_mm + options.registration_margin_mm;
  apply_depth_limit(*before, frames, rom_margin, options, plan.sweeps, plan);
  // A target beyond the depth limit: by default no plan at all (the answer "not reachable" in
  // a second); with plan_within_limits the plan stops at the limit.
  const bool refused = !plan.stopped_by.empty() && !options.plan_within_limits;
  if (refused) {
    plan.reached = false;
    plan.messages.push_back("no resection planned: a target is not reachable within the limits (plan up to them with "
                            "--within-limits)");
    for (auto& s : plan.sweeps) s.needs_resection = false;
    alpha_target = false;
  }

  plan.neck = estimate_neck_axis(femur, frames.head_centre_mm, before->model.head_radius_mm, hip.source);
  plan.femur_volume_before_mm3 = mesh::signed_volume(femur);
  const bool any_motion =
      std::any_of(plan.sweeps.begin(), plan.sweeps.end(), [](const TargetSweep& s) { return s.needs_resection; });

  // The alpha angle per clock before: the sphericity goal's input and the plan's report.
  std::optional<AlphaProfile> alpha_before;
  try {
    alpha_before = measure_alpha_profile(femur, frames, std::nullopt, hip.source);
  } catch (const InputError& e) {
    if (alpha_target) throw;
    plan.messages.push_back(fmt::format("alpha angle not measured: {}", e.what()));
  }

  // The resection: the motion targets' field, the sphericity goal's, their union, capped.
  t0 = Clock::now();
  const Eigen::Vector3d fhc = frames.head_centre_mm;
  SolidLimits limits;
  limits.femur = before->femur.get();
  limits.max_depth_mm = options.limits.max_depth_mm;
  limits.clock_range_deg = options.limits.clock_range_deg;
  limits.head_centre = alpha_before ? alpha_before->frame.head_centre : fhc;
  limits.clock = alpha_before ? alpha_before->clock
                              : anatomy::ClockFrame::make(plan.neck.axis, frames.femur_from_femoral_frame.linear().col(2),
                                                          -anatomy::side_sign(frames.side) * frames.femur_from_femoral_frame.linear().col(1));
  std::optional<SweptPelvis> swept;
  std::optional<SweptField> field;
  std::optional<SeedResection> seed;
  std::vector<SolidField> solids;
  if (any_motion && options.method == Method::volume) {
    report_progress(options, "resect: swept volume of the motion targets");
    std::vector<std::vector<Eigen::Isometry3d>> sweeps;
    for (auto& s : plan.sweeps) {
      if (!s.needs_resection) continue;
      sweeps.push_back(sweep_poses(frames, rom::builtin_motion(s.target.motion), s.pathologic_deg, s.swept_to_deg,
                                   options.sweep_step_deg));
      s.poses = sweeps.back().size();
    }
    swept.emplace(*before->pelvis, std::move(sweeps), fhc, rom_margin);
    SweptVolumeOptions so;
    so.voxel_mm = options.voxel_mm;
    so.margin_mm = rom_margin;
    field = compute_swept_field(*before->femur, *swept, fhc, so);
    plan.sweep_queries_femur = field->evaluations_femur;
    plan.sweep_queries_pelvis = field->evaluations_pelvis;
    solids.push_back([&swept](const Eigen::Vector3d& p, Eigen::Vector3d* g) { return swept->exact(p, g); });
  } else if (any_motion) {
    report_progress(options, "resect: the seed method's point cloud and surface");
    std::vector<SeedSweep> seed_sweeps;
    std::vector<std::size_t> sweep_index;
    for (std::size_t si = 0; si < plan.sweeps.size(); ++si) {
      const auto& sw = plan.sweeps[si];
      if (!sw.needs_resection) continue;
      seed_sweeps.push_back({rom::builtin_motion(sw.target.motion),
                             rom_before.at(sw.target.motion).search.first_impinging_step_deg, sw.swept_to_deg});
      sweep_index.push_back(si);
    }
    SeedOptions so;
    so.step_deg = options.seed_step_deg;
    so.threshold_mm = options.rom.search.threshold_mm;
    so.smoothing_iterations = options.seed_smoothing_iterations;
    so.voxel_mm = options.voxel_mm;
    seed = seed_resection(*before->pelvis, *before->femur, frames, seed_sweeps, so);
    for (std::size_t k = 0; k < sweep_index.size(); ++k) plan.sweeps[sweep_index[k]].poses = seed->poses[k];
    if (seed->field) field = *seed->field;
    if (seed->solid) solids.push_back(seed->solid);
    plan.seed = seed->details;
  }
  if (field) cap_field(*field, limits);  // the depth limit always applies (validate() bounds it)
  std::optional<SphericityGoal> goal;
  if (alpha_target) {
    report_progress(options, fmt::format("resect: sphericity goal alpha {:.1f}°", alpha_deg));
    goal = make_sphericity_goal(*alpha_before, alpha_deg, options.limits.clock_range_deg);
    SphericityOutcome so;
    so.target_deg = alpha_deg;
    so.clock_ranges_deg = goal->clock_ranges_deg;
    so.before_max_deg = alpha_before->max_alpha_deg();
    plan.sphericity = so;
    if (goal->clock_ranges_deg.empty()) {
      plan.messages.push_back(fmt::format("alpha: every clock position is at or below {:.1f}° already; no resection "
                                          "needed for it", alpha_deg));
    } else {
      const double band = field ? field->band_mm : 3 * options.voxel_mm;
      const double voxel = field ? field->voxel_mm : options.voxel_mm;
      SweptField sf = sample_sphericity(*before->femur, *goal, voxel, band);
      cap_field(sf, limits);
      field = field ? unite_fields(*field, sf) : std::move(sf);
      solids.push_back([g = *goal](const Eigen::Vector3d& p, Eigen::Vector3d* gradient) {
        if (gradient) {
          constexpr double h = 0.02;
          for (int k = 0; k < 3; ++k) {
            Eigen::Vector3d e = Eigen::Vector3d::Zero();
            e[k] = h;
            (*gradient)[k] = (sphericity_solid(g, p + e) - sphericity_solid(g, p - e)) / (2 * h);
          }
          if (gradient->norm() > 1e-12) gradient->normalize();
        }
        return sphericity_solid(g, p);
      });
    }
  }
  if (field) {
    for (const auto& vr : label_regions(*field))
      plan.regions.push_back(describe_region(vr, mesh_field(*field, &vr), plan.neck, frames));
    plan.resection = mesh_field(*field);
  }
  for (const auto& r : plan.regions) plan.level_set_volume_mm3 += r.volume_mm3;
  plan.time_resection_ms = ms_since(t0);
  if ((any_motion || (goal && !goal->clock_ranges_deg.empty())) && plan.regions.empty())
    plan.messages.push_back("the plan found no bone to remove within the limits");

  // Femur minus the resection (the limits applied to the exact solid too).
  t0 = Clock::now();
  limits.field = field ? &*field : nullptr;
  if (!plan.regions.empty()) {
    report_progress(options, "resect: carving the femur");
    plan.femur_resected = carve(femur, capped_union(solids, limits), near_field(*field), options.carve, &plan.carve);
  } else {
    plan.femur_resected = femur;
  }
  // The figures of the resected mesh (metrics.hpp); the neck section is the smallest at or
  // beyond the head–neck junction, where a cam resection lies.
  std::vector<Eigen::Vector3d> centroids;
  for (const auto& r : plan.regions) centroids.push_back(r.centroid_mm);
  auto measure = [&](const mesh::TriangleMesh& after) -> std::optional<ResectionMetrics> {
    try {
      return measure_resection({&femur, &after, frames, centroids, hip.source});
    } catch (const InputError& e) {
      plan.messages.push_back(fmt::format("resection metrics not measured: {}", e.what()));
      return std::nullopt;
    }
  };
  plan.metrics = measure(plan.femur_resected);
  auto sections = [](const std::optional<ResectionMetrics>& m) {
    return m ? std::pair<double, double>{m->min_before.area_mm2.before, m->min_after.area_mm2.after}
             : std::pair<double, double>{std::nan(""), std::nan("")};
  };
  std::tie(plan.neck_area_before_mm2, plan.neck_area_after_mm2) = sections(plan.metrics);
  // The neck-section limit: the depth cap is lowered (bisection) until the section holds.
  // The limit holds when every plane at or beyond the junction keeps the area (mm²) and the
  // fraction of its own pre-operative area the surgeon asked for.
  const bool section_limit = options.limits.min_neck_section_mm2 || options.limits.min_neck_section_fraction;
  auto section_holds = [&](const std::optional<ResectionMetrics>& m) {
    if (!m) return false;
    for (const auto& plane : m->sections) {
      if (plane.distance_mm < m->junction_mm - 1e-9 || !std::isfinite(plane.area_mm2.before)) continue;
      const double after = plane.area_mm2.after;
      if (!(after >= options.limits.min_neck_section_mm2.value_or(0.0))) return false;
      if (!(after >= options.limits.min_neck_section_fraction.value_or(0.0) * plane.area_mm2.before)) return false;
    }
    return true;
  };
  const std::string min_section = fmt::format(
      "{}{}{}", options.limits.min_neck_section_mm2 ? fmt::format("{:.1f} mm²", *options.limits.min_neck_section_mm2) : "",
      options.limits.min_neck_section_mm2 && options.limits.min_neck_section_fraction ? " and " : "",
      options.limits.min_neck_section_fraction ? fmt::format("{:.1f} % of each section", 100 * *options.limits.min_neck_section_fraction) : "");
  if (!plan.regions.empty() && section_limit && plan.metrics && !section_holds(plan.metrics)) {
    double deepest = 0;
    for (const auto& r : plan.regions) deepest = std::max(deepest, r.max_depth_mm);
    double lo = 0, hi = std::min(deepest, options.limits.max_depth_mm);
    mesh::TriangleMesh best = femur;
    std::optional<ResectionMetrics> best_metrics = measure(femur);
    CarveReport best_report;
    for (int it = 0; it < 6 && hi - lo > 0.1; ++it) {
      const double depth = 0.5 * (lo + hi);
      report_progress(options, fmt::format("resect: neck section below the limit ({}); trying a depth limit of "
                                           "{:.2f} mm", min_section, depth));
      SolidLimits trial = limits;
      trial.max_depth_mm = depth;
      CarveReport rep;
      auto carved = carve(femur, capped_union(solids, trial), near_field(*field), options.carve, &rep);
      auto m = measure(carved);
      if (section_holds(m)) {
        lo = depth;
        best = std::move(carved);
        best_metrics = std::move(m);
        best_report = rep;
      } else {
        hi = depth;
      }
    }
    plan.femur_resected = std::move(best);
    plan.carve = best_report;
    plan.metrics = std::move(best_metrics);
    std::tie(plan.neck_area_before_mm2, plan.neck_area_after_mm2) = sections(plan.metrics);
    plan.stopped_by.push_back("min-neck-section");
    plan.reached = false;
    plan.messages.push_back(fmt::format("the neck section limit ({}) holds only with cuts at most {:.2f} mm "
                                        "deep (the regions listed are the unlimited plan's)",
                                        min_section, lo));
  }
  plan.femur_volume_after_mm3 = mesh::signed_volume(plan.femur_resected);
  plan.total_volume_mm3 = plan.femur_volume_before_mm3 - plan.femur_volume_after_mm3;
  plan.time_carve_ms = ms_since(t0);

  // The part removed only because of the registration margin: voxels of the motion field that
  // would be bone without it.
  if (swept && options.registration_margin_mm > 0) {
    const double m = options.registration_margin_mm;
    std::atomic<std::size_t> extra{0};
    constexpr int B = SweptField::kBlock;
    tbb::parallel_for(std::size_t{0}, field->blocks.size(), [&](std::size_t n) {
      const auto& blk = field->blocks[n];
      std::size_t k = 0;
      for (int a = 0; a < B; ++a)
        for (int b = 0; b < B; ++b)
          for (int c = 0; c < B; ++c) {
            const std::size_t li = static_cast<std::size_t>((a * B + b) * B + c);
            if (!(blk.s[li] < 0)) continue;
            const Eigen::Vector3d p = Eigen::Vector3d(blk.origin[0] + a, blk.origin[1] + b, blk.origin[2] + c) * field->voxel_mm;
            if (goal && limits.cap(p, sphericity_solid(*goal, p), blk.f[li]) < 0) continue;
            if (!(swept->value(p, -m - 1e-3, -m + 1e-3) < -m)) ++k;
          }
      extra.fetch_add(k, std::memory_order_relaxed);
    });
    plan.registration_volume_mm3 = static_cast<double>(extra.load()) * std::pow(field->voxel_mm, 3);
  }

  // Closed loop: the ROM again, with the resected femur.
  t0 = Clock::now();
  report_progress(options, "resect: range of motion after (closed loop)");
  std::unique_ptr<Joint> after_joint;
  const rom::JointModel* after_model = &before->model;
  if (!plan.regions.empty()) {
    after_joint = make_joint(*hip.pelvis, before->pelvis, plan.femur_resected, frames, hip.articular);
    after_model = &after_joint->model;
  }
  auto row_for = [&](const std::string& m, std::optional<double> target) {
    ClosedLoopRow row;
    row.motion = m;
    row.target_deg = target;
    const auto& b = rom_before.at(m);
    row.before_deg = b.search.rom_deg;
    row.before_impinged = b.search.impinged;
    const auto a = plan.regions.empty() ? b : rom::simulate_motion(*after_model, rom::builtin_motion(m), options.rom);
    row.after_deg = a.search.rom_deg;
    row.after_impinged = a.search.impinged;
    return row;
  };
  // One row per motion: a target's motion is not listed again among the six.
  std::set<std::string> done;
  for (const auto& t : targets) {
    if (!t.sphericity() && done.insert(t.motion).second) plan.closed_loop.push_back(row_for(t.motion, t.angle_deg));
  }
  if (options.closed_loop_all_six)
    for (const auto& m : rom::six_movement_names())
      if (done.insert(m).second) plan.closed_loop.push_back(row_for(m, std::nullopt));
  plan.time_rom_after_ms = ms_since(t0);

  // Alpha per clock before/after, both in the pre-operative head sphere and neck axis: removing
  // bone on one side of the neck would otherwise tilt the fitted axis and move every clock plane.
  if (alpha_before) {
    plan.alpha_clock_deg = alpha_before->clock_deg;
    plan.alpha_before_per_clock_deg = alpha_before->alpha_deg;
    plan.alpha_before_deg = alpha_before->max_alpha_deg();
    if (plan.regions.empty()) {
      plan.alpha_after_per_clock_deg = alpha_before->alpha_deg;
      plan.alpha_after_deg = plan.alpha_before_deg;
    } else {
      try {
        const AlphaProfile after = measure_alpha_profile(plan.femur_resected, frames, alpha_before->frame, hip.source,
                                                         alpha_before->threshold_mm);
        plan.alpha_after_per_clock_deg = after.alpha_deg;
        plan.alpha_after_deg = after.max_alpha_deg();
      } catch (const InputError& e) {
        plan.messages.push_back(fmt::format("alpha angle after not measured: {}", e.what()));
      }
    }
    if (!plan.regions.empty() && !plan.alpha_after_per_clock_deg.empty()) {
      // The alpha angle at the clock of the largest region (where the bone was removed).
      const double h = plan.regions.front().clock_hours;
      const std::size_t n = plan.alpha_clock_deg.size();
      const std::size_t i = static_cast<std::size_t>(std::lround(h * 30.0 / (360.0 / static_cast<double>(n)))) % n;
      plan.alpha_region_clock_h = plan.alpha_clock_deg[i] / 30.0;
      plan.alpha_region_before_deg = plan.alpha_before_per_clock_deg[i];
      plan.alpha_region_after_deg = plan.alpha_after_per_clock_deg[i];
    }
    for (auto* v : {&plan.alpha_before_deg, &plan.alpha_after_deg, &plan.alpha_region_before_deg, &plan.alpha_region_after_deg})
      if (*v && !std::isfinite(**v)) v->reset();
  }
  if (plan.sphericity) {
    plan.sphericity->after_max_deg = plan.alpha_after_deg;
    plan.sphericity->reached = plan.alpha_after_deg && *plan.alpha_after_deg <= plan.sphericity->target_deg + 2.0;
    if (!plan.sphericity->reached) {
      plan.reached = false;
      plan.messages.push_back(fmt::format("alpha: the resected femur's largest alpha angle is {}, above the target "
                                          "{:.1f}°",
                                          plan.alpha_after_deg ? fmt::format("{:.1f}°", *plan.alpha_after_deg) : "unmeasured",
                                          plan.sphericity->target_deg));
    }
  }
  for (const auto& row : plan.closed_loop)
    if (row.target_deg && !row.reached()) {
      plan.reached = false;
      plan.messages.push_back(fmt::format("{}: the resected femur reaches {:.2f}°, short of the target {:.2f}°",
                                          row.motion, row.after_deg, *row.target_deg));
    }
  if (!plan.reached && options.limits.clock_range_deg) plan.stopped_by.push_back("clock");
  return plan;
}

}  // namespace orthosim::resection
