#include "orthosim/calibration/session.hpp"

#include <cmath>
#include <cstdlib>
#include <limits>
#include <map>
#include <sstream>

#include "orthosim/calibration/probe_model.hpp"
#include "orthosim/core/atomic_file.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/core/parse_number.hpp"
#include "orthosim/core/json_input.hpp"
#include "orthosim/core/transform.hpp"

namespace orthosim::calibration {
namespace {

using nlohmann::json;

// Field access with the file and the field's path in every message.
struct Reader {
  std::string source;

  [[noreturn]] void fail(const std::string& field, const std::string& what) const {
    throw InputError(source, field + ": " + what);
  }

  const json* find(const json& obj, const std::string& key) const {
    const auto it = obj.find(key);
    return it == obj.end() ? nullptr : &*it;
  }

  const json& require(const json& obj, const std::string& key, const std::string& field) const {
    const json* v = find(obj, key);
    if (!v) fail(field, "missing");
    return *v;
  }

  double number(const json& v, const std::string& field) const {
    if (!v.is_number()) fail(field, "must be a number, got " + v.dump());
    const double x = v.get<double>();
    if (!std::isfinite(x)) fail(field, "must be finite");
    return x;
  }

  double positive(const json& v, const std::string& field) const {
    const double x = number(v, field);
    if (!(x > 0.0)) fail(field, "must be positive, got " + v.dump());
    return x;
  }

  std::size_t count(const json& v, const std::string& field) const {
    const double x = number(v, field);
    if (x < 0.0 || x != std::floor(x) || x > 1e12) {
      fail(field, "must be a non-negative integer, got " + v.dump());
    }
    return static_cast<std::size_t>(x);
  }

  Eigen::Vector3d vec3(const json& v, const std::string& field) const {
    if (!v.is_array() || v.size() != 3) fail(field, "must be an array of 3 numbers");
    Eigen::Vector3d p;
    for (int k = 0; k < 3; ++k) p(k) = number(v[static_cast<std::size_t>(k)], field + "[" + std::to_string(k) + "]");
    return p;
  }

