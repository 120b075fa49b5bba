#include "orthosim/resection/resection.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <set>

#include <fmt/format.h>
#include <tbb/parallel_for.h>

#include "orthosim/anatomy/alpha_angle.hpp"
#include "orthosim/collision/collision.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/mesh/checks.hpp"
#include "orthosim/mesh/measures.hpp"
#include "orthosim/resection/seed_method.hpp"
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
  (void)rom::builtin_motion(t.motion, source);  // validates the name
  const std::string a = text.substr(colon + 1);
  std::size_t used = 0;
  try {
    t.angle_deg = std::stod(a, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != a.size() || !std::isfinite(t.angle_deg))
    throw InputError(source, "the angle of '" + text + "' is not a finite number of degrees");
  return t;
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

}  // namespace

ResectionPlan plan_resection(const HipModel& hip, const std::vector<Target>& targets,
                             const ResectionOptions& options) {
  if (!hip.pelvis || !hip.femur) throw InputError(hip.source, "the planner needs both bones");
  if (targets.empty()) throw InputError("--target", "at least one target (e.g. ir90:14) is needed");
  if (!(options.margin_mm >= 0) || !std::isfinite(options.margin_mm))
    throw InputError("--margin", fmt::format("must be a finite distance ≥ 0 mm, got {}", options.margin_mm));
  if (!(options.voxel_mm > 0) || !(options.voxel_mm <= 5))
    throw InputError("--voxel", fmt::format("must be in (0, 5] mm, got {}", options.voxel_mm));
  if (!(options.sweep_step_deg > 0) || !(options.sweep_step_deg <= 5))
    throw InputError("--step", fmt::format("must be in (0, 5] degrees, got {}", options.sweep_step_deg));

  ResectionPlan plan;
  plan.method = options.method;
  plan.options = options;
  const anatomy::HipFrames& frames = hip.frames;
  const mesh::TriangleMesh& femur = *hip.femur;

  // --- Before: the current ROM of every motion involved --------------------------------------
  auto t0 = Clock::now();
  auto before = make_joint(*hip.pelvis, nullptr, femur, frames, hip.articular);
  rom::check_neutral_pose(before->model, options.rom, hip.source);
  std::vector<std::string> motions;
  for (const auto& t : targets)
    if (std::find(motions.begin(), motions.end(), t.motion) == motions.end()) motions.push_back(t.motion);
  if (options.closed_loop_all_six)
    for (const auto& m : rom::six_movement_names())
      if (std::find(motions.begin(), motions.end(), m) == motions.end()) motions.push_back(m);
  std::map<std::string, rom::MotionResult> rom_before;
  for (const auto& m : motions) rom_before.emplace(m, rom::simulate_motion(before->model, rom::builtin_motion(m), options.rom));
  plan.time_rom_before_ms = ms_since(t0);

  for (const auto& t : targets) {
    const auto& r = rom_before.at(t.motion);
    const double limit = std::min(options.rom.search.limit_deg, rom::builtin_motion(t.motion).limit_deg);
    if (t.angle_deg > limit)
      throw InputError("--target", fmt::format("{}:{} is beyond the search limit of {}°", t.motion, t.angle_deg, limit));
    TargetSweep s;
    s.target = t;
    s.pathologic_deg = r.search.impinged ? r.search.rom_deg : limit;
    s.pathologic_step_deg = r.search.rom_deg_seed_steps;
    s.needs_resection = r.search.impinged && t.angle_deg > s.pathologic_deg;
    if (!s.needs_resection)
      plan.messages.push_back(fmt::format("{}: the target {:.2f}° is within the current ROM ({:.2f}°{}); "
                                          "no resection needed for it",
                                          t.motion, t.angle_deg, s.pathologic_deg,
                                          r.search.impinged ? "" : ", free up to the search limit"));
    plan.sweeps.push_back(s);
  }

  plan.neck = estimate_neck_axis(femur, frames.head_centre_mm, before->model.head_radius_mm, hip.source);
  plan.femur_volume_before_mm3 = mesh::signed_volume(femur);
  const bool any = std::any_of(plan.sweeps.begin(), plan.sweeps.end(), [](const TargetSweep& s) { return s.needs_resection; });

  // --- The resection ------------------------------------------------------------------------
  t0 = Clock::now();
  const Eigen::Vector3d fhc = frames.head_centre_mm;
  std::optional<SweptPelvis> swept;
  std::optional<SweptField> field;
  std::optional<SeedResection> seed;
  if (any && options.method == Method::volume) {
    std::vector<std::vector<Eigen::Isometry3d>> sweeps;
    for (auto& s : plan.sweeps) {
      if (!s.needs_resection) continue;
      sweeps.push_back(sweep_poses(frames, rom::builtin_motion(s.target.motion), s.pathologic_deg,
                                   s.target.angle_deg, options.sweep_step_deg));
      s.poses = sweeps.back().size();
    }
    swept.emplace(*before->pelvis, std::move(sweeps), fhc, options.margin_mm);
    SweptVolumeOptions so;
    so.voxel_mm = options.voxel_mm;
    so.margin_mm = options.margin_mm;
    field = compute_swept_field(*before->femur, *swept, fhc, so);
    plan.sweep_queries_femur = field->evaluations_femur;
    plan.sweep_queries_pelvis = field->evaluations_pelvis;
    for (const auto& vr : label_regions(*field))
      plan.regions.push_back(describe_region(vr, mesh_field(*field, &vr), plan.neck, frames));
    plan.resection = mesh_field(*field);
  } else if (any) {
    std::vector<SeedSweep> seed_sweeps;
    std::vector<std::size_t> sweep_index;
    for (std::size_t si = 0; si < plan.sweeps.size(); ++si) {
      const auto& sw = plan.sweeps[si];
      if (!sw.needs_resection) continue;
      seed_sweeps.push_back({rom::builtin_motion(sw.target.motion),
                             rom_before.at(sw.target.motion).search.first_impinging_step_deg, sw.target.angle_deg});
      sweep_index.push_back(si);
    }
    SeedOptions so;
    so.step_deg = options.seed_step_deg;
    so.threshold_mm = options.rom.search.threshold_mm;
    so.smoothing_iterations = options.seed_smoothing_iterations;
    so.voxel_mm = options.voxel_mm;
    seed = seed_resection(*before->pelvis, *before->femur, frames, seed_sweeps, so);
    for (std::size_t k = 0; k < sweep_index.size(); ++k) plan.sweeps[sweep_index[k]].poses = seed->poses[k];
    if (seed->field) {
      for (const auto& vr : label_regions(*seed->field))
        plan.regions.push_back(describe_region(vr, mesh_field(*seed->field, &vr), plan.neck, frames));
      plan.resection = mesh_field(*seed->field);
    }
    plan.seed = seed->details;
  }
  for (const auto& r : plan.regions) plan.total_volume_mm3 += r.volume_mm3;
  plan.time_resection_ms = ms_since(t0);
  if (any && plan.regions.empty())
    plan.messages.push_back("the sweep found no bone to remove (the motion is blocked by something the "
                            "femur does not reach within the sweep)");

  // --- Femur minus the resection --------------------------------------------------------------
  t0 = Clock::now();
  if (!plan.regions.empty()) {
    const SweptField& f = field ? *field : *seed->field;
    auto near = [&f](const Eigen::Vector3d& p) {
      const Eigen::Vector3d q = p / f.voxel_mm;
      // Any of the 8 voxels around p within the band of the resection field.
      const int i = static_cast<int>(std::floor(q.x())), j = static_cast<int>(std::floor(q.y())),
                k = static_cast<int>(std::floor(q.z()));
      for (int a = 0; a < 2; ++a)
        for (int b = 0; b < 2; ++b)
          for (int c = 0; c < 2; ++c)
            if (f.s_at(i + a, j + b, k + c) < f.band_mm * 0.999) return true;
      return false;
    };
    if (field) {
      SolidField solid = [&swept](const Eigen::Vector3d& p, Eigen::Vector3d* g) { return swept->exact(p, g); };
      plan.femur_resected = carve(femur, solid, near, options.carve, &plan.carve);
    } else if (seed->femur_resected) {
      plan.femur_resected = *seed->femur_resected;
    } else {
      plan.femur_resected = carve(femur, seed->solid, near, options.carve, &plan.carve);
    }
  } else {
    plan.femur_resected = femur;
  }
  plan.femur_volume_after_mm3 = mesh::signed_volume(plan.femur_resected);
  plan.time_carve_ms = ms_since(t0);

  // --- Closed loop: the ROM again, with the resected femur ----------------------------------
  t0 = Clock::now();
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
    if (done.insert(t.motion).second) plan.closed_loop.push_back(row_for(t.motion, t.angle_deg));
  }
  if (options.closed_loop_all_six)
    for (const auto& m : rom::six_movement_names())
      if (done.insert(m).second) plan.closed_loop.push_back(row_for(m, std::nullopt));
  plan.time_rom_after_ms = ms_since(t0);

  const Eigen::Vector3d femoral_superior = frames.femur_from_femoral_frame.linear().col(2);
  plan.neck_area_before_mm2 = minimum_neck_section(femur, plan.neck, femoral_superior).min_area_mm2;
  plan.neck_area_after_mm2 = plan.regions.empty() ? plan.neck_area_before_mm2
                                                  : minimum_neck_section(plan.femur_resected, plan.neck, femoral_superior).min_area_mm2;
  // Alpha angle before/after (Nötzli, §2.2), both in the pre-operative head sphere and neck axis:
  // the resection should bring the cam's maximum down.
  // A femur whose head or neck the measurement cannot find leaves it unreported, with a note.
  {
    const Eigen::Matrix3d axes = frames.femur_from_femoral_frame.linear();
    const Eigen::Vector3d superior = axes.col(2);
    const Eigen::Vector3d anterior = -anatomy::side_sign(frames.side) * axes.col(1);
    std::optional<anatomy::AlphaAngleOptions::Frame> reference;  // the pre-operative head and neck
    auto alpha = [&](const mesh::TriangleMesh& m, const char* which,
                     std::optional<double> clock_h = std::nullopt) -> std::optional<double> {
      anatomy::AlphaAngleOptions ao;
      ao.source = hip.source;
      ao.frame = reference;
      try {
        const auto r = anatomy::measure_alpha_angle(m, frames.head_centre_mm, superior, anterior, ao, clock_h);
        if (!reference) reference = anatomy::AlphaAngleOptions::Frame{r.head_centre, r.head_radius, r.neck_axis};
        if (std::isfinite(r.max_alpha_deg)) return r.max_alpha_deg;
        plan.messages.push_back(fmt::format("alpha angle {}: the contour never exceeds the head radius", which));
      } catch (const InputError& e) {
        plan.messages.push_back(fmt::format("alpha angle {} not measured: {}", which, e.what()));
      }
      return std::nullopt;
    };
    plan.alpha_before_deg = alpha(femur, "before");
    plan.alpha_after_deg = plan.regions.empty() ? plan.alpha_before_deg : alpha(plan.femur_resected, "after");
    if (!plan.regions.empty() && reference) {
      const double h = plan.regions.front().clock_hours;
      plan.alpha_region_clock_h = h;
      plan.alpha_region_before_deg = alpha(femur, "before at the resection", h);
      plan.alpha_region_after_deg = alpha(plan.femur_resected, "after at the resection", h);
    }
  }
  for (const auto& row : plan.closed_loop)
    if (row.target_deg && !row.reached())
      plan.messages.push_back(fmt::format("{}: the resected femur reaches {:.2f}°, short of the target {:.2f}°",
                                          row.motion, row.after_deg, *row.target_deg));
  return plan;
}

}  // namespace orthosim::resection
