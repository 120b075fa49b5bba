#pragma once
// Resection planning (§5.2 end, §5.3, Figs. 5-14 to 5-17; issue 6): which bone to remove from the
// femur so that a motion reaches the angle the surgeon wants to restore, verified by running the
// ROM simulation again on the resected femur (closed loop).
//
// Methods:
//  - volume (default): the femur ∩ pelvis swept over θ ∈ [θp, θt] in ≤ 0.25° steps plus a safety
//    margin, as a level set (swept_volume.hpp); regions labelled; femur carved (carve.hpp).
//  - seed: the dissertation's — collision points at 1° increments from θp to θt in femur
//    coordinates, each also moved back along the motion to the pathologic angle to close the
//    cone's hollow bottom (Fig. 5-15), a ball-pivoting surface (Open3D) smoothed (Fig. 5-17);
//    its enclosed volume (generalised winding number, so holes of the ball-pivoting surface do
//    not leak) is what is removed.
//  - sphericity (`alpha:ANGLE`, sphericity.hpp): the bone outside the head's best-fit sphere and
//    its tangent cone over the clock range where the alpha angle exceeds the target; combined
//    with motion targets it is united with their volume.
// θp is the current ROM of the motion (the last free angle of the refined search); a target at
// or below it needs no resection (empty result, volume 0, a message).
// A surgeon's limits bound every plan (ResectionLimits): the depth below the original surface,
// a clock range, a minimum neck section. A plan that meets a limit is cut back to it and says
// which limit stopped it; a target not reached is `reached == false`, never a silent success.
#include <functional>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Geometry>

#include "orthosim/anatomy/frames.hpp"
#include "orthosim/mesh/triangle_mesh.hpp"
#include "orthosim/resection/carve.hpp"
#include "orthosim/resection/metrics.hpp"
#include "orthosim/resection/neck.hpp"
#include "orthosim/resection/seed_method.hpp"
#include "orthosim/rom/articular.hpp"
#include "orthosim/rom/joint.hpp"

namespace orthosim::resection {

enum class Method { volume, seed };
Method parse_method(const std::string& text, const std::string& source = "--method");
std::string to_string(Method method);

/// A motion and the angle to restore, "ir90:14"; or the alpha angle to restore, "alpha:50".
struct Target {
  std::string motion;  ///< a built-in motion, or "alpha" (the sphericity goal)
  double angle_deg = 0;
  bool sphericity() const { return motion == "alpha"; }
};
/// Parses "name:angle" (a built-in motion and a finite angle, or "alpha" and 30–90°).
/// InputError(source) otherwise.
Target parse_target(const std::string& text, const std::string& source = "--target");

/// The limits a surgeon sets. A plan reaching one is cut back to it (ResectionPlan::stopped_by).
struct ResectionLimits {
  /// Deepest cut below the original femur surface (mm). A cam lesion is 2–5 mm high; resections
  /// beyond about 30 % of the neck's diameter weaken the neck (Mardones et al. 2005).
  double max_depth_mm = 8.0;
  /// Clock range (degrees, 0 = 12:00, 90 = 3:00, [from, to] clockwise; `to` may exceed 360)
  /// about the neck axis outside which nothing is removed. Unset: the whole clock.
  std::optional<std::pair<double, double>> clock_range_deg;
  /// Smallest neck cross-section left (mm²), and as a fraction of the pre-operative one; the
  /// larger of the two applies. Unset: no limit.
  std::optional<double> min_neck_section_mm2;
  std::optional<double> min_neck_section_fraction;
};

/// Parses a clock range "11:00-3:30" (hours:minutes, clockwise from the first to the second).
std::pair<double, double> parse_clock_range(const std::string& text, const std::string& source = "--clock");

struct ResectionOptions {
  Method method = Method::volume;
  double margin_mm = 0.5;      ///< safety margin around the pelvis (volume method)
  double voxel_mm = 0.25;      ///< level-set voxel (volume method; the seed closure uses ≥ 0.4)
  double sweep_step_deg = 0.25;  ///< angular step of the volume sweep (upper bound)
  double seed_step_deg = 1.0;    ///< the dissertation's increment (seed method)
  int seed_smoothing_iterations = 10;  ///< Taubin smoothing of the ball-pivoting surface
  CarveOptions carve;
  rom::RomOptions rom;         ///< the ROM search used before and after (closed loop)
  bool closed_loop_all_six = true;  ///< also re-simulate the six §5.2 movements
  ResectionLimits limits;
  /// A target the limits cannot reach: false (default) plans nothing and says so at once;
  /// true plans up to the limit.
  bool plan_within_limits = false;
  /// Added to margin_mm for the motion targets: the registration's uncertainty at the head–neck
  /// junction (a study's TRE p95, chapter 4), so that the cut holds where the robot really is.
  double registration_margin_mm = 0;
  std::string registration_source;  ///< where that margin came from (reported)
  /// Progress lines of a long plan (stages, the neck-section search); none when empty.
  std::function<void(const std::string&)> progress;

