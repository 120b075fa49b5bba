#include "orthosim/anatomy/landmarks.hpp"

#include <cmath>
#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <sstream>

#include "orthosim/core/atomic_file.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/core/json_input.hpp"
#include "orthosim/core/parse_number.hpp"
#include "orthosim/core/transform.hpp"

namespace orthosim::anatomy {

void Landmarks::add(const std::string& name, const Eigen::Vector3d& position_mm,
                    const std::string& source) {
  if (name.empty()) throw InputError(source, "landmark with an empty label");
  if (has(name)) throw InputError(source, "duplicate landmark '" + name + "'");
  if (!position_mm.allFinite()) {
    throw InputError(source, "landmark '" + name + "' has a non-finite position");
  }
  items_.push_back({name, position_mm});
}

void Landmarks::scale(double factor) {
  for (auto& item : items_) item.position_mm *= factor;
  if (pelvic_frame_) pelvic_frame_->translation() *= factor;
}

bool Landmarks::has(const std::string& name) const { return find(name).has_value(); }

std::optional<Eigen::Vector3d> Landmarks::find(const std::string& name) const {
  for (const auto& item : items_) {
    if (item.name == name) return item.position_mm;
  }
  return std::nullopt;
}

const Eigen::Vector3d& Landmarks::at(const std::string& name) const {
  for (const auto& item : items_) {
    if (item.name == name) return item.position_mm;
  }
  throw InputError(source_, "missing landmark '" + name + "'");
}

Landmarks transformed(const Landmarks& in, const Eigen::Isometry3d& t) {
  Landmarks out;
  out.set_source(in.source());
  out.set_declared_coordinate_system(in.declared_coordinate_system());
  for (const auto& lm : in.all()) out.add(lm.name, t * lm.position_mm, in.source());
  if (in.pelvis_from_pelvic_frame()) out.set_pelvis_from_pelvic_frame(t * *in.pelvis_from_pelvic_frame());
  return out;
}

Landmarks mirrored_x(const Landmarks& in) {
  Landmarks out;
  out.set_source(in.source());
  out.set_declared_coordinate_system(in.declared_coordinate_system());
  const Eigen::Matrix3d mirror = Eigen::Vector3d(-1, 1, 1).asDiagonal();
  for (const auto& lm : in.all()) {
    std::string name = lm.name;
    if (name.size() > 2 && name.compare(name.size() - 2, 2, "_L") == 0) name.back() = 'R';
    else if (name.size() > 2 && name.compare(name.size() - 2, 2, "_R") == 0) name.back() = 'L';
    out.add(name, mirror * lm.position_mm, in.source());
  }
  if (in.pelvis_from_pelvic_frame()) {
    Eigen::Isometry3d f = *in.pelvis_from_pelvic_frame();
    f.linear() = mirror * f.linear() * mirror;  // X stays lateral, Y flips: right-handed again
    f.translation() = mirror * f.translation();
    out.set_pelvis_from_pelvic_frame(f);
  }
  return out;
}

namespace {

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

double parse_number(const std::string& field, const std::string& source, std::size_t line) {
  // Allow surrounding spaces only.
  std::string_view text = skip_leading_space(field);
  while (!text.empty() && (text.back() == ' ' || text.back() == '\t' || text.back() == '\r')) text.remove_suffix(1);
  const auto value = parse_double(text, NonFinite::accept_words);  // non-finite: refused by the caller
  if (!value) throw InputError(source, fmt::format("line {}: '{}' is not a number", line, field));
  return *value;
}

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r\"");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r\"");
  return s.substr(b, e - b + 1);
}

}  // namespace

Landmarks parse_landmarks_csv(const std::string& text, const std::string& source) {
  Landmarks result;
  result.set_source(source);
  std::istringstream in(text);
  std::string line;
  std::size_t number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (trim(line).empty() || trim(line)[0] == '#') continue;
    std::vector<std::string> fields;
    std::stringstream ls(line);
    std::string field;
    while (std::getline(ls, field, ',')) fields.push_back(field);
    if (fields.size() != 4) {
      throw InputError(source, fmt::format("line {}: expected name,x,y,z (4 fields), got {}",
                                           number, fields.size()));
    }
    const std::string name = trim(fields[0]);
    if (result.size() == 0 && (name == "name" || name == "label")) continue;  // header
    const Eigen::Vector3d p(parse_number(fields[1], source, number),
                            parse_number(fields[2], source, number),
                            parse_number(fields[3], source, number));
    result.add(name, p, source + fmt::format(": line {}", number));
  }
  if (result.size() == 0) throw InputError(source, "no landmarks");
  return result;
}