  Eigen::Isometry3d pose(const json& v, const std::string& field) const {
    return parse_matrix4_json(v, source + ": " + field);
  }
};

EchoWindow parse_window(const Reader& r, const json& obj, const std::string& field,
                        EchoWindow fallback) {
  EchoWindow w = fallback;
  if (const json* s = r.find(obj, "window_start")) w.start = r.count(*s, field + ".window_start");
  if (const json* s = r.find(obj, "window_width")) w.width = r.count(*s, field + ".window_width");
  return w;
}

}  // namespace

UsSession parse_us_session_json(const json& doc, const std::string& source) {
  const Reader r{source};
  if (!doc.is_object()) r.fail("document", "must be a JSON object");
  UsSession s;
  s.source = source;
  if (const json* schema = r.find(doc, "schema")) {
    if (!schema->is_string() || schema->get<std::string>() != kUsSessionSchema) {
      r.fail("schema", "must be \"" + std::string(kUsSessionSchema) + "\", got " + schema->dump());
    }
  }
  s.speed_of_sound_m_per_s = r.positive(r.require(doc, "speed_of_sound_m_per_s", "speed_of_sound_m_per_s"),
                                        "speed_of_sound_m_per_s");
  s.sphere_radius_mm = r.positive(r.require(doc, "sphere_radius_mm", "sphere_radius_mm"), "sphere_radius_mm");
  if (const json* v = r.find(doc, "cmm_offset_mm")) s.cmm_offset_mm = r.vec3(*v, "cmm_offset_mm");
  if (const json* v = r.find(doc, "sphere_centre_mm")) s.sphere_centre_mm = r.vec3(*v, "sphere_centre_mm");
  if (const json* v = r.find(doc, "mechanical_points_mm")) {
    if (!v->is_array()) r.fail("mechanical_points_mm", "must be an array of [x, y, z]");
    for (std::size_t i = 0; i < v->size(); ++i) {
      s.mechanical_points_mm.push_back(r.vec3((*v)[i], "mechanical_points_mm[" + std::to_string(i) + "]"));
    }
  }
  if (!s.sphere_centre_mm && s.mechanical_points_mm.empty() && r.find(doc, "mechanical_points_mm")) {
    r.fail("mechanical_points_mm", "is empty and no sphere_centre_mm is given");
  }

  // A-line format and echo detection: required only when some frame carries samples.
  const json* aline = r.find(doc, "a_line");
  if (aline) {
    if (!aline->is_object()) r.fail("a_line", "must be an object");
    const json& a = *aline;
    s.format.sampling_rate_mhz = r.positive(r.require(a, "sampling_rate_mhz", "a_line.sampling_rate_mhz"),
                                            "a_line.sampling_rate_mhz");
    const std::size_t bits = r.count(r.require(a, "bits", "a_line.bits"), "a_line.bits");
    if (bits < 1 || bits > 24) r.fail("a_line.bits", "must be between 1 and 24");
    s.format.bits = static_cast<int>(bits);
    const double full_scale = std::ldexp(1.0, s.format.bits) - 1.0;
    s.format.baseline = r.number(r.require(a, "baseline", "a_line.baseline"), "a_line.baseline");
    if (s.format.baseline < 0.0 || s.format.baseline > full_scale) {
      r.fail("a_line.baseline", "must lie within [0, 2^bits - 1]");
    }
    s.detection.carrier_mhz = r.positive(r.require(a, "carrier_mhz", "a_line.carrier_mhz"), "a_line.carrier_mhz");
    if (s.detection.carrier_mhz >= s.format.sampling_rate_mhz / 2.0) {
      r.fail("a_line.carrier_mhz", "must be below half the sampling rate");
    }
    s.detection.threshold = r.positive(r.require(a, "threshold", "a_line.threshold"), "a_line.threshold");
    if (const json* e = r.find(a, "envelope")) {
      const std::string name = e->is_string() ? e->get<std::string>() : "";
      if (name == "rectify_lowpass") s.detection.envelope = Envelope::rectify_lowpass;
      else if (name == "analytic") s.detection.envelope = Envelope::analytic;
      else r.fail("a_line.envelope", "must be \"rectify_lowpass\" or \"analytic\", got " + e->dump());
    }
    s.window.start = r.count(r.require(a, "window_start", "a_line.window_start"), "a_line.window_start");
    s.window.width = r.count(r.require(a, "window_width", "a_line.window_width"), "a_line.window_width");
  }

  const json& frames = r.require(doc, "frames", "frames");
  if (!frames.is_array()) r.fail("frames", "must be an array");
  const double full_scale = std::ldexp(1.0, s.format.bits) - 1.0;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const std::string field = "frames[" + std::to_string(i) + "]";
    const json& f = frames[i];
    if (!f.is_object()) r.fail(field, "must be an object");
    UsFrame frame;
    frame.camera_from_marker = r.pose(r.require(f, "camera_from_marker", field + ".camera_from_marker"),
                                      field + ".camera_from_marker");
    const json* samples = r.find(f, "samples");
    const json* distance = r.find(f, "distance_mm");
    if (samples && distance) r.fail(field, "has both samples and distance_mm");
    if (!samples && !distance) r.fail(field, "needs samples (an A-line) or distance_mm");
    if (distance) {
      frame.distance_mm = r.positive(*distance, field + ".distance_mm");
    } else {
      if (!aline) r.fail("a_line", "missing (frames carry samples)");
      if (!samples->is_array()) r.fail(field + ".samples", "must be an array of integers");
      frame.samples.reserve(samples->size());
      for (std::size_t k = 0; k < samples->size(); ++k) {
        const json& v = (*samples)[k];
        // Fast path for the common case; the detailed message comes from Reader::count.
        double x;
        if (v.is_number_unsigned()) x = static_cast<double>(v.get<std::uint64_t>());
        else x = static_cast<double>(r.count(v, field + ".samples[" + std::to_string(k) + "]"));
        if (x > full_scale) {
          r.fail(field + ".samples[" + std::to_string(k) + "]",
                 "exceeds the " + std::to_string(s.format.bits) + "-bit range");
        }
        frame.samples.push_back(x);
      }
      if (r.find(f, "window_start") || r.find(f, "window_width")) {
        frame.window = parse_window(r, f, field, s.window);
      }
    }
    s.frames.push_back(std::move(frame));
  }
  if (const json* t = r.find(doc, "truth")) s.truth = *t;
  for (const char* key : {"orthosim_version", "seed", "parameters"}) {
    if (const json* v = r.find(doc, key)) s.provenance[key] = *v;
  }
  return s;
}