  /// InputError naming the field (e.g. "ResectionOptions::voxel_mm") for a value out of range.
  void validate() const;
};

struct Region {
  double volume_mm3 = 0;
  double max_depth_mm = 0;
  double clock_hours = 12;
  std::string clock;
  Eigen::Vector3d centroid_mm = Eigen::Vector3d::Zero();  ///< femur coordinates
  Eigen::AlignedBox3d bbox;                                ///< femur coordinates
  std::size_t voxels = 0;
  mesh::TriangleMesh mesh;  ///< watertight, outward
};

struct TargetSweep {
  Target target;
  double pathologic_deg = 0;  ///< current ROM of the motion (refined)
  double pathologic_step_deg = 0;  ///< the dissertation's ROM (1° steps)
  bool needs_resection = false;
  std::size_t poses = 0;
  /// The angle the sweep really goes to: the target, or less when the depth limit stopped it.
  double swept_to_deg = 0;
  /// Deepest reach of the pelvis into the femur over the sweep plus the margin (mm): the cut's
  /// depth the target needs.
  double needed_depth_mm = 0;
};

struct ClosedLoopRow {
  std::string motion;
  std::optional<double> target_deg;  ///< set for the target motions
  double before_deg = 0;
  double after_deg = 0;
  bool before_impinged = true;  ///< false: free up to the search limit
  bool after_impinged = true;
  bool reached() const { return !target_deg || after_deg >= *target_deg - 0.5; }
};

/// The sphericity goal's outcome: alpha per clock before and after, in the pre-operative sphere.
struct SphericityOutcome {
  double target_deg = 0;
  std::vector<std::pair<double, double>> clock_ranges_deg;  ///< where the goal cut (may be empty)
  std::optional<double> before_max_deg, after_max_deg;
  bool reached = false;  ///< after_max ≤ target + 2° (the measurement's resolution at a cut)
};

struct ResectionPlan {
  Method method = Method::volume;
  ResectionOptions options;
  std::vector<TargetSweep> sweeps;
  std::vector<std::string> messages;
  /// Every target reached (motions within 0.5°, alpha within 2°) within the limits.
  bool reached = true;
  /// The limits that cut the plan back: "max-depth", "clock", "min-neck-section".
  std::vector<std::string> stopped_by;
  /// The removed volume: the femur's mesh volume before − after (what the surgeon removes).
  double total_volume_mm3 = 0;
  double level_set_volume_mm3 = 0;  ///< the regions' meshes together (≈ total; a check)
  /// Of the total, the part removed only because of the registration margin (voxel count of
  /// the motion targets' field; 0 without a registration margin).
  double registration_volume_mm3 = 0;
  std::optional<SphericityOutcome> sphericity;
  /// The alpha angle per clock before and after (pre-operative sphere; 48 positions), empty
  /// when the head or neck could not be measured.
  std::vector<double> alpha_clock_deg, alpha_before_per_clock_deg, alpha_after_per_clock_deg;
  std::vector<Region> regions;
  mesh::TriangleMesh resection;       ///< all regions (empty when nothing is removed)
  mesh::TriangleMesh femur_resected;  ///< the femur carved (the input femur when empty)
  CarveReport carve;
  std::vector<ClosedLoopRow> closed_loop;  ///< targets first, then the six movements
  NeckAxis neck;
  /// The smallest neck section at or beyond the head–neck junction (metrics.hpp), before/after.
  double neck_area_before_mm2 = 0, neck_area_after_mm2 = 0;
  /// Figures measured on the resected mesh against the original (unset when the head or neck
  /// could not be measured: a message says why).
  std::optional<ResectionMetrics> metrics;
  std::optional<double> alpha_before_deg, alpha_after_deg;  ///< maximum over the clock (Nötzli)
  /// The alpha angle at the clock of the largest region (where the bone was removed), before and
  /// after; unset without a region.
  std::optional<double> alpha_region_clock_h, alpha_region_before_deg, alpha_region_after_deg;
  std::optional<SeedDetails> seed;
  double femur_volume_before_mm3 = 0, femur_volume_after_mm3 = 0;
  double time_rom_before_ms = 0, time_resection_ms = 0, time_carve_ms = 0, time_rom_after_ms = 0;
  double sweep_queries_femur = 0, sweep_queries_pelvis = 0;
};

/// The hip as the planner needs it: both bones in their own coordinates and the frames.
struct HipModel {
  const mesh::TriangleMesh* pelvis = nullptr;
  const mesh::TriangleMesh* femur = nullptr;
  anatomy::HipFrames frames;
  std::string source = "hip";  ///< names the inputs in errors
  /// The head's and the socket's articular surfaces (rom/articular.hpp): the ROM before and
  /// after ends at the first extra-articular contact, as `orthosim rom` does. nullptr: every
  /// contact counts.
  std::shared_ptr<const rom::ArticularSurfaces> articular;
};

/// Plans the resection for all targets at once (the union of their volumes) and verifies it by
/// the closed loop. InputError for unknown motions, a target beyond the search limit, bones
/// touching at neutral. A target at or below the current ROM contributes nothing (message).
ResectionPlan plan_resection(const HipModel& hip, const std::vector<Target>& targets,
                             const ResectionOptions& options = {});

/// The poses pelvis_from_femur of a sweep from `from_deg` to `to_deg` along `motion` in equal
/// steps no larger than `max_step_deg` (both ends included).
std::vector<Eigen::Isometry3d> sweep_poses(const anatomy::HipFrames& frames, const rom::Motion& motion,
                                           double from_deg, double to_deg, double max_step_deg);

}  // namespace orthosim::resection
