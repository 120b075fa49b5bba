// `orthosim calibrate us` and `orthosim calibrate pivot` (dissertation chapter 3, appendix B;
// docs/calibration.md).
#include <cmath>
#include <iostream>
#include <limits>
#include <sstream>

#include "command.hpp"
#include "option_parsing.hpp"
#include "orthosim/calibration/pivot.hpp"
#include "orthosim/calibration/repeatability.hpp"
#include "orthosim/calibration/session.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/core/provenance.hpp"

namespace orthosim::cli {
namespace {

using nlohmann::json;

json to_json(const Eigen::Vector3d& v) { return json::array({v.x(), v.y(), v.z()}); }
// NaN (a singular direction) becomes null.
json number_or_null(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }
json to_json_or_null(const Eigen::Vector3d& v) {
  return json::array({number_or_null(v.x()), number_or_null(v.y()), number_or_null(v.z())});
}

struct UsArgs {
  std::vector<std::string> sessions;
  std::string initial;
  std::string centre;
  double speed_of_sound = 0.0;
  double radius = 0.0;
  std::string estimate;
  bool free_radius_fit = false;
  int max_iterations = 200;
  double lambda = 1e-3;
  double condition_warning = 1e3;
  std::size_t min_frames = 8;
  std::string out;
};

json session_result(const std::string& path, const calibration::UsSession& session,
                    const calibration::SessionCalibration& c) {
  const auto& cal = c.calibration;
  json r;
  r["session"] = path;
  r["offset_mm"] = to_json(cal.offset_mm);
  r["rms_before_mm"] = cal.rms_before_mm;
  r["rms_after_mm"] = cal.rms_after_mm;
  r["iterations"] = cal.iterations;
  r["accepted_steps"] = cal.accepted_steps;
  r["converged"] = cal.converged;
  r["stop_reason"] = cal.stop_reason;
  r["offset_std_mm"] = to_json_or_null(cal.offset_std_mm);
  r["condition_number"] = number_or_null(cal.condition_number);
  r["frames_used"] = c.frames_used;
  r["frames_rejected"] = c.frames_rejected;
  json rejected = json::array();
  for (const auto& m : c.frames) {
    if (m.used) continue;
    json f = {{"frame", m.index}, {"reason", m.reason}};
    if (m.echo) f["peak_amplitude"] = m.echo->amplitude;
    rejected.push_back(f);
  }
  r["rejected_frames"] = rejected;
  r["total_error_before_mm"] = cal.total_error_before;
  r["total_error_after_mm"] = cal.total_error_after;
  r["rms_before_refit_mm"] = number_or_null(c.rms_before_refit_mm);
  r["rms_after_refit_mm"] = number_or_null(c.rms_after_refit_mm);
  r["centre_mm"] = to_json(cal.centre_mm);
  r["centre_source"] = c.centre_source;
  if (cal.centre_std_mm) r["centre_std_mm"] = to_json_or_null(*cal.centre_std_mm);
  r["radius_mm"] = c.radius_mm;
  r["speed_of_sound_scale"] = cal.speed_scale;
  if (cal.speed_scale_std) r["speed_of_sound_scale_std"] = number_or_null(*cal.speed_scale_std);
  r["speed_of_sound_m_per_s"] = c.speed_of_sound_m_per_s * cal.speed_scale;
  if (c.centre_fit) {
    r["sphere_fit"] = {{"points", session.mechanical_points_mm.size()},
                       {"centre_mm", to_json(c.centre_fit->centre)},
                       {"radius_mm", c.centre_fit->radius},
                       {"rms_mm", c.centre_fit->rms}};
  }
  // Figure 3-8's colour classes of the per-point error after calibration.
  std::size_t green = 0, yellow = 0, red = 0;
  json errors = json::array();
  for (double e : cal.errors_after_mm) {
    errors.push_back(e);
    const double a = std::abs(e);
    (a < 0.5 ? green : a <= 1.0 ? yellow : red)++;
  }
  r["errors_after_mm"] = errors;
  r["error_classes_after"] = {{"below_0_5_mm", green}, {"0_5_to_1_mm", yellow}, {"above_1_mm", red}};
  r["warnings"] = cal.warnings;
  if (session.truth.is_object() && session.truth.contains("offset_mm")) {
    try {
      const auto& t = session.truth["offset_mm"];
      const Eigen::Vector3d truth(t.at(0).get<double>(), t.at(1).get<double>(), t.at(2).get<double>());
      r["truth_offset_mm"] = to_json(truth);
      r["offset_error_mm"] = to_json(cal.offset_mm - truth);
      r["offset_error_norm_mm"] = (cal.offset_mm - truth).norm();
    } catch (const json::exception&) {
      // A truth block of another shape is kept in the session, just not compared.
    }
  }
  return r;
}

void run_us(const UsArgs& a) {
  calibration::SessionCalibrationOptions options;
  if (!a.initial.empty()) options.initial_offset_mm = parse_xyz(a.initial, "--initial");
  if (!a.centre.empty()) options.sphere_centre_mm = parse_xyz(a.centre, "--centre");
  if (a.speed_of_sound != 0.0) {
    if (!(a.speed_of_sound > 0.0) || !std::isfinite(a.speed_of_sound)) {
      throw InputError("--speed-of-sound", "must be positive");
    }
    options.speed_of_sound_m_per_s = a.speed_of_sound;
  }
  if (a.radius != 0.0) {
    if (!(a.radius > 0.0)) throw InputError("--radius", "must be positive");
    options.sphere_radius_mm = a.radius;
  }
  std::string token;
  std::istringstream estimate(a.estimate);
  std::vector<std::string> estimated;
  while (std::getline(estimate, token, ',')) {
    if (token.empty()) continue;
    if (token == "centre" || token == "center") options.estimate_centre = true;
    else if (token == "sos") options.estimate_speed_scale = true;
    else throw InputError("--estimate", "unknown parameter '" + token + "' (expected centre and/or sos)");
    estimated.push_back(token == "center" ? "centre" : token);
  }
  options.free_radius_centre_fit = a.free_radius_fit;
  if (a.max_iterations < 1) throw InputError("--max-iterations", "must be at least 1");
  options.max_iterations = a.max_iterations;
  if (!(a.lambda > 0.0)) throw InputError("--lambda", "must be positive");
  options.initial_lambda = a.lambda;
  options.condition_warning = a.condition_warning;
  options.min_frames = a.min_frames;

  json doc = make_output_document("orthosim.us_calibration/1");
  json inputs = json::array();
  json results = json::array();
  json seeds = json::array();
  std::vector<calibration::SessionSummary> summaries;
  for (const auto& path : a.sessions) {
    inputs.push_back(describe_input(path));
    const calibration::UsSession session = calibration::read_us_session(path);
    const calibration::SessionCalibration c = calibration::calibrate_session(session, options);
    for (const auto& w : c.calibration.warnings) std::cerr << "orthosim: warning: " << path << ": " << w << "\n";
    results.push_back(session_result(path, session, c));
    seeds.push_back(session.provenance.contains("seed") ? session.provenance["seed"] : json(nullptr));
    calibration::SessionSummary s;
    s.name = path;
    s.offset_mm = c.calibration.offset_mm;
    s.rms_before_mm = c.calibration.rms_before_mm;
    s.rms_after_mm = c.calibration.rms_after_mm;
    if (c.centre_fit) s.centre_fit_rms_mm = c.centre_fit->rms;
    summaries.push_back(s);
  }
  doc["inputs"] = inputs;
  doc["seed"] = seeds.size() == 1 ? seeds[0] : seeds;  // the simulator's seed(s); none is drawn here
  const auto& first = results.front();
  doc["parameters"] = {
      {"initial_offset_mm", options.initial_offset_mm ? to_json(*options.initial_offset_mm) : json("session cmm_offset_mm")},
      {"speed_of_sound_m_per_s", options.speed_of_sound_m_per_s ? json(*options.speed_of_sound_m_per_s) : json("session")},
      {"sphere_radius_mm", options.sphere_radius_mm ? json(*options.sphere_radius_mm) : json("session")},
      {"sphere_centre_mm", options.sphere_centre_mm ? to_json(*options.sphere_centre_mm) : json("session or sphere fit")},
      {"estimate", estimated},
      {"free_radius_centre_fit", options.free_radius_centre_fit},
      {"max_iterations", options.max_iterations},
      {"initial_lambda", options.initial_lambda},
      {"lambda_update", "divide by 10 on a decrease of E, multiply by 10 otherwise (appendix B)"},
      {"condition_warning", options.condition_warning},
      {"min_frames", options.min_frames}};
  if (results.size() == 1) {
    for (auto it = first.begin(); it != first.end(); ++it) doc[it.key()] = it.value();
  } else {
    // Several sessions: the Table 3-1..3-3 analogues; the top-level keys are their means.
    const calibration::Repeatability rep = calibration::summarize_sessions(summaries);
    std::size_t used = 0, rejected = 0;
    int iterations = 0;
    for (const auto& r : results) {
      used += r["frames_used"].get<std::size_t>();
      rejected += r["frames_rejected"].get<std::size_t>();
      iterations += r["iterations"].get<int>();
    }
    doc["offset_mm"] = to_json(rep.offset_mean_mm);
    doc["offset_std_mm"] = to_json(rep.offset_sd_mm);
    doc["rms_before_mm"] = rep.rms_before_mm.mean;
    doc["rms_after_mm"] = rep.rms_after_mm.mean;
    doc["iterations"] = iterations;
    doc["frames_used"] = used;
    doc["frames_rejected"] = rejected;
    json t3 = json::array(), t2 = json::array(), t1 = json::array();
    for (const auto& s : rep.sessions) {
      t3.push_back({{"session", s.name}, {"offset_mm", to_json(s.offset_mm)}});
      t2.push_back({{"session", s.name}, {"rms_before_mm", s.rms_before_mm}, {"rms_after_mm", s.rms_after_mm}});
      if (s.centre_fit_rms_mm) t1.push_back({{"session", s.name}, {"sphere_fit_rms_mm", *s.centre_fit_rms_mm}});
    }
    doc["repeatability"] = {
        {"table_3_3", {{"sessions", t3}, {"mean_mm", to_json(rep.offset_mean_mm)}, {"sd_mm", to_json(rep.offset_sd_mm)}}},
        {"table_3_2", {{"sessions", t2},
                       {"rms_before_mean_mm", rep.rms_before_mm.mean}, {"rms_before_sd_mm", rep.rms_before_mm.sd},
                       {"rms_after_mean_mm", rep.rms_after_mm.mean}, {"rms_after_sd_mm", rep.rms_after_mm.sd}}}};
    if (rep.centre_fit_rms_mm) {
      doc["repeatability"]["table_3_1"] = {{"sessions", t1},
                                           {"sphere_fit_rms_mean_mm", rep.centre_fit_rms_mm->mean},
                                           {"sphere_fit_rms_sd_mm", rep.centre_fit_rms_mm->sd}};
    }
    doc["sessions"] = results;
  }
  write_json_atomically(a.out, doc);
  std::cout << "offset " << doc["offset_mm"].dump() << " mm, RMS " << doc["rms_before_mm"].get<double>()
            << " -> " << doc["rms_after_mm"].get<double>() << " mm, written to " << a.out << "\n";
}

void run_pivot(const std::string& poses_path, const std::string& out) {
  const auto poses = calibration::read_pivot_poses_csv(poses_path);
  calibration::PivotCalibrationOptions options;
  options.source = poses_path;
  const auto r = calibration::calibrate_pivot(poses, options);
  for (const auto& w : r.warnings) std::cerr << "orthosim: warning: " << poses_path << ": " << w << "\n";
  json doc = make_output_document("orthosim.pivot_calibration/1");
  doc["inputs"] = json::array({describe_input(poses_path)});
  doc["seed"] = nullptr;
  doc["parameters"] = {{"method", "least squares over [R_i -I][tip; pivot] = -o_i"},
                       {"condition_warning", options.condition_warning},
                       {"min_rotation_deg", options.min_rotation_deg}};
  doc["tip_mm"] = to_json(r.tip_marker_mm);
  doc["pivot_mm"] = to_json(r.pivot_camera_mm);
  doc["tip_std_mm"] = to_json(r.tip_std_mm);
  doc["pivot_std_mm"] = to_json(r.pivot_std_mm);
  doc["rms_mm"] = r.rms_mm;
  doc["max_error_mm"] = r.max_error_mm;
  doc["condition_number"] = r.condition_number;
  doc["max_rotation_deg"] = r.max_rotation_deg;
  doc["poses"] = r.poses;
  doc["warnings"] = r.warnings;
  write_json_atomically(out, doc);
  std::cout << "tip " << doc["tip_mm"].dump() << " mm (marker), RMS " << r.rms_mm << " mm, written to " << out << "\n";
}

void register_calibrate_commands(CLI::App& root) {
  CLI::App& calibrate = group(root, "calibrate", "Probe calibration (dissertation chapter 3)");

  auto us_args = std::make_shared<UsArgs>();
  CLI::App* us = calibrate.add_subcommand(
      "us", "Calibrate the A-mode probe's transducer offset on a sphere phantom (LM, appendix B)");
  us->add_option("--session", us_args->sessions,
                 "Session file(s): JSON (orthosim.us_session/1) or CSV (16 pose numbers + distance per line); "
                 "several sessions give the Table 3-2/3-3 analogues")
      ->required();
  us->add_option("--initial", us_args->initial, "Initial offset x,y,z in mm (default: the session's CMM offset)");
  us->add_option("--speed-of-sound", us_args->speed_of_sound,
                 "Speed of sound in m/s (default: the session's; 1450 water, 1540 soft tissue)");
  us->add_option("--estimate", us_args->estimate, "Extra unknowns: centre, sos (comma-separated)");
  us->add_option("--centre", us_args->centre, "Sphere centre x,y,z in mm (default: session or sphere fit)");
  us->add_option("--radius", us_args->radius, "Sphere radius in mm (default: the session's)");
  us->add_flag("--free-radius-fit", us_args->free_radius_fit, "Fit the mechanical points with a free radius");
  us->add_option("--max-iterations", us_args->max_iterations, "LM iteration limit")->capture_default_str();
  us->add_option("--lambda", us_args->lambda, "Initial LM damping λ")->capture_default_str();
  us->add_option("--condition-warning", us_args->condition_warning, "Warn above this condition number")
      ->capture_default_str();
  us->add_option("--min-frames", us_args->min_frames, "Refuse sessions with fewer usable frames")
      ->capture_default_str();
  us->add_option("--out", us_args->out, "Output JSON")->required();
  us->callback([us_args] { run_us(*us_args); });

  auto poses = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  CLI::App* pivot = calibrate.add_subcommand("pivot", "Pivot calibration of a tracked mechanical probe's tip");
  pivot->add_option("--poses", *poses, "CSV, one camera_from_marker per line (16 numbers, row-major)")->required();
  pivot->add_option("--out", *out, "Output JSON")->required();
  pivot->callback([poses, out] { run_pivot(*poses, *out); });
}

}  // namespace

ORTHOSIM_REGISTER_COMMAND(register_calibrate_commands);

}  // namespace orthosim::cli