Landmarks parse_markups_json(const std::string& text, const std::string& source,
                             LandmarkReadNotes* notes) {
  // Strict reader: syntax errors, numbers beyond double (found by fuzzing) and duplicate keys.
  const nlohmann::json doc = parse_json_input(text, source);
  if (!doc.is_object() || !doc.contains("markups") || !doc["markups"].is_array()) {
    throw InputError(source, "not a Slicer markups file: no 'markups' array");
  }
  Landmarks result;
  result.set_source(source);
  bool ras = false;
  for (std::size_t m = 0; m < doc["markups"].size(); ++m) {
    const auto& markup = doc["markups"][m];
    if (!markup.is_object()) throw InputError(source, fmt::format("markups[{}] is not an object", m));
    std::string system = "LPS";
    if (markup.contains("coordinateSystem")) {
      if (!markup["coordinateSystem"].is_string()) {
        throw InputError(source, fmt::format("markups[{}].coordinateSystem is not a string", m));
      }
      system = markup["coordinateSystem"].get<std::string>();
    }
    if (system != "LPS" && system != "RAS") {
      throw InputError(source, fmt::format("markups[{}]: unknown coordinateSystem '{}'", m, system));
    }
    if (system == "RAS" && notes) {
      notes->notes.push_back(source + ": coordinateSystem RAS converted to LPS (x, y negated)");
    }
    if (markup.contains("coordinateSystem")) result.set_declared_coordinate_system("LPS");
    if (m == 0) ras = system == "RAS";
    if (!markup.contains("controlPoints")) continue;
    const auto& points = markup["controlPoints"];
    if (!points.is_array()) throw InputError(source, fmt::format("markups[{}].controlPoints is not an array", m));
    for (std::size_t i = 0; i < points.size(); ++i) {
      const auto& cp = points[i];
      const std::string where = fmt::format("markups[{}].controlPoints[{}]", m, i);
      if (!cp.is_object() || !cp.contains("label") || !cp["label"].is_string()) {
        throw InputError(source, where + " has no label");
      }
      const std::string label = cp["label"].get<std::string>();
      if (!cp.contains("position") || !cp["position"].is_array() || cp["position"].size() != 3) {
        throw InputError(source, where + " ('" + label + "') has no 3-number position");
      }
      Eigen::Vector3d p;
      for (int k = 0; k < 3; ++k) {
        const auto& v = cp["position"][static_cast<std::size_t>(k)];
        if (!v.is_number()) {
          throw InputError(source, where + " ('" + label + "') position is not numeric");
        }
        p[k] = v.get<double>();
      }
      if (system == "RAS") {
        p.x() = -p.x();
        p.y() = -p.y();
      }
      result.add(label, p, source);
    }
  }
  if (result.size() == 0) throw InputError(source, "no control points");
  if (doc.contains("orthosim")) {
    const auto& ext = doc["orthosim"];
    if (!ext.is_object()) throw InputError(source, "\"orthosim\" is not an object");
    if (ext.contains("pelvis_from_pelvic_frame")) {
      Eigen::Isometry3d frame =
          parse_matrix4_json(ext["pelvis_from_pelvic_frame"], source + ": orthosim.pelvis_from_pelvic_frame");
      if (ras) {
        // The frame's axes and origin are given in RAS like the points: map them to LPS.
        const Eigen::Matrix3d flip = Eigen::Vector3d(-1, -1, 1).asDiagonal();
        frame.linear() = flip * frame.linear();
        frame.translation() = flip * frame.translation();
      }
      result.set_pelvis_from_pelvic_frame(frame);
    }
  }
  return result;
}

Landmarks read_landmarks(const std::filesystem::path& path, LandmarkReadNotes* notes) {
  const std::string text = read_file(path);
  const std::string name = path.string();
  if (ends_with(name, ".json")) return parse_markups_json(text, name, notes);
  if (ends_with(name, ".csv") || ends_with(name, ".txt")) return parse_landmarks_csv(text, name);
  throw InputError(name, "unknown landmark format (expected .mrk.json, .json or .csv)");
}

void write_markups_json(const std::filesystem::path& path, const Landmarks& landmarks) {
  nlohmann::json points = nlohmann::json::array();
  int id = 1;
  for (const auto& lm : landmarks.all()) {
    points.push_back({{"id", std::to_string(id++)},
                      {"label", lm.name},
                      {"position", {lm.position_mm.x(), lm.position_mm.y(), lm.position_mm.z()}},
                      {"positionStatus", "defined"}});
  }
  nlohmann::json doc = {
      {"@schema",
       "https://raw.githubusercontent.com/slicer/slicer/master/Modules/Loadable/Markups/Resources/"
       "Schema/markups-schema-v1.0.3.json#"},
      {"markups",
       {{{"type", "Fiducial"}, {"coordinateSystem", "LPS"}, {"coordinateUnits", "mm"},
         {"controlPoints", points}}}}};
  write_text_atomically(path, doc.dump(2) + "\n");
}

void write_landmarks_csv(const std::filesystem::path& path, const Landmarks& landmarks) {
  std::string text = "name,x,y,z\n";
  for (const auto& lm : landmarks.all()) {
    text += fmt::format("{},{:.17g},{:.17g},{:.17g}\n", lm.name, lm.position_mm.x(),
                        lm.position_mm.y(), lm.position_mm.z());
  }
  write_text_atomically(path, text);
}

}  // namespace orthosim::anatomy
