#include "orthosim/registration/study.hpp"

#include <cmath>
#include <limits>
#include <sstream>

#include <fmt/format.h>

#include "orthosim/anatomy/femur_frame.hpp"
#include "orthosim/anatomy/pelvic_frame.hpp"
#include "orthosim/anatomy/side.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/core/units.hpp"
#include "orthosim/core/json_input.hpp"
#include "orthosim/core/parse_number.hpp"

namespace orthosim::registration {

namespace {
double number(const nlohmann::json& j, const char* key, const std::string& source) {
  const auto& v = j.at(key);
  if (!v.is_number()) throw InputError(source, std::string("\"") + key + "\" must be a number");
  const double x = v.get<double>();
  if (!std::isfinite(x)) throw InputError(source, std::string("\"") + key + "\" must be finite");
  return x;
}

double non_negative(const nlohmann::json& j, const char* key, const std::string& source) {
  const double x = number(j, key, source);
  if (x < 0) throw InputError(source, std::string("\"") + key + "\" must be ≥ 0");
  return x;
}

// A whole number in [lo, hi]. The bound matters: static_cast<int> of 1e30 is undefined
// behaviour (UBSan float-cast-overflow), so "mc": 1e30 must be refused here (issue 10).
int whole_number(const nlohmann::json& j, const char* key, double lo, double hi, const std::string& source) {
  const double x = number(j, key, source);
  if (x < lo || x > hi || x != std::floor(x)) {
    throw InputError(source, fmt::format("\"{}\" must be a whole number from {} to {}, got {}", key, lo, hi,
                                         j.at(key).dump()));
  }
  return static_cast<int>(x);
}

bool boolean(const nlohmann::json& j, const char* key, const std::string& source) {
  if (!j.at(key).is_boolean()) {
    throw InputError(source, std::string("\"") + key + "\" must be true or false, got " + j.at(key).dump());
  }
  return j.at(key).get<bool>();
}

// get<std::uint64_t>() threw json::type_error on a string and wrapped -1 to 2^64 − 1.
std::uint64_t seed_value(const nlohmann::json& j, const char* key, const std::string& source) {
  if (!j.at(key).is_number_unsigned()) {
    throw InputError(source, std::string("\"") + key + "\" must be a non-negative integer, got " + j.at(key).dump());
  }
  return j.at(key).get<std::uint64_t>();
}

// e.value(key, default) threw json::type_error when the key held a non-string.
std::string text_value(const nlohmann::json& j, const char* key, std::string fallback, const std::string& source) {
  if (!j.contains(key)) return fallback;
  if (!j.at(key).is_string()) throw InputError(source, std::string("\"") + key + "\" must be a string");
  return j.at(key).get<std::string>();
}

std::vector<Region> parse_regions(const nlohmann::json& j, const std::string& source) {
  std::vector<Region> out;
  if (j.is_string()) {
    std::stringstream s(j.get<std::string>());
    std::string item;
    while (std::getline(s, item, ',')) out.push_back(parse_region(item, source));
  } else if (j.is_array()) {
    for (const auto& r : j) {
      if (!r.is_string()) throw InputError(source, "\"regions\" must hold names");
      out.push_back(parse_region(r.get<std::string>(), source));
    }
  } else {
    throw InputError(source, "\"regions\" must be a list of names or \"direct,lateral\"");
  }
  if (out.empty()) throw InputError(source, "\"regions\" is empty");
  return out;
}
}  // namespace

std::pair<double, double> parse_range(const std::string& text, const std::string& source) {
  const auto colon = text.find(':');
  if (colon != std::string::npos) {
    const std::string_view all(text);
    const auto a = parse_double(skip_leading_space(all.substr(0, colon)), NonFinite::accept_words);
    const auto b = parse_double(skip_leading_space(all.substr(colon + 1)), NonFinite::accept_words);
    if (a && b && *a < *b) return {*a, *b};
  }
  throw InputError(source, "expected lower:upper with lower < upper (mm), got '" + text + "'");
}

void apply_parameters(const nlohmann::json& j, SimulationParameters& p, const std::string& source) {
  if (!j.is_object()) throw InputError(source, "parameters must be a JSON object");
  if (j.contains("point_variation")) p.noise.point_variation_mm = non_negative(j, "point_variation", source);
  if (j.contains("human")) p.noise.human_mm = non_negative(j, "human", source);
  if (j.contains("segmentation")) p.noise.segmentation_mm = non_negative(j, "segmentation", source);
  if (j.contains("tracking")) p.noise.tracking_mm = non_negative(j, "tracking", source);
  if (j.contains("init_trans")) p.initial.translation_mm = non_negative(j, "init_trans", source);
  if (j.contains("init_rot")) p.initial.rotation_deg = non_negative(j, "init_rot", source);
  if (j.contains("delta")) p.perturbation.delta_mm = non_negative(j, "delta", source);
  if (j.contains("theta")) p.perturbation.theta_deg = non_negative(j, "theta", source);
  constexpr double kMaxInt = std::numeric_limits<int>::max();
  if (j.contains("mc")) p.monte_carlo = whole_number(j, "mc", 1, kMaxInt, source);
  if (j.contains("seed")) p.seed = seed_value(j, "seed", source);
  if (j.contains("icp_max_iterations")) {
    p.criteria.max_iterations = whole_number(j, "icp_max_iterations", 1, kMaxInt, source);
  }
  if (j.contains("icp_rms_change")) p.criteria.rms_change_mm = non_negative(j, "icp_rms_change", source);
  // Refused rather than ignored: an old file's "accelerate": false would otherwise run
  // Gauss–Newton steps without a word.
  if (j.contains("accelerate")) {
    throw InputError(source, "\"accelerate\" was replaced by \"icp_step\" (\"point-to-point\" for false)");
  }
  if (j.contains("icp_step")) {
    if (!j.at("icp_step").is_string()) {
      throw InputError(source, "\"icp_step\" must be \"gauss-newton\", \"anderson\" or \"point-to-point\"");
    }
    p.criteria.step = parse_icp_step(j.at("icp_step").get<std::string>(), source);
  }
  // Speed switches (IcpCriteria): the numbers are the same to the bit whichever is set.
  if (j.contains("neighbourhood_cache")) p.criteria.neighbourhood_cache = boolean(j, "neighbourhood_cache", source);
  if (j.contains("neighbourhood_margin")) {
    p.criteria.neighbourhood_margin_mm = non_negative(j, "neighbourhood_margin", source);
  }
  if (j.contains("neighbourhood_rebuilds")) {
    p.criteria.neighbourhood_rebuilds = whole_number(j, "neighbourhood_rebuilds", 0, kMaxInt, source);
  }
  if (j.contains("candidate_grid")) p.criteria.candidate_grid = boolean(j, "candidate_grid", source);
}

StudyConfig parse_study_config(const nlohmann::json& j, const std::filesystem::path& base, const std::string& source) {
  if (!j.is_object()) throw InputError(source, "study config must be a JSON object");
  StudyConfig c;
  auto path_of = [&](const char* key) {
    if (!j.at(key).is_string()) throw InputError(source, std::string("\"") + key + "\" must be a path");
    const std::filesystem::path p = j.at(key).get<std::string>();
    return p.is_absolute() ? p : base / p;
  };
  if (j.contains("model")) {
    if (!j.at("model").is_string()) throw InputError(source, "\"model\" must be a path or \"builtin:femur\"");
    c.model = j.at("model").get<std::string>();
    if (c.model.rfind("builtin:", 0) != 0 && !std::filesystem::path(c.model).is_absolute()) {
      c.model = (base / c.model).string();
    }
  }
  if (j.contains("landmarks")) c.landmarks = path_of("landmarks");
  if (j.contains("targets")) c.targets = path_of("targets");
  auto range_of = [&](const char* key) {
    const auto& r = j.at(key);
    if (!r.is_array() || r.size() != 2 || !r[0].is_number() || !r[1].is_number() ||
        !std::isfinite(r[0].get<double>()) || !std::isfinite(r[1].get<double>()) ||
        !(r[0].get<double>() < r[1].get<double>())) {
      throw InputError(source, std::string("\"") + key + "\" must be [lower, upper] with lower < upper (mm)");
    }
    return std::make_pair(r[0].get<double>(), r[1].get<double>());
  };
  if (j.contains("roi") && j.contains("roi_z")) {
    throw InputError(source, "give \"roi\" (along the femoral long axis from the head centre) or the deprecated "
                             "\"roi_z\" (along the file's z), not both");
  }
  if (j.contains("roi")) c.roi = range_of("roi");
  if (j.contains("roi_z")) c.roi_z = range_of("roi_z");
  // The anatomy options, checked here so that a bad value names the config file.
  c.side = text_value(j, "side", "", source);
  if (!c.side.empty()) (void)anatomy::parse_side(c.side, source + ": \"side\"");
  c.left_axis = text_value(j, "left_axis", "", source);
  if (!c.left_axis.empty()) (void)anatomy::parse_left_axis(c.left_axis, source + ": \"left_axis\"");
  c.femoral_frame = text_value(j, "femoral_frame", "", source);
  if (!c.femoral_frame.empty()) {
    (void)anatomy::parse_femoral_frame_method(c.femoral_frame, source + ": \"femoral_frame\"");
  }
  c.units = text_value(j, "units", "mm", source);
  (void)parse_length_unit(c.units, source + ": \"units\"");
  SimulationParameters defaults;
  defaults.seed = 2026;
  std::uint64_t pattern_seed = 1;
  if (j.contains("defaults")) {
    apply_parameters(j.at("defaults"), defaults, source + ": defaults");
    if (j.at("defaults").contains("pattern_seed")) pattern_seed = seed_value(j.at("defaults"), "pattern_seed", source + ": defaults");
  }
  if (!j.contains("experiments") || !j.at("experiments").is_array() || j.at("experiments").empty()) {
    throw InputError(source, "\"experiments\" must be a non-empty list");
  }
  int index = 0;
  for (const auto& e : j.at("experiments")) {
    ++index;
    const std::string where = source + ": experiment " + std::to_string(index);
    if (!e.is_object()) throw InputError(where, "must be a JSON object");
    StudyExperiment x;
    x.parameters = defaults;
    x.pattern_seed = pattern_seed;
    x.group = text_value(e, "group", "study", where);
    x.name = text_value(e, "name", "experiment " + std::to_string(index), where);
    if (e.contains("pattern")) {
      if (!e.at("pattern").is_string()) throw InputError(where, "\"pattern\" must be a path");
      const std::filesystem::path p = e.at("pattern").get<std::string>();
      x.pattern_file = p.is_absolute() ? p : base / p;
    } else {
      if (!e.contains("regions")) throw InputError(where, "needs \"pattern\" or \"regions\"");
      x.regions = parse_regions(e.at("regions"), where);
      // At most 10^6 points: the pattern is generated with that many samples on the femur.
      if (e.contains("points")) x.points = whole_number(e, "points", 3, 1e6, where);
      if (e.contains("pattern_seed")) x.pattern_seed = seed_value(e, "pattern_seed", where);
    }
    apply_parameters(e, x.parameters, where);
    c.experiments.push_back(std::move(x));
  }
  return c;
}

StudyConfig parse_study_config_text(const std::string& text, const std::filesystem::path& base,
                                    const std::string& source) {
  return parse_study_config(parse_json_input(text, source), base, source);
}

nlohmann::json parameters_to_json(const SimulationParameters& p) {
  return {{"point_variation_mm", p.noise.point_variation_mm},
          {"human_mm", p.noise.human_mm},
          {"segmentation_mm", p.noise.segmentation_mm},
          {"tracking_mm", p.noise.tracking_mm},
          {"combined_noise_mm", p.noise.combined_mm()},
          {"init_trans_mm", p.initial.translation_mm},
          {"init_rot_deg", p.initial.rotation_deg},
          {"initial_landmarks", p.initial.landmarks.size()},
          {"landmark_noise_mm", p.initial.landmark_noise_mm},
          {"delta_mm", p.perturbation.delta_mm},
          {"theta_deg", p.perturbation.theta_deg},
          {"monte_carlo", p.monte_carlo},
          {"seed", p.seed},
          {"icp_max_iterations", p.criteria.max_iterations},
          {"icp_rms_change_mm", p.criteria.rms_change_mm},
          {"icp_step", icp_step_name(p.criteria.step)},
          {"neighbourhood_cache", p.criteria.neighbourhood_cache},
          {"neighbourhood_margin_mm", p.criteria.neighbourhood_margin_mm},
          {"neighbourhood_rebuilds", p.criteria.neighbourhood_rebuilds},
          {"candidate_grid", p.criteria.candidate_grid}};
}

nlohmann::json summary_to_json(const SimulationSummary& s, bool trials, const std::vector<std::string>& target_names) {
  auto consistency = [](const Consistency& c) {
    return nlohmann::json{{"x", c.axis_2sd.x()}, {"y", c.axis_2sd.y()}, {"z", c.axis_2sd.z()}, {"all", c.all_2sd}};
  };
  nlohmann::json by_target = nlohmann::json::array();
  for (std::size_t k = 0; k < s.tre_by_target_mm.size(); ++k) {
    const Distribution& d = s.tre_by_target_mm[k];
    by_target.push_back({{"name", k < target_names.size() ? target_names[k] : "target " + std::to_string(k + 1)},
                         {"mean", d.mean},
                         {"p95", d.p95},
                         {"max", d.max}});
  }
  nlohmann::json j = {
      {"accuracy_rms_mm", s.accuracy_rms_mm},
      {"rms_sd_mm", s.rms_sd_mm},
      {"consistency_2sd", {{"translation_mm", consistency(s.translation_mm)}, {"rotation_deg", consistency(s.rotation_deg)}}},
      {"tre_mm", {{"mean", s.tre_mm.mean}, {"p95", s.tre_mm.p95}, {"max", s.tre_mm.max}}},
      {"tre_by_target_mm", by_target},
      {"mean_icp_iterations", s.mean_icp_iterations},
      {"mean_correspondence_passes", s.mean_correspondence_passes},
      {"converged", s.converged},
      {"best_start_counts", s.best_start_counts},
      {"euler", "XYZ, R = Rx·Ry·Rz (appendix A), degrees"},
      {"all_axes", "2·sqrt((SD_x² + SD_y² + SD_z²)/3)"}};
  if (trials) {
    nlohmann::json list = nlohmann::json::array();
    for (const auto& t : s.trials) {
      list.push_back({{"rms_mm", t.rms},
                      {"translation_mm", {t.translation_error_mm.x(), t.translation_error_mm.y(), t.translation_error_mm.z()}},
                      {"rotation_deg", {t.rotation_error_deg.x(), t.rotation_error_deg.y(), t.rotation_error_deg.z()}},
                      {"tre_mm", t.tre_mm},
                      {"best_start", t.best_start},
                      {"icp_iterations", t.icp_iterations},
                      {"correspondence_passes", t.correspondence_passes},
                      {"converged", t.converged}});
    }
    j["trials"] = list;
  }
  return j;
}

std::string study_csv_header() {
  return "group,name,points,regions,delta_mm,theta_deg,mc,accuracy_rms_mm,rms_sd_mm,"
         "fhc_trans_2sd_x_mm,fhc_trans_2sd_y_mm,fhc_trans_2sd_z_mm,fhc_trans_2sd_all_mm,"
         "femoral_rot_2sd_x_deg,femoral_rot_2sd_y_deg,femoral_rot_2sd_z_deg,femoral_rot_2sd_all_deg,"
         "tre_mean_mm,tre_p95_mm,tre_max_mm,mean_icp_iterations,seconds\n";
}

std::string study_csv_row(const StudyExperiment& e, std::size_t n, const SimulationSummary& s, double seconds) {
  std::string regions;
  for (Region r : e.regions) {
    if (!regions.empty()) regions.push_back('+');
    regions.append(to_string(r));
  }
  if (e.pattern_file) regions = e.pattern_file->filename().string();
  auto quote = [](const std::string& t) {
    if (t.find_first_of(",\"") == std::string::npos) return t;
    std::string q = "\"";
    for (char ch : t) q += ch == '"' ? std::string("\"\"") : std::string(1, ch);
    return q + "\"";
  };
  const auto& p = e.parameters;
  return fmt::format("{},{},{},{},{},{},{},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f},{:.1f},{:.3f}\n",
                     quote(e.group), quote(e.name), n, quote(regions), p.perturbation.delta_mm, p.perturbation.theta_deg,
                     p.monte_carlo, s.accuracy_rms_mm, s.rms_sd_mm, s.translation_mm.axis_2sd.x(),
                     s.translation_mm.axis_2sd.y(), s.translation_mm.axis_2sd.z(), s.translation_mm.all_2sd,
                     s.rotation_deg.axis_2sd.x(), s.rotation_deg.axis_2sd.y(), s.rotation_deg.axis_2sd.z(),
                     s.rotation_deg.all_2sd, s.tre_mm.mean, s.tre_mm.p95, s.tre_mm.max, s.mean_icp_iterations, seconds);
}

}  // namespace orthosim::registration
