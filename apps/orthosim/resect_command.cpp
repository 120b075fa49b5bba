// `orthosim resect`: the bone to remove so that a motion reaches the angle to restore (§5.2 end,
// Figs. 5-14 to 5-17), verified by re-running the ROM on the resected femur (closed loop).
#include <chrono>
#include <cmath>
#include <iostream>
#include <limits>
#include <memory>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "command.hpp"
#include "json_values.hpp"
#include "hip_options.hpp"
#include "orthosim/anatomy/frames.hpp"
#include "orthosim/anatomy/landmarks.hpp"
#include "orthosim/core/atomic_file.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/core/json_input.hpp"
#include "orthosim/core/parse_number.hpp"
#include "orthosim/core/provenance.hpp"
#include "orthosim/mesh/checks.hpp"
#include "orthosim/mesh/io.hpp"
#include "orthosim/resection/resection.hpp"
#include "orthosim/rom/articular.hpp"
#include "orthosim/rom/hip_setup.hpp"
#include "orthosim/rom/joint.hpp"

namespace orthosim::cli {
namespace {

struct ResectArgs {
  std::string pelvis, femur, landmarks, units = "mm", out, method = "volume", mode = "exact";
  HipFrameArgs frame;
  std::vector<std::string> targets;
  double margin = 0.5, voxel = 0.25, step = 0.25, threshold = 0.1;
  double max_depth = 8.0;
  std::string clock, min_neck_section, margin_from;
  bool quiet = false;
  bool within_limits = false;
};

/// The registration's uncertainty at the head–neck junction from `orthosim register simulate`'s
/// JSON or a `register study`'s study.json (FILE#EXPERIMENT when it holds several): the largest
/// TRE p95 among the junction targets (all targets when none is named for the junction).
struct RegistrationMargin {
  double margin_mm = 0;
  std::string description;
};

RegistrationMargin registration_margin_from(const std::string& spec) {
  const auto hash = spec.rfind('#');
  const std::string path = hash == std::string::npos ? spec : spec.substr(0, hash);
  const std::string experiment = hash == std::string::npos ? "" : spec.substr(hash + 1);
  const nlohmann::json doc = parse_json_input(read_file(path), path);
  const std::string schema = doc.is_object() ? doc.value("schema", "") : "";
  const nlohmann::json* results = nullptr;
  std::string which;
  if (schema.rfind("orthosim.register_simulate/", 0) == 0) {
    results = &doc;
    which = "register simulate";
  } else if (schema.rfind("orthosim.register_study/", 0) == 0 && doc.contains("experiments") && doc["experiments"].is_array()) {
    const auto& list = doc["experiments"];
    std::string names;
    for (const auto& e : list) {
      const std::string n = e.value("name", "");
      names += (names.empty() ? "" : ", ") + n;
      if ((experiment.empty() && list.size() == 1) || n == experiment) results = &e;
    }
    if (!results)
      throw InputError(path, experiment.empty() ? "holds " + std::to_string(list.size()) +
                                                      " experiments; name one as FILE#NAME (" + names + ")"
                                                : "has no experiment '" + experiment + "' (" + names + ")");
    which = "study experiment " + (*results).value("name", "");
  } else {
    throw InputError(path, "is not the JSON of `orthosim register simulate` or `register study` (schema '" + schema + "')");
  }
  if (!results->contains("tre_by_target_mm") || !(*results)["tre_by_target_mm"].is_array() ||
      (*results)["tre_by_target_mm"].empty())
    throw InputError(path, "has no TRE per target (tre_by_target_mm)");
  const bool default_targets = doc.contains("targets") && doc["targets"].is_object() &&
                               doc["targets"].value("source", "").rfind("default: the head-neck junction", 0) == 0;
  auto lower = [](std::string t) {
    for (auto& c : t) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return t;
  };
  double junction = -1, any = -1;
  std::vector<std::string> used;
  for (const auto& t : (*results)["tre_by_target_mm"]) {
    if (!t.is_object() || !t.contains("p95") || !t["p95"].is_number())
      throw InputError(path, "a target of tre_by_target_mm has no numeric p95");
    const double p95 = t["p95"].get<double>();
    if (!(p95 >= 0) || !std::isfinite(p95)) throw InputError(path, "a TRE p95 is not a finite distance ≥ 0");
    const std::string name = t.value("name", "");
    any = std::max(any, p95);
    if (default_targets || lower(name).find("junction") != std::string::npos) {
      junction = std::max(junction, p95);
      used.push_back(name);
    }
  }
  RegistrationMargin m;
  m.margin_mm = junction >= 0 ? junction : any;
  m.description = fmt::format("TRE p95 {:.3f} mm at {} ({}, {})", m.margin_mm,
                              junction >= 0 ? "the head-neck junction" : "the largest of all targets (none is named for "
                                                                        "the junction)",
                              which, path);
  return m;
}

/// The library names the field it rejects; the user gave a flag.
[[noreturn]] void rethrow_as_flag(const InputError& e) {
  static const std::pair<const char*, const char*> kFlags[] = {
      {"ResectionOptions::margin_mm", "--margin"},           {"ResectionOptions::voxel_mm", "--voxel"},
      {"ResectionOptions::sweep_step_deg", "--step"},        {"ResectionLimits::max_depth_mm", "--max-depth"},
      {"ResectionLimits::min_neck_section_mm2", "--min-neck-section"},
      {"ResectionLimits::min_neck_section_fraction", "--min-neck-section"},
      {"ResectionOptions::registration_margin_mm", "--margin-from"}};
  const std::string what = e.what();
  for (const auto& [field, flag] : kFlags) {
    const std::string prefix = std::string(field) + ": ";
    if (what.rfind(prefix, 0) == 0) throw InputError(flag, what.substr(prefix.size()));
  }
  throw e;
}

nlohmann::json box_json(const Eigen::AlignedBox3d& b) {
  return {{"min", {b.min().x(), b.min().y(), b.min().z()}}, {"max", {b.max().x(), b.max().y(), b.max().z()}}};
}
nlohmann::json vec_json(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }
nlohmann::json opt_json(const std::optional<double>& v) { return v ? nlohmann::json(*v) : nlohmann::json(nullptr); }

/// Regions below half a cubic millimetre are slivers of the level set, not bone a surgeon would
/// remove: they are counted in one line, not listed (their volume stays in the total).
struct ListedRegions {
  static constexpr double kSliverMm3 = 0.5;
  std::vector<std::size_t> listed;  ///< indices into plan.regions, written as region_1.stl …
  std::size_t sliver_count = 0;
  double sliver_volume = 0;
};

ListedRegions list_regions(const resection::ResectionPlan& plan) {
  ListedRegions out;
  for (std::size_t i = 0; i < plan.regions.size(); ++i) {
    if (plan.regions[i].volume_mm3 >= ListedRegions::kSliverMm3) {
      out.listed.push_back(i);
    } else {
      ++out.sliver_count;
      out.sliver_volume += plan.regions[i].volume_mm3;
    }
  }
  return out;
}

/// The planner's options from the flags (InputError naming the flag for a bad value).
resection::ResectionOptions resection_options(const ResectArgs& a, std::optional<RegistrationMargin>& registration) {
  resection::ResectionOptions o;
  o.method = resection::parse_method(a.method);
  o.margin_mm = a.margin;
  o.voxel_mm = a.voxel;
  o.sweep_step_deg = a.step;
  o.limits.max_depth_mm = a.max_depth;
  o.plan_within_limits = a.within_limits;
  if (!a.clock.empty()) o.limits.clock_range_deg = resection::parse_clock_range(a.clock, "--clock");
  if (!a.min_neck_section.empty()) {
    const bool percent = a.min_neck_section.back() == '%';
    const std::string number = percent ? a.min_neck_section.substr(0, a.min_neck_section.size() - 1) : a.min_neck_section;
    const auto value = parse_double(number);
    const double v = value.value_or(-1.0);
    if (!value || v < 0 || (percent && v >= 100))
      throw InputError("--min-neck-section", "expected mm² (e.g. 600) or a percentage of the pre-operative section "
                                             "(e.g. 80%), got '" + a.min_neck_section + "'");
    if (percent) o.limits.min_neck_section_fraction = v / 100.0;
    else o.limits.min_neck_section_mm2 = v;
  }
  if (!a.margin_from.empty()) {
    registration = registration_margin_from(a.margin_from);
    o.registration_margin_mm = registration->margin_mm;
    o.registration_source = registration->description;
  }
  if (!a.quiet) o.progress = [](const std::string& line) { std::cerr << "orthosim: " << line << "\n"; };
  try {
    o.validate();
  } catch (const InputError& e) {
    rethrow_as_flag(e);
  }
  if (!(a.threshold >= 0) || !std::isfinite(a.threshold)) throw InputError("--threshold", "must be ≥ 0 mm");
  o.rom.search.threshold_mm = a.threshold;
  if (a.mode == "exact") o.rom.mode = collision::NarrowPhase::exact;
  else if (a.mode == "seed") o.rom.mode = collision::NarrowPhase::seed;
  else throw InputError("--mode", "unknown mode '" + a.mode + "' (expected exact or seed)");
  return o;
}

/// The hip as the planner needs it, with the frames' warnings and notes on stderr.
struct LoadedResectHip {
  rom::LoadedHip loaded;
  resection::HipModel hip;
};

std::unique_ptr<LoadedResectHip> load_resect_hip(const ResectArgs& a) {
  auto h = std::make_unique<LoadedResectHip>();
  h->loaded = rom::load_hip({a.pelvis, a.femur, a.landmarks, parse_length_unit(a.units)});
  for (const auto& n : h->loaded.notes) std::cerr << "orthosim: note: " << n << "\n";
  const mesh::TriangleMesh& pelvis = h->loaded.pelvis;
  const mesh::TriangleMesh& femur = h->loaded.femur;
  rom::require_closed_bone(pelvis, a.pelvis);
  rom::require_closed_bone(femur, a.femur);
  resection::HipModel& hip = h->hip;
  hip.pelvis = &pelvis;
  hip.femur = &femur;
  hip.frames = anatomy::build_hip_frames(h->loaded.landmarks, hip_frame_options(a.frame), &pelvis, &femur);
  hip.source = a.pelvis + " + " + a.femur;
  const rom::ArticularSearch articular = rom::find_articular_surfaces(pelvis, femur, hip.frames, a.pelvis);
  hip.articular = articular.surfaces;
  if (!articular.surfaces) {
    hip.frames.warnings.push_back("articular surfaces not found (" + articular.why_not +
                                  "): every contact counts as impingement, head-socket contacts included");
  }
  for (const auto& w : hip.frames.warnings) std::cerr << "orthosim: warning: " << w << "\n";
  for (const auto& n : hip.frames.notes) std::cerr << "orthosim: note: " << n << "\n";
  return h;
}

/// resection.json (schema orthosim.resection/1; keys in docs/resection.md).
nlohmann::json resection_document(const ResectArgs& a, const resection::ResectionOptions& o,
                                  const resection::HipModel& hip, const resection::ResectionPlan& plan,
                                  const std::optional<RegistrationMargin>& registration, const ListedRegions& regions,
                                  double total_ms) {
  const auto& listed = regions.listed;
  const std::size_t sliver_count = regions.sliver_count;
  const double sliver_volume = regions.sliver_volume;
  constexpr double kSliverMm3 = ListedRegions::kSliverMm3;
  nlohmann::json doc = make_output_document("orthosim.resection/1");
  doc["inputs"] = {{"pelvis", describe_input(a.pelvis)},
                   {"femur", describe_input(a.femur)},
                   {"landmarks", describe_input(a.landmarks)}};
  doc["seed"] = nullptr;  // deterministic: no randomness
  doc["parameters"] = {{"method", a.method},       {"margin_mm", a.margin},
                       {"voxel_mm", a.voxel},      {"sweep_step_deg", a.step},
                       {"seed_step_deg", o.seed_step_deg},
                       {"threshold_mm", a.threshold}, {"mode", a.mode},
                       {"targets", a.targets},     {"side", anatomy::to_string(hip.frames.side)}, {"units", a.units},
                       {"carve_max_edge_mm", o.carve.max_edge_mm}};
  doc["parameters"]["limits"] = {
      {"max_depth_mm", o.limits.max_depth_mm},
      {"clock", a.clock.empty() ? nlohmann::json(nullptr) : nlohmann::json(a.clock)},
      {"min_neck_section_mm2", opt_json(o.limits.min_neck_section_mm2)},
      {"min_neck_section_fraction", opt_json(o.limits.min_neck_section_fraction)}};
  doc["method"] = a.method;
  doc["reached"] = plan.reached;
  doc["stopped_by"] = plan.stopped_by;
  // The removed volume is the femur's volume before less after (mesh volumes); the regions'
  // level-set meshes add up to nearly the same (a check on the carve).
  doc["total_volume_mm3"] = plan.total_volume_mm3;
  doc["level_set_volume_mm3"] = plan.level_set_volume_mm3;
  doc["registration_margin"] =
      registration ? nlohmann::json{{"margin_mm", registration->margin_mm},
                                    {"source", registration->description},
                                    {"volume_mm3", plan.registration_volume_mm3},
                                    {"note", "the part of the motion targets' resection removed only because of the "
                                             "registration margin (voxel count)"}}
                   : nlohmann::json(nullptr);
  if (plan.sphericity) {
    const auto& sp = *plan.sphericity;
    nlohmann::json ranges = nlohmann::json::array();
    for (const auto& [from, to] : sp.clock_ranges_deg)
      ranges.push_back({{"from", rom::clock_text(from / 30.0)}, {"to", rom::clock_text(std::fmod(to, 360.0) / 30.0)},
                        {"from_deg", from}, {"to_deg", to}});
    doc["sphericity"] = {{"target_deg", sp.target_deg}, {"clock_ranges", ranges},
                         {"before_max_deg", opt_json(sp.before_max_deg)}, {"after_max_deg", opt_json(sp.after_max_deg)},
                         {"reached", sp.reached}};
  }
  {
    nlohmann::json per_clock = nlohmann::json::array();
    for (std::size_t i = 0; i < plan.alpha_clock_deg.size(); ++i) {
      auto value = [&](const std::vector<double>& v) {
        return i < v.size() && std::isfinite(v[i]) ? nlohmann::json(v[i]) : nlohmann::json(nullptr);
      };
      per_clock.push_back({{"clock", rom::clock_text(plan.alpha_clock_deg[i] / 30.0)},
                           {"clock_deg", plan.alpha_clock_deg[i]},
                           {"before_deg", value(plan.alpha_before_per_clock_deg)},
                           {"after_deg", value(plan.alpha_after_per_clock_deg)}});
    }
    doc["alpha_per_clock"] = per_clock;
  }
  doc["messages"] = plan.messages;
  doc["targets"] = nlohmann::json::array();
  for (const auto& s : plan.sweeps)
    doc["targets"].push_back({{"motion", s.target.motion}, {"target_deg", s.target.angle_deg},
                              {"pathologic_deg", s.pathologic_deg},
                              {"pathologic_deg_seed_steps", s.pathologic_step_deg},
                              {"needs_resection", s.needs_resection}, {"poses", s.poses},
                              {"swept_to_deg", s.swept_to_deg}, {"needed_depth_mm", s.needed_depth_mm}});
  doc["regions"] = nlohmann::json::array();
  for (std::size_t k = 0; k < listed.size(); ++k) {
    const std::size_t i = listed[k];
    const auto& r = plan.regions[i];
    doc["regions"].push_back({{"file", fmt::format("region_{}.stl", k + 1)},
                              {"volume_mm3", r.volume_mm3},
                              {"max_depth_mm", r.max_depth_mm},
                              {"clock", r.clock},
                              {"clock_hours", r.clock_hours},
                              {"centroid_mm", vec_json(r.centroid_mm)},
                              {"bbox_mm", box_json(r.bbox)},
                              {"voxels", r.voxels},
                              {"watertight", mesh::check_mesh(r.mesh).watertight()}});
  }
  doc["slivers"] = {{"count", sliver_count}, {"volume_mm3", sliver_volume}, {"below_mm3", kSliverMm3}};
  doc["closed_loop"] = nlohmann::json::array();
  for (const auto& row : plan.closed_loop)
    doc["closed_loop"].push_back({{"motion", row.motion},
                                  {"target_deg", opt_json(row.target_deg)},
                                  {"before_deg", row.before_deg},
                                  {"after_deg", row.after_deg},
                                  {"before_impinged", row.before_impinged},
                                  {"after_impinged", row.after_impinged},
                                  {"reached", row.target_deg ? nlohmann::json(row.reached()) : nlohmann::json(nullptr)}});
  doc["neck_area_mm2"] = {{"before", finite_or_null(plan.neck_area_before_mm2)},
                          {"after", finite_or_null(plan.neck_area_after_mm2)},
                          {"note", "the smallest section at or beyond the head-neck junction"}};
  doc["metrics"] = plan.metrics ? resection::metrics_to_json(*plan.metrics) : nlohmann::json(nullptr);
  doc["neck_axis"] = {{"head_centre_mm", vec_json(plan.neck.head_centre)}, {"axis", vec_json(plan.neck.axis)},
                      {"head_radius_mm", plan.neck.head_radius_mm}};
  doc["alpha_deg"] = {{"before", opt_json(plan.alpha_before_deg)}, {"after", opt_json(plan.alpha_after_deg)}};
  if (plan.alpha_region_clock_h)
    doc["alpha_at_resection_deg"] = {{"clock", rom::clock_text(*plan.alpha_region_clock_h)},
                                     {"before", opt_json(plan.alpha_region_before_deg)},
                                     {"after", opt_json(plan.alpha_region_after_deg)}};
  doc["femur_volume_mm3"] = {{"before", plan.femur_volume_before_mm3}, {"after", plan.femur_volume_after_mm3}};
  doc["carve"] = {{"refined_splits", plan.carve.refined_splits}, {"moved_vertices", plan.carve.moved_vertices},
                  {"flipped_triangles", plan.carve.flipped_triangles}, {"max_residual_mm", plan.carve.max_residual_mm}};
  if (plan.seed) {
    const auto& s = *plan.seed;
    doc["seed_method"] = {{"collision_points", s.collision_points},
                          {"lid_points", s.lid_points},
                          {"bottom_points", s.projected_points},
                          {"cloud_points", s.cloud_points},
                          {"lid_triangles", s.lid_triangles},
                          {"bottom_triangles", s.bottom_triangles},
                          {"sample_spacing_mm", s.sample_spacing_mm},
                          {"ball_radii_mm", s.ball_radii_mm},
                          {"bpa_triangles", s.bpa_triangles},
                          {"bpa_boundary_edges", s.bpa_boundary_edges},
                          {"non_manifold_triangles_removed", s.non_manifold_triangles_removed},
                          {"holes_filled", s.holes_filled},
                          {"largest_hole_perimeter_mm", s.largest_hole_perimeter_mm},
                          {"fill_area_mm2", s.fill_area_mm2},
                          {"closed", s.closed},
                          {"closure", s.closure},
                          {"surface_volume_mm3", s.surface_volume_mm3},
                          {"reconstruction_error_mm", s.reconstruction_error_mm},
                          {"dilation_mm", s.dilation_mm},
                          {"closure_voxel_mm", s.closure_voxel_mm},
                          {"bpa_file", "resection_bpa.stl"}};
  }
  doc["timing_ms"] = {{"total", total_ms}, {"rom_before", plan.time_rom_before_ms},
                      {"resection", plan.time_resection_ms}, {"carve", plan.time_carve_ms},
                      {"rom_after", plan.time_rom_after_ms}};
  doc["sweep_queries"] = {{"femur", plan.sweep_queries_femur}, {"pelvis", plan.sweep_queries_pelvis}};
  return doc;
}

/// Every output file, each written atomically; the JSON last.
void write_resection_outputs(const std::filesystem::path& out, const resection::ResectionPlan& plan,
                             const ListedRegions& regions, const nlohmann::json& doc) {
  const auto& listed = regions.listed;
  ensure_output_directory(out.string());
  // An empty resection is still a valid answer: write an empty STL (0 facets) so that the output
  // set is always the same.
  auto write_stl = [](const std::filesystem::path& p, const mesh::TriangleMesh& m) {
    if (m.triangles.empty()) {
      write_file_atomically(p, [](std::ostream& os) {
        std::string header(80, ' ');
        header.replace(0, 24, "orthosim empty resection");
        os.write(header.data(), 80);
        const char zero[4] = {0, 0, 0, 0};
        os.write(zero, 4);
      });
    } else {
      mesh::write_mesh(p, m);
    }
  };
  write_stl(out / "resection.stl", plan.resection);
  for (std::size_t k = 0; k < listed.size(); ++k) write_stl(out / fmt::format("region_{}.stl", k + 1), plan.regions[listed[k]].mesh);
  if (plan.seed && !plan.seed->bpa_surface.triangles.empty()) mesh::write_mesh(out / "resection_bpa.stl", plan.seed->bpa_surface);
  mesh::write_mesh(out / "femur_resected.stl", plan.femur_resected);
  if (plan.metrics) resection::write_depth_ply(out / "femur_resected_depth.ply", plan.femur_resected, plan.metrics->depth_mm);
  write_json_atomically(out / "resection.json", doc);
}

void print_resection_summary(const ResectArgs& a, const resection::ResectionPlan& plan, const ListedRegions& regions,
                             const std::optional<RegistrationMargin>& registration, double total_ms) {
  const auto& listed = regions.listed;
  const std::size_t sliver_count = regions.sliver_count;
  const double sliver_volume = regions.sliver_volume;
  constexpr double kSliverMm3 = ListedRegions::kSliverMm3;
  for (const auto& m : plan.messages) std::cout << m << "\n";
  std::cout << fmt::format("{} method: {} region(s), {:.1f} mm³ in total\n", a.method, listed.size(),
                           plan.total_volume_mm3);
  for (std::size_t k = 0; k < listed.size(); ++k) {
    const auto& r = plan.regions[listed[k]];
    std::cout << fmt::format("  region {}: {:.1f} mm³, max depth {:.2f} mm, {} o'clock\n", k + 1, r.volume_mm3,
                             r.max_depth_mm, r.clock);
  }
  if (sliver_count > 0) {
    std::cout << fmt::format("  slivers: {} below {} mm³, {:.2f} mm³ together\n", sliver_count, kSliverMm3,
                             sliver_volume);
  }
  std::cout << fmt::format("{:<12} {:>10} {:>10} {:>10}\n", "motion", "target", "before", "after");
  for (const auto& row : plan.closed_loop)
    std::cout << fmt::format("{:<12} {:>10} {:>10.2f} {:>10.2f}\n", row.motion,
                             row.target_deg ? fmt::format("{:.2f}", *row.target_deg) : std::string("-"),
                             row.before_deg, row.after_deg);
  auto deg = [](const std::optional<double>& v) { return v ? fmt::format("{:.1f}°", *v) : std::string("n/a"); };
  std::cout << fmt::format("alpha angle (max) {} → {}", deg(plan.alpha_before_deg), deg(plan.alpha_after_deg));
  if (plan.alpha_region_clock_h)
    std::cout << fmt::format("; at {} o'clock {} → {}", rom::clock_text(*plan.alpha_region_clock_h),
                             deg(plan.alpha_region_before_deg), deg(plan.alpha_region_after_deg));
  std::cout << "\n";
  std::cout << fmt::format("neck area {:.1f} → {:.1f} mm²; {:.0f} ms\n", plan.neck_area_before_mm2,
                           plan.neck_area_after_mm2, total_ms);
  if (registration)
    std::cout << fmt::format("registration margin {:.2f} mm ({}): {:.1f} mm³ of the resection\n", registration->margin_mm,
                             registration->description, plan.registration_volume_mm3);
}

void run_resect(const ResectArgs& a) {
  std::vector<resection::Target> targets;
  for (const auto& t : a.targets) targets.push_back(resection::parse_target(t));
  std::optional<RegistrationMargin> registration;
  const resection::ResectionOptions o = resection_options(a, registration);
  const auto h = load_resect_hip(a);
  const auto t0 = std::chrono::steady_clock::now();
  const resection::ResectionPlan plan = resection::plan_resection(h->hip, targets, o);
  const double total_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  const ListedRegions regions = list_regions(plan);
  write_resection_outputs(a.out, plan, regions, resection_document(a, o, h->hip, plan, registration, regions, total_ms));
  if (!a.quiet) print_resection_summary(a, plan, regions, registration, total_ms);
  if (!plan.reached) {
    // Outputs are written: the plan is the best within the limits, but scripts must see that it
    // falls short (exit 3, documented in docs/resection.md).
    std::cerr << "orthosim: not reached: "
              << (plan.stopped_by.empty() ? std::string("the resected femur falls short of a target")
                                          : "stopped by the limit(s) " + fmt::format("{}", fmt::join(plan.stopped_by, ", ")))
              << " (exit 3; see resection.json)\n";
    throw ExitStatus{3};
  }
}

void register_resect(CLI::App& root) {
  auto* cmd = root.add_subcommand("resect", "Plan the resection that restores a target motion, verified by "
                                            "re-simulation (§5.2, Figs. 5-14..5-17)");
  auto a = std::make_shared<ResectArgs>();
  cmd->add_option("--pelvis", a->pelvis, "Pelvis mesh (STL/OBJ/PLY/VTP, mm)")->required();
  cmd->add_option("--femur", a->femur, "Femur mesh")->required();
  cmd->add_option("--landmarks", a->landmarks, "Landmarks (.mrk.json or name,x,y,z CSV)")->required();
  cmd->add_option("--target", a->targets,
                  "MOTION:ANGLE to restore, e.g. ir90:14, or alpha:ANGLE for the head's sphericity, e.g. alpha:50 "
                  "(repeatable: the union reaches each)")
      ->required();
  cmd->add_option("--method", a->method, "volume (level sets, default) or seed (the dissertation's point cloud)");
  cmd->add_option("--margin", a->margin, "Safety margin around the pelvis (mm, volume method)");
  cmd->add_option("--voxel", a->voxel, "Level-set voxel (mm)");
  cmd->add_option("--step", a->step, "Largest angular step of the volume sweep (deg)");
  cmd->add_option("--threshold", a->threshold, "Touching threshold of the collision test (mm)");
  cmd->add_option("--mode", a->mode, "Narrow phase of the ROM search: exact or seed");
  cmd->add_option("--max-depth", a->max_depth, "Deepest cut below the femur's surface (mm, default 8)");
  cmd->add_option("--clock", a->clock, "Clock range about the neck axis where bone may be removed, e.g. 11:00-3:30 "
                                       "(12 superior, 3 anterior on both sides; default: all)");
  cmd->add_option("--min-neck-section", a->min_neck_section,
                  "Smallest neck cross-section to leave: mm² (e.g. 600) or a percentage of today's (e.g. 80%)");
  cmd->add_flag("--within-limits", a->within_limits,
                "When a target is not reachable within the limits, plan up to them (default: plan nothing, exit 3)");
  cmd->add_option("--margin-from", a->margin_from,
                  "Add the registration's TRE p95 at the head-neck junction to the margin: the JSON of `register "
                  "simulate` or a `register study` study.json (FILE#EXPERIMENT)");
  add_hip_frame_options(*cmd, a->frame);
  add_units_option(*cmd, a->units);
  cmd->add_option("--out", a->out, "Output directory")->required();
  cmd->add_flag("--quiet", a->quiet, "No summary on stdout");
  cmd->callback([a] { run_resect(*a); });
}

}  // namespace

ORTHOSIM_REGISTER_COMMAND(register_resect);

}  // namespace orthosim::cli