UsSession parse_us_session_csv(const std::string& text, const std::string& source) {
  UsSession s;
  s.source = source;
  std::istringstream in(text);
  std::string line;
  std::size_t number = 0;
  bool first = true;
  while (std::getline(in, line)) {
    ++number;
    const std::string where = source + ": line " + std::to_string(number);
    const auto hash = line.find('#');
    if (hash != std::string::npos) line.erase(hash);
    if (line.find_first_not_of(" \t\r,") == std::string::npos) continue;
    std::string cleaned = line;
    for (char& c : cleaned) {
      if (c == ',' || c == ';' || c == '\t' || c == '\r') c = ' ';
    }
    std::istringstream fields(cleaned);
    std::vector<double> values;
    std::string token;
    bool numeric = true;
    while (fields >> token) {
      // Non-finite values are refused below, by name.
      const auto v = parse_double(token, NonFinite::accept);
      if (!v) {
        numeric = false;
        break;
      }
      values.push_back(*v);
    }
    if (!numeric) {
      if (first) {  // a header of column names
        first = false;
        continue;
      }
      throw InputError(where, "non-numeric entry '" + token + "'");
    }
    first = false;
    if (values.size() != 17) {
      throw InputError(where, "expected 17 numbers (16 of camera_from_marker, row-major, and the "
                              "distance in mm), got " + std::to_string(values.size()));
    }
    Eigen::Matrix4d m;
    for (int k = 0; k < 16; ++k) m(k / 4, k % 4) = values[static_cast<std::size_t>(k)];
    UsFrame frame;
    frame.camera_from_marker = isometry_from_matrix(m, where + ": camera_from_marker");
    if (!std::isfinite(values[16]) || !(values[16] > 0.0)) {
      throw InputError(where, "distance_mm must be positive and finite");
    }
    frame.distance_mm = values[16];
    s.frames.push_back(std::move(frame));
  }
  if (s.frames.empty()) throw InputError(source, "no frames");
  return s;
}

UsSession parse_us_session(const std::string& text, const std::string& source) {
  if (std::filesystem::path(source).extension() == ".csv") return parse_us_session_csv(text, source);
  // parse_json_input, not json::parse: a number beyond double ("1e400") threw json::out_of_range
  // past the parse_error handler here, and a duplicate key was silently taken last (issue 10).
  return parse_us_session_json(parse_json_input(text, source), source);
}

UsSession read_us_session(const std::filesystem::path& path) {
  return parse_us_session(read_file(path), path.string());
}

