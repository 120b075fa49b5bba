#include "orthosim/rom/motion.hpp"

#include <cmath>
#include <fmt/format.h>
#include <limits>
#include <nlohmann/json.hpp>

#include "orthosim/core/error.hpp"
#include "orthosim/core/json_input.hpp"

namespace orthosim::rom {

namespace {

JointAngles lerp(const JointAngles& a, const JointAngles& b, double t) {
  return {a.flexion_deg + t * (b.flexion_deg - a.flexion_deg),
          a.abduction_deg + t * (b.abduction_deg - a.abduction_deg),
          a.rotation_deg + t * (b.rotation_deg - a.rotation_deg)};
}

double distance(const JointAngles& a, const JointAngles& b) {
  return std::sqrt(std::pow(b.flexion_deg - a.flexion_deg, 2) +
                   std::pow(b.abduction_deg - a.abduction_deg, 2) +
                   std::pow(b.rotation_deg - a.rotation_deg, 2));
}

}  // namespace

JointAngles Motion::at(double s) const {
  if (keyframes.empty()) {
    return {start.flexion_deg + s * direction.flexion_deg,
            start.abduction_deg + s * direction.abduction_deg,
            start.rotation_deg + s * direction.rotation_deg};
  }
  if (s <= 0) return keyframes.front();
  double walked = 0;
  for (std::size_t i = 0; i + 1 < keyframes.size(); ++i) {
    const double len = distance(keyframes[i], keyframes[i + 1]);
    if (len > 0 && s <= walked + len) return lerp(keyframes[i], keyframes[i + 1], (s - walked) / len);
    walked += len;
  }
  return keyframes.back();
}

double Motion::path_length_deg() const {
  if (keyframes.empty()) return std::numeric_limits<double>::infinity();
  double total = 0;
  for (std::size_t i = 0; i + 1 < keyframes.size(); ++i) total += distance(keyframes[i], keyframes[i + 1]);
  return total;
}

const std::vector<std::string>& six_movement_names() {
  static const std::vector<std::string> names{"flexion",   "extension", "adduction",
                                              "abduction", "er90",      "ir90"};
  return names;
}

Motion builtin_motion(const std::string& name, const std::string& source) {
  Motion m;
  m.name = name;
  if (name == "flexion") {
    m.direction = {1, 0, 0};
  } else if (name == "extension") {
    m.direction = {-1, 0, 0};
  } else if (name == "adduction") {
    m.direction = {0, -1, 0};
  } else if (name == "abduction") {
    m.direction = {0, 1, 0};
  } else if (name == "er90") {
    m.start = {90, 0, 0};
    m.direction = {0, 0, -1};
  } else if (name == "ir90") {
    m.start = {90, 0, 0};
    m.direction = {0, 0, 1};
  } else if (name == "fadir") {
    // FADIR test: the hip flexed to 90° and adducted (15°, a common clinical amount), then
    // internally rotated; the reported angle is the internal rotation.
    m.start = {90, -15, 0};
    m.direction = {0, 0, 1};
  } else {
    throw InputError(source, "unknown motion '" + name +
                                 "' (expected flexion, extension, adduction, abduction, er90, "
                                 "ir90, fadir)");
  }
  return m;
}

Motion keyframe_motion(const std::string& name, const std::vector<JointAngles>& keyframes,
                       const std::string& source) {
  if (keyframes.size() < 2) {
    throw InputError(source, fmt::format("a keyframe path needs at least 2 keyframes, got {}",
                                         keyframes.size()));
  }
  for (std::size_t i = 0; i < keyframes.size(); ++i) {
    const auto& k = keyframes[i];
    if (!std::isfinite(k.flexion_deg) || !std::isfinite(k.abduction_deg) ||
        !std::isfinite(k.rotation_deg)) {
      throw InputError(source, fmt::format("keyframe {} has a non-finite angle", i));
    }
  }
  Motion m;
  m.name = name;
  m.keyframes = keyframes;
  m.limit_deg = m.path_length_deg();
  if (!(m.limit_deg > 0)) throw InputError(source, "the keyframe path has zero length");
  return m;
}

Motion parse_keyframe_path_json(const std::string& text, const std::string& source) {
  // parse_json_input, not json::parse: a number beyond double threw json::out_of_range past the
  // parse_error handler (an internal error instead of the file's name), issue 10.
  nlohmann::json doc = parse_json_input(text, source);
  std::string name = "path";
  const nlohmann::json* list = &doc;
  if (doc.is_object()) {
    if (doc.contains("name") && doc["name"].is_string()) name = doc["name"].get<std::string>();
    if (!doc.contains("keyframes")) throw InputError(source, "no \"keyframes\" array");
    list = &doc["keyframes"];
  }
  if (!list->is_array()) throw InputError(source, "\"keyframes\" is not an array");
  // nlohmann parses the bare token NaN as an error; "NaN" strings and nulls are what files carry.
  auto number = [&](const nlohmann::json& v, std::size_t i, const char* what) {
    if (!v.is_number()) {
      throw InputError(source, fmt::format("keyframe {}: {} is not a number ({})", i, what, v.dump()));
    }
    const double d = v.get<double>();
    if (!std::isfinite(d)) throw InputError(source, fmt::format("keyframe {}: {} is not finite", i, what));
    // A joint angle beyond one turn is no position of the hip; 1e300 made the path length (the
    // search limit, walked in 1° steps) infinite or astronomically long (issue 10).
    if (std::abs(d) > 360.0) {
      throw InputError(source, fmt::format("keyframe {}: {} {} is beyond ±360 degrees", i, what, d));
    }
    return d;
  };
  std::vector<JointAngles> keys;
  for (std::size_t i = 0; i < list->size(); ++i) {
    const auto& k = (*list)[i];
    JointAngles a;
    if (k.is_array()) {
      if (k.size() != 3) throw InputError(source, fmt::format("keyframe {}: expected [flexion, abduction, rotation]", i));
      a = {number(k[0], i, "flexion"), number(k[1], i, "abduction"), number(k[2], i, "rotation")};
    } else if (k.is_object()) {
      a.flexion_deg = k.contains("flexion") ? number(k["flexion"], i, "flexion") : 0.0;
      a.abduction_deg = k.contains("abduction") ? number(k["abduction"], i, "abduction") : 0.0;
      a.rotation_deg = k.contains("rotation") ? number(k["rotation"], i, "rotation") : 0.0;
    } else {
      throw InputError(source, fmt::format("keyframe {} is neither an object nor an array", i));
    }
    keys.push_back(a);
  }
  return keyframe_motion(name, keys, source);
}

}  // namespace orthosim::rom