json us_session_to_json(const UsSession& s) {
  json doc = json::object();
  doc["schema"] = kUsSessionSchema;
  doc["speed_of_sound_m_per_s"] = s.speed_of_sound_m_per_s;
  doc["sphere_radius_mm"] = s.sphere_radius_mm;
  auto vec = [](const Eigen::Vector3d& v) { return json::array({v.x(), v.y(), v.z()}); };
  if (s.cmm_offset_mm) doc["cmm_offset_mm"] = vec(*s.cmm_offset_mm);
  if (s.sphere_centre_mm) doc["sphere_centre_mm"] = vec(*s.sphere_centre_mm);
  if (!s.mechanical_points_mm.empty()) {
    json points = json::array();
    for (const auto& p : s.mechanical_points_mm) points.push_back(vec(p));
    doc["mechanical_points_mm"] = points;
  }
  bool any_samples = false;
  for (const auto& f : s.frames) any_samples = any_samples || !f.samples.empty();
  if (any_samples) {
    doc["a_line"] = {{"sampling_rate_mhz", s.format.sampling_rate_mhz},
                     {"bits", s.format.bits},
                     {"baseline", s.format.baseline},
                     {"carrier_mhz", s.detection.carrier_mhz},
                     {"threshold", s.detection.threshold},
                     {"envelope", s.detection.envelope == Envelope::analytic ? "analytic" : "rectify_lowpass"},
                     {"window_start", s.window.start},
                     {"window_width", s.window.width}};
  }
  json frames = json::array();
  for (const auto& f : s.frames) {
    json frame = {{"camera_from_marker", matrix4_to_json(f.camera_from_marker)}};
    if (f.distance_mm) {
      frame["distance_mm"] = *f.distance_mm;
    } else {
      json samples = json::array();
      for (double v : f.samples) samples.push_back(static_cast<std::int64_t>(std::llround(v)));
      frame["samples"] = std::move(samples);
      if (f.window) {
        frame["window_start"] = f.window->start;
        frame["window_width"] = f.window->width;
      }
    }
    frames.push_back(std::move(frame));
  }
  doc["frames"] = std::move(frames);
  if (!s.truth.is_null()) doc["truth"] = s.truth;
  return doc;
}

std::vector<FrameMeasurement> measure_frames(const UsSession& session, double speed_of_sound) {
  std::vector<FrameMeasurement> out;
  out.reserve(session.frames.size());
  std::vector<double> scratch;
  for (std::size_t i = 0; i < session.frames.size(); ++i) {
    const UsFrame& f = session.frames[i];
    FrameMeasurement m;
    m.index = i;
    if (f.distance_mm) {
      m.used = true;
      m.distance_mm = *f.distance_mm;
    } else {
      const Echo echo = detect_echo(f.samples, f.window.value_or(session.window), session.format,
                                    session.detection, scratch);
      m.echo = echo;
      m.used = echo.found();
      if (m.used) {
        m.distance_mm = time_of_flight_distance_mm(speed_of_sound, echo.time_of_flight_us);  // eq. 3-1
      } else {
        m.reason = to_string(echo.status);
      }
    }
    out.push_back(std::move(m));
  }
  return out;
}

std::vector<UsObservation> usable_observations(const UsSession& session,
                                               const std::vector<FrameMeasurement>& frames) {
  std::vector<UsObservation> obs;
  for (const auto& m : frames) {
    if (m.used) obs.push_back({session.frames[m.index].camera_from_marker, m.distance_mm});
  }
  return obs;
}

std::string us_session_to_csv(const UsSession& session) {
  std::ostringstream out;
  out.precision(17);
  out << "m00,m01,m02,m03,m10,m11,m12,m13,m20,m21,m22,m23,m30,m31,m32,m33,distance_mm\n";
  for (const auto& m : measure_frames(session, session.speed_of_sound_m_per_s)) {
    if (!m.used) continue;
    const Eigen::Matrix4d t = session.frames[m.index].camera_from_marker.matrix();
    for (int k = 0; k < 16; ++k) out << t(k / 4, k % 4) << ",";
    out << m.distance_mm << "\n";
  }
  return out.str();
}

SessionCalibration calibrate_session(const UsSession& session,
                                     const SessionCalibrationOptions& options) {
  SessionCalibration out;
  out.speed_of_sound_m_per_s = options.speed_of_sound_m_per_s.value_or(session.speed_of_sound_m_per_s);
  if (!(out.speed_of_sound_m_per_s > 0.0) || !std::isfinite(out.speed_of_sound_m_per_s)) {
    throw InputError(session.source, "speed of sound must be positive");
  }
  out.radius_mm = options.sphere_radius_mm.value_or(session.sphere_radius_mm);
  out.frames = measure_frames(session, out.speed_of_sound_m_per_s);
  std::map<std::string, std::size_t> reasons;
  for (const auto& m : out.frames) {
    if (m.used) ++out.frames_used; else ++reasons[m.reason];
  }
  out.frames_rejected = out.frames.size() - out.frames_used;
  const std::size_t unknowns = 3 + (options.estimate_centre ? 3 : 0) + (options.estimate_speed_scale ? 1 : 0);
  const std::size_t needed = std::max(options.min_frames, unknowns + 1);
  if (out.frames_used < needed) {
    std::string why;
    for (const auto& [reason, n] : reasons) why += (why.empty() ? "" : ", ") + std::to_string(n) + " " + reason;
    throw InputError(session.source, "only " + std::to_string(out.frames_used) + " usable frames of " +
                                         std::to_string(out.frames.size()) + " (rejected: " +
                                         (why.empty() ? "none" : why) + "); at least " +
                                         std::to_string(needed) + " needed");
  }
  const std::vector<UsObservation> obs = usable_observations(session, out.frames);

  if (options.initial_offset_mm) out.initial_offset_mm = *options.initial_offset_mm;
  else if (session.cmm_offset_mm) out.initial_offset_mm = *session.cmm_offset_mm;
  else throw InputError(session.source, "no initial offset: the session has no cmm_offset_mm; give --initial");

  // Step 1 of §3.2: the phantom centre from the mechanical probe (the "gold standard").
  if (options.sphere_centre_mm) {
    out.centre_mm = *options.sphere_centre_mm;
    out.centre_source = "option";
  } else if (session.sphere_centre_mm) {
    out.centre_mm = *session.sphere_centre_mm;
    out.centre_source = "session";
  } else if (!session.mechanical_points_mm.empty()) {
    geometry::SphereFitOptions fit_options;
    fit_options.source = session.source + ": mechanical_points_mm";
    out.centre_fit = options.free_radius_centre_fit
                         ? geometry::fit_sphere(session.mechanical_points_mm, fit_options)
                         : geometry::fit_sphere_fixed_radius(session.mechanical_points_mm, out.radius_mm,
                                                             fit_options);
    out.centre_mm = out.centre_fit->centre;
    out.centre_source = "mechanical_points";
  } else if (options.estimate_centre) {
    // No gold standard: start the joint estimate from the US points at the initial offset.
    std::vector<Eigen::Vector3d> points;
    for (const auto& o : obs) points.push_back(us_surface_point(o.camera_from_marker, out.initial_offset_mm, o.distance_mm));
    geometry::SphereFitOptions fit_options;
    fit_options.source = session.source + ": US points";
    out.centre_mm = geometry::fit_sphere_fixed_radius(points, out.radius_mm, fit_options).centre;
    out.centre_source = "us_points";
  } else {
    throw InputError(session.source, "no sphere centre: the session has neither sphere_centre_mm nor "
                                     "mechanical_points_mm; give --centre or --estimate centre");
  }

  UsCalibrationOptions lm;
  lm.source = session.source;
  lm.initial_offset_mm = out.initial_offset_mm;
  lm.sphere_centre_mm = out.centre_mm;
  lm.sphere_radius_mm = out.radius_mm;
  lm.estimate_centre = options.estimate_centre;
  lm.estimate_speed_scale = options.estimate_speed_scale;
  lm.min_observations = options.min_frames;
  lm.max_iterations = options.max_iterations;
  lm.initial_lambda = options.initial_lambda;
  lm.condition_warning = options.condition_warning;
  out.calibration = calibrate_us_probe(obs, lm);

  // The dissertation's verification: sphere-fit the US points, report eq. 3-7.
  auto refit_rms = [&](const Eigen::Vector3d& offset, double scale) {
    std::vector<Eigen::Vector3d> points;
    for (const auto& o : obs) points.push_back(us_surface_point(o.camera_from_marker, offset, scale * o.distance_mm));
    try {
      geometry::SphereFitOptions fit_options;
      fit_options.initial_centre = out.centre_mm;
      return geometry::fit_sphere_fixed_radius(points, out.radius_mm, fit_options).rms;
    } catch (const InputError&) {
      return std::numeric_limits<double>::quiet_NaN();
    }
  };
  out.rms_before_refit_mm = refit_rms(out.initial_offset_mm, 1.0);
  out.rms_after_refit_mm = refit_rms(out.calibration.offset_mm, out.calibration.speed_scale);
  return out;
}

}  // namespace orthosim::calibration
