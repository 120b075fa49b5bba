#include "orthosim/report/sections.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include <fstream>
#include <map>
#include <optional>
#include <sstream>

#include "orthosim/anatomy/frames.hpp"
#include "orthosim/core/atomic_file.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/core/parse_number.hpp"
#include "orthosim/core/transform.hpp"
#include "orthosim/mesh/io.hpp"
#include "orthosim/report/json_tables.hpp"
#include "orthosim/report/svg.hpp"
#include "orthosim/report/viewer.hpp"
#include "orthosim/resection/metrics.hpp"
#include "orthosim/rom/rom_output.hpp"

namespace orthosim::report {

std::vector<OutputDocument*> OutputSet::with_schema(const std::string& prefix) {
  std::vector<OutputDocument*> found;
  for (auto& d : documents) {
    if (d.schema.rfind(prefix, 0) == 0) found.push_back(&d);
  }
  return found;
}

namespace {

std::string section_id(const std::string& path) {
  std::string id = "out-";
  for (char c : path) id += std::isalnum(static_cast<unsigned char>(c)) ? c : '-';
  return id;
}

double number(const nlohmann::json& j, const char* key, double fallback = std::nan("")) {
  return j.is_object() && j.contains(key) && j[key].is_number() ? j[key].get<double>() : fallback;
}

std::string mean_sd(const nlohmann::json& mean, const nlohmann::json& sd, const char* key) {
  return fmt::format("{} ± {}", format_number(number(mean, key)), format_number(number(sd, key)));
}

std::string from_file(const OutputDocument& doc) {
  return "<p class=\"note\">From " + escape_xml(doc.relative_path) + ".</p>";
}

// Demo stage timings (summary.json of `orthosim demo`).
Section summary_section(OutputDocument& doc) {
  doc.used = true;
  std::string html;
  if (doc.json.contains("timing_s") && doc.json["timing_s"].is_array()) {
    std::vector<std::vector<std::string>> rows;
    for (const auto& t : doc.json["timing_s"]) {
      rows.push_back({t.value("stage", ""), t.value("description", ""), format_number(number(t, "seconds"))});
    }
    rows.push_back({"total", "", format_number(number(doc.json, "total_s"))});
    html += html_table({"stage", "what", "seconds"}, rows, "stage-timings");
  }
  html += html_paragraph(fmt::format("Seed {}{}.", doc.json.value("seed", 0),
                                     doc.json.value("quick", false) ? ", quick mode (smaller phantoms, fewer Monte-Carlo iterations)" : ""),
                         "note");
  return {"summary", "Summary", html + from_file(doc)};
}

// Tables 5-2 and 5-3 analogues (`orthosim verify impingement`).
Section verification_section(OutputSet& outputs) {
  std::string html;
  for (auto* doc : outputs.with_schema("orthosim.verify_impingement_precision")) {
    doc->used = true;
    const auto& j = doc->json;
    std::vector<std::vector<std::string>> rows;
    int k = 1;
    for (const auto& t : j.value("tests", nlohmann::json::array())) {
      rows.push_back({fmt::format("test {}", k++), format_number(number(t, "distance_error_mm")),
                      format_number(number(t, "angular_error_deg")), format_number(number(t, "detected_poses"))});
    }
    const auto& mean = j.value("mean", nlohmann::json::object());
    const auto& sd = j.value("sd", nlohmann::json::object());
    rows.push_back({"mean ± SD", mean_sd(mean, sd, "distance_error_mm"), mean_sd(mean, sd, "angular_error_deg"),
                    mean_sd(mean, sd, "detected_poses")});
    if (j.contains("dissertation")) {
      const auto& d = j["dissertation"];
      const auto pair = [&](const char* key) {
        return d.contains(key) && d[key].is_array() && d[key].size() == 2
                   ? fmt::format("{} ± {}", format_number(d[key][0].get<double>()), format_number(d[key][1].get<double>()))
                   : std::string("—");
      };
      rows.push_back({"dissertation (Table 5-2)", pair("distance_error_mm"), pair("angular_error_deg"), ""});
    }
    html += "<h3>Precision (Table 5-2 analogue)</h3>" +
            html_table({"", "contact location error (mm)", "angular error (deg)", "poses detected"}, rows,
                       "verification-precision") +
            from_file(*doc);
  }
  for (auto* doc : outputs.with_schema("orthosim.verify_impingement_accuracy")) {
    doc->used = true;
    const auto& j = doc->json;
    std::vector<std::vector<std::string>> rows;
    for (const char* category : {"far", "close", "contact"}) {
      long tp = 0, tn = 0, fp = 0, fn = 0;
      for (const auto& t : j.value("tests", nlohmann::json::array())) {
        if (!t.contains(category)) continue;
        tp += t[category].value("TP", 0L);
        tn += t[category].value("TN", 0L);
        fp += t[category].value("FP", 0L);
        fn += t[category].value("FN", 0L);
      }
      const double ours = number(j.value("accuracy_percent", nlohmann::json::object()), category);
      const double theirs = number(j.value("dissertation_accuracy_percent", nlohmann::json::object()), category);
      rows.push_back({category, std::to_string(tp), std::to_string(tn), std::to_string(fp), std::to_string(fn),
                      format_number(ours), format_number(theirs)});
    }
    html += "<h3>Accuracy (Table 5-3 analogue)</h3>" +
            html_table({"category", "TP", "TN", "FP", "FN", "accuracy (%)", "dissertation (%)"}, rows,
                       "verification-accuracy") +
            from_file(*doc);
  }
  return {"verification", "Impingement detection verified in silico (Tables 5-2, 5-3)", html};
}

// Chapter-4 registration study (`orthosim register study`): table and charts per group.
Section registration_section(OutputDocument& doc) {
  doc.used = true;
  const auto& experiments = doc.json.value("experiments", nlohmann::json::array());
  std::vector<std::vector<std::string>> rows;
  std::vector<std::string> groups;
  for (const auto& e : experiments) {
    const auto& c = e.value("consistency_2sd", nlohmann::json::object());
    const auto& t = c.value("translation_mm", nlohmann::json::object());
    const auto& r = c.value("rotation_deg", nlohmann::json::object());
    const auto& tre = e.value("tre_mm", nlohmann::json::object());
    rows.push_back({e.value("group", ""), e.value("name", ""), format_number(number(e, "points")),
                    format_number(number(e, "accuracy_rms_mm")), format_number(number(t, "all")),
                    format_number(number(r, "all")), format_number(number(tre, "mean")), format_number(number(tre, "p95"))});
    if (std::find(groups.begin(), groups.end(), e.value("group", "")) == groups.end()) groups.push_back(e.value("group", ""));
  }
  std::string html = html_table({"group", "experiment", "points", "accuracy RMS (mm)", "2SD translation (mm)",
                                 "2SD rotation (deg)", "TRE mean (mm)", "TRE p95 (mm)"},
                                rows, "registration-study");
  html += "<div class=\"charts\">";
  for (const auto& g : groups) {
    std::vector<std::string> names;
    Series rms{"accuracy RMS (mm)", {}}, t2sd{"2SD translation (mm)", {}}, r2sd{"2SD rotation (deg)", {}},
        tre{"TRE mean (mm)", {}};
    for (const auto& e : experiments) {
      if (e.value("group", "") != g) continue;
      names.push_back(e.value("name", ""));
      const auto& c = e.value("consistency_2sd", nlohmann::json::object());
      rms.values.push_back(number(e, "accuracy_rms_mm"));
      t2sd.values.push_back(number(c.value("translation_mm", nlohmann::json::object()), "all"));
      r2sd.values.push_back(number(c.value("rotation_deg", nlohmann::json::object()), "all"));
      tre.values.push_back(number(e.value("tre_mm", nlohmann::json::object()), "mean"));
    }
    html += svg_bar_chart(names, {rms, t2sd, r2sd, tre},
                          {.title = "Registration study: " + g, .y_label = "mm / degrees", .width = 520, .height = 300});
  }
  html += "</div>";
  html += html_paragraph(
      "Accuracy is the mean final ICP RMS; consistency is 2 SD of the registration error over the Monte-Carlo "
      "iterations (Figs. 4-8, 4-9); TRE is the target registration error at the head–neck junction, the "
      "number that tells how well the resection will be placed (§4.4).",
      "note");
  return {"registration", "Registration point-pattern study (chapter 4)", html + from_file(doc)};
}

std::string vec3(const nlohmann::json& v) {
  if (!v.is_array() || v.size() != 3) return "—";
  return fmt::format("({}, {}, {})", format_number(v[0].get<double>()), format_number(v[1].get<double>()),
                     format_number(v[2].get<double>()));
}

// A-mode ultrasound calibration (`orthosim calibrate us`): Tables 3-2 and 3-3 analogues and the
// residuals before/after of each session.
Section calibration_section(OutputDocument& doc) {
  doc.used = true;
  const auto& j = doc.json;
  std::string html = html_paragraph(fmt::format(
      "Calibrated transducer offset {} mm (standard errors {} mm), RMS {} → {} mm over {} frames ({} rejected), {} LM iterations.",
      vec3(j.value("offset_mm", nlohmann::json())), vec3(j.value("offset_std_mm", nlohmann::json())),
      format_number(number(j, "rms_before_mm")), format_number(number(j, "rms_after_mm")),
      format_number(number(j, "frames_used")), format_number(number(j, "frames_rejected")),
      format_number(number(j, "iterations"))));
  const auto sessions = j.value("sessions", nlohmann::json::array());
  if (!sessions.empty()) {
    std::vector<std::vector<std::string>> rows;
    std::vector<std::string> names;
    Series before{"RMS before (mm)", {}}, after{"RMS after (mm)", {}};
    int k = 1;
    for (const auto& s : sessions) {
      const std::string name = fmt::format("session {}", k++);
      names.push_back(name);
      before.values.push_back(number(s, "rms_before_mm"));
      after.values.push_back(number(s, "rms_after_mm"));
      rows.push_back({name, format_number(number(s, "rms_before_mm")), format_number(number(s, "rms_after_mm")),
                      vec3(s.value("offset_mm", nlohmann::json())), vec3(s.value("truth_offset_mm", nlohmann::json())),
                      format_number(number(s, "offset_error_norm_mm")), format_number(number(s, "frames_used"))});
    }
    if (j.contains("repeatability")) {
      const auto& r = j["repeatability"];
      const auto& t2 = r.value("table_3_2", nlohmann::json::object());
      const auto& t3 = r.value("table_3_3", nlohmann::json::object());
      rows.push_back({"mean", format_number(number(t2, "rms_before_mean_mm")), format_number(number(t2, "rms_after_mean_mm")),
                      vec3(t3.value("mean_mm", nlohmann::json())), "", "", ""});
      rows.push_back({"SD", format_number(number(t2, "rms_before_sd_mm")), format_number(number(t2, "rms_after_sd_mm")),
                      vec3(t3.value("sd_mm", nlohmann::json())), "", "", ""});
    }
    html += html_table({"session", "RMS before (mm)", "RMS after (mm)", "calibrated offset (mm)", "true offset (mm)",
                        "offset error (mm)", "frames used"},
                       rows, "calibration-sessions");
    html += svg_bar_chart(names, {before, after},
                          {.title = "Calibration residuals before / after LM (Table 3-2 analogue)", .y_label = "RMS (mm)"});
  }
  return {"calibration", "A-mode ultrasound probe calibration (chapter 3)", html + from_file(doc)};
}

namespace fs = std::filesystem;

// A path recorded in an output: as written (absolute, or relative to where the command ran),
// else relative to the report's root or to the output's own folder.
std::optional<fs::path> resolve(const std::string& recorded, const fs::path& root, const fs::path& doc_dir) {
  std::error_code ec;
  for (const fs::path& candidate : {fs::path(recorded), root / recorded, doc_dir / recorded, doc_dir / fs::path(recorded).filename()}) {
    if (fs::is_regular_file(candidate, ec)) return candidate;
  }
  return std::nullopt;
}

std::optional<mesh::TriangleMesh> load_mesh(const std::optional<fs::path>& path) {
  if (!path) return std::nullopt;
  try {
    return mesh::read_mesh(*path);
  } catch (const Error&) {
    return std::nullopt;  // the report shows what it can; the tables do not need the mesh
  }
}

std::string input_path(const nlohmann::json& doc, const char* role) {
  if (!doc.contains("inputs") || !doc["inputs"].is_object() || !doc["inputs"].contains(role)) return "";
  return doc["inputs"][role].value("path", "");
}

// The array under `key`, or an empty one (by reference: pointers into it stay valid).
const nlohmann::json& array_at(const nlohmann::json& doc, const char* key) {
  static const nlohmann::json empty = nlohmann::json::array();
  return doc.is_object() && doc.contains(key) && doc[key].is_array() ? doc[key] : empty;
}

const nlohmann::json* find_motion(const nlohmann::json& rom, const std::string& name) {
  for (const auto& m : array_at(rom, "motions")) {
    if (m.value("name", "") == name) return &m;
  }
  return nullptr;
}

// The run's label: the folder the rom.json lies in ("healthy", "cam"), or the file name.
std::string run_label(const OutputDocument& doc) {
  const fs::path p(doc.relative_path);
  return p.has_parent_path() ? p.parent_path().filename().string() : p.stem().string();
}

// Contacts of `movement` from the contacts.csv beside rom.json, pelvic-frame coordinates.
std::vector<Eigen::Vector3d> read_contacts(const fs::path& csv, const std::string& movement) {
  std::vector<Eigen::Vector3d> points;
  std::ifstream in(csv);
  std::string line;
  std::getline(in, line);  // header
  for (std::size_t number = 2; std::getline(in, line); ++number) {
    std::stringstream ls(line);
    std::string name, x, y, z;
    if (!std::getline(ls, name, ',') || name != movement) continue;
    if (std::getline(ls, x, ',') && std::getline(ls, y, ',') && std::getline(ls, z, ',')) {
      const auto px = parse_double(x, NonFinite::accept_words), py = parse_double(y, NonFinite::accept_words),
                 pz = parse_double(z, NonFinite::accept_words);
      if (!px || !py || !pz) {
        throw InputError(csv.string(), fmt::format("line {}: '{},{},{}' is not a contact point", number, x, y, z));
      }
      points.emplace_back(*px, *py, *pz);
    }
  }
  return points;
}

// The frames of a rom.json, enough to pose the femur as the ROM run did.
std::optional<anatomy::HipFrames> frames_of(const nlohmann::json& rom, const std::string& source) {
  try {
    const auto& f = rom.at("frames");
    anatomy::HipFrames frames;
    frames.side = f.value("side", "left") == "right" ? anatomy::Side::right : anatomy::Side::left;
    frames.pelvis_from_pelvic_frame = parse_matrix4_json(f.at("pelvis_from_pelvic_frame"), source);
    frames.femur_from_femoral_frame = parse_matrix4_json(f.at("femur_from_femoral_frame"), source);
    return frames;
  } catch (const std::exception&) {
    return std::nullopt;
  }
}

// Range of motion (`orthosim rom`): Table 5-5 side by side, a chart, the ROM map, and a 3-D view
// of the first impingement of the chosen movement on the last run (the cam hip in the demo).
Section rom_section(OutputSet& outputs, ReportContext& context) {
  auto runs = outputs.with_schema("orthosim.rom");
  // The reference run (a folder named "healthy") first, so differences read "this − healthy"
  // and the 3-D view shows the pathological hip.
  std::stable_sort(runs.begin(), runs.end(), [](const OutputDocument* a, const OutputDocument* b) {
    return (run_label(*a) == "healthy") > (run_label(*b) == "healthy");
  });
  std::vector<std::string> labels;
  for (auto* r : runs) {
    r->used = true;
    labels.push_back(run_label(*r));
  }
  std::vector<std::string> movements;
  for (const auto& m : array_at(runs.front()->json, "motions")) movements.push_back(m.value("name", ""));
  std::vector<std::string> headers = {"movement"};
  for (const auto& l : labels) {
    headers.push_back(l + " ROM (deg)");
    headers.push_back(l + " 1° steps");
  }
  if (runs.size() == 2) headers.push_back(labels[1] + " − " + labels[0] + " (deg)");
  headers.push_back(labels.back() + " clock");
  headers.push_back(labels.back() + " structures");
  std::vector<std::vector<std::string>> rows;
  std::vector<Series> series;
  for (const auto& l : labels) series.push_back({l, {}});
  for (const auto& name : movements) {
    std::vector<std::string> row = {rom::movement_title(name)};
    std::vector<double> values;
    for (std::size_t k = 0; k < runs.size(); ++k) {
      const nlohmann::json* m = find_motion(runs[k]->json, name);
      const double v = m ? number(*m, "rom_deg") : std::nan("");
      const bool impinged = m && m->value("impinged", true);
      row.push_back(impinged ? format_number(v) : "> " + format_number(v));
      row.push_back(m ? format_number(number(*m, "rom_deg_seed_steps")) : "—");
      series[k].values.push_back(v);
      values.push_back(v);
    }
    if (runs.size() == 2) row.push_back(format_number(values[1] - values[0]));
    const nlohmann::json* last = find_motion(runs.back()->json, name);
    std::string clock = "—", structures = "no impingement";
    if (last && last->contains("impingement") && (*last)["impingement"].is_object()) {
      const auto& imp = (*last)["impingement"];
      clock = imp.value("clock", "—");
      structures.clear();
      for (const auto& st : imp.value("structures", nlohmann::json::array())) {
        structures += (structures.empty() ? "" : "; ") + st.get<std::string>();
      }
    }
    if (last && last->value("start_impinging", false)) structures = "the start pose already impinges";
    row.push_back(clock);
    row.push_back(structures);
    rows.push_back(std::move(row));
  }
  std::string html = html_table(headers, rows, "rom-table");
  // What each run warned about and how its frames were made: on real inputs these matter as much
  // as the numbers (a one-hip-bone pelvic frame, a femur without epicondyles, an overlap).
  for (auto* r : runs) {
    const std::string who = runs.size() > 1 ? run_label(*r) + ": " : "";
    for (const auto& w : array_at(r->json, "warnings")) {
      if (w.is_string()) html += html_paragraph(who + "warning: " + w.get<std::string>(), "warn");
    }
    for (const auto& n : array_at(r->json, "notes")) {
      if (n.is_string()) html += html_paragraph(who + n.get<std::string>(), "note");
    }
    if (r->json.contains("frames") && r->json["frames"].is_object()) {
      const auto& f = r->json["frames"];
      std::string made;
      if (f.contains("pelvic_frame") && f["pelvic_frame"].is_object())
        made += "pelvic frame: " + f["pelvic_frame"].value("description", "?");
      if (f.contains("femoral_frame") && f["femoral_frame"].is_object())
        made += "; femoral frame: " + f["femoral_frame"].value("description", "?");
      if (r->json.contains("centres") && r->json["centres"].is_object()) {
        const auto& c = r->json["centres"];
        made += fmt::format("; rotation about the {} centre (HC and FHC {} mm apart)", c.value("used", "?"),
                            format_number(number(c, "distance_mm")));
      }
      if (!made.empty()) html += html_paragraph(who + made + ".", "note");
    }
  }
  html += html_paragraph(
      "ROM is the refined angle of first bony contact (touching threshold in the run's parameters; exact "
      "narrow phase); \"1° steps\" is the dissertation's method, the last free whole step (Table 5-5). "
      "Clock: acetabular clock face, 12 o'clock superior, 3 o'clock anterior on both sides.",
      "note");
  std::vector<std::string> titles;
  for (const auto& n : movements) titles.push_back(n);
  html += "<div class=\"charts\">" +
          svg_bar_chart(titles, series, {.title = "Range of motion per movement", .y_label = "degrees", .width = 640});
  // ROM maps written beside a rom.json (map.svg) are inlined as they are.
  for (auto* r : runs) {
    const fs::path dir = (outputs.root / r->relative_path).parent_path();
    std::error_code ec;
    if (fs::is_regular_file(dir / "map.svg", ec)) {
      std::string svg = read_file(dir / "map.svg");
      const auto start = svg.find("<svg");
      if (start != std::string::npos) html += "<figure>" + svg.substr(start) + "<figcaption>ROM map, " +
                                              escape_xml(run_label(*r)) + " hip (map.csv beside rom.json)</figcaption></figure>";
    }
  }
  html += "</div>";
  // 3-D view at the first impingement of ir90 (or the first impinging movement) on the last run.
  if (context.include_3d) {
    OutputDocument& run = *runs.back();
    const fs::path doc_dir = (outputs.root / run.relative_path).parent_path();
    const auto pelvis = load_mesh(resolve(input_path(run.json, "pelvis"), outputs.root, doc_dir));
    const auto femur = load_mesh(resolve(input_path(run.json, "femur"), outputs.root, doc_dir));
    const auto frames = frames_of(run.json, run.relative_path);
    const nlohmann::json* chosen = find_motion(run.json, "ir90");
    if (!chosen || !chosen->value("impinged", false)) {
      chosen = nullptr;
      for (const auto& m : array_at(run.json, "motions")) {
        if (m.value("impinged", false) && m.contains("impingement") && m["impingement"].is_object()) {
          chosen = &m;
          break;
        }
      }
    }
    if (pelvis && femur && frames && chosen && (*chosen)["impingement"].is_object()) {
      const auto& a = (*chosen)["impingement"]["angles"];
      const anatomy::JointAngles angles{number(a, "flexion_deg", 0), number(a, "abduction_deg", 0), number(a, "rotation_deg", 0)};
      const Eigen::Isometry3d pelvis_from_femur = frames->pelvis_from_femur(angles);
      std::vector<Eigen::Vector3d> contacts;
      for (const auto& p : read_contacts(doc_dir / "contacts.csv", chosen->value("name", ""))) {
        contacts.push_back(frames->pelvis_from_pelvic_frame * p);
      }
      ++context.viewers;
      html += "<h3>First impingement in 3-D</h3>" +
              viewer_figure("rom-view",
                            fmt::format("{} hip at the first impingement of {} ({} deg): pelvis, femur and the contact points",
                                        run_label(run), rom::movement_title(chosen->value("name", "")),
                                        format_number(number(*chosen, "rom_deg"))),
                            {{"pelvis", &*pelvis, Eigen::Isometry3d::Identity(), {0.86f, 0.80f, 0.70f, 1.0f}, {}},
                             {"femur", &*femur, pelvis_from_femur, {0.55f, 0.72f, 0.92f, 1.0f}, {}}},
                            {{"contacts", contacts, {0.9f, 0.1f, 0.1f, 1.0f}, 5.0f}},
                            ViewerFocus{frames->pelvis_from_pelvic_frame.translation(), 90.0});
    }
  }
  std::string files;
  for (auto* r : runs) files += (files.empty() ? "" : ", ") + r->relative_path;
  return {"rom", "Range of motion and impingement (Table 5-5)", html + "<p class=\"note\">From " + escape_xml(files) + ".</p>"};
}

// The femoral head and the resection in view: a whole femur's bounding box would put the
// camera at mid-shaft.
ViewerFocus joint_focus(const nlohmann::json& resection, const mesh::TriangleMesh& volume) {
  Eigen::AlignedBox3d box;
  for (const auto& v : volume.vertices) box.extend(v);
  ViewerFocus f;
  f.centre = box.center();
  double head_radius = 25.0;
  if (resection.contains("neck_axis") && resection["neck_axis"].is_object()) {
    const auto& n = resection["neck_axis"];
    const auto& c = n.value("head_centre_mm", nlohmann::json::array());
    if (c.is_array() && c.size() == 3 && c[0].is_number() && c[1].is_number() && c[2].is_number()) {
      f.centre = 0.5 * (f.centre + Eigen::Vector3d(c[0].get<double>(), c[1].get<double>(), c[2].get<double>()));
    }
    head_radius = number(n, "head_radius_mm", head_radius);
  }
  f.radius_mm = std::max(3.0 * head_radius, 0.5 * box.diagonal().norm() + 20.0);
  return f;
}

// The "metrics" object of resection.json (resection/metrics.hpp): before/after pairs.
std::string resection_pair_cell(const nlohmann::json& pair, const char* which) {
  return pair.is_object() ? format_number(number(pair, which)) : "—";
}

std::string resection_mm(double v) { return std::isfinite(v) ? fmt::format("{:.1f}", v) : "—"; }

// Safety and shape rows from "metrics": alpha, offsets, neck sections, depth.
std::vector<std::vector<std::string>> resection_metric_rows(const nlohmann::json& m) {
  std::vector<std::vector<std::string>> rows;
  auto pair_row = [&](const std::string& label, const nlohmann::json& pair) {
    rows.push_back({label, resection_pair_cell(pair, "before"), resection_pair_cell(pair, "after")});
  };
  auto at = [](const nlohmann::json& j, const char* key) -> const nlohmann::json& {
    static const nlohmann::json none;
    return j.is_object() && j.contains(key) ? j[key] : none;
  };
  const auto& alpha = at(m, "alpha");
  if (alpha.is_object()) {
    const auto& clock = at(alpha, "max_clock");
    pair_row(fmt::format("alpha angle, maximum (deg; at {} → {})", clock.is_object() ? clock.value("before", std::string("?")) : "?",
                         clock.is_object() && clock["after"].is_string() ? clock["after"].get<std::string>() : "?"),
             at(alpha, "max_deg"));
  }
  const auto& ant = at(m, "anterior");
  if (ant.is_object()) {
    pair_row("alpha angle at 3:00, anterior (deg)", at(ant, "alpha_deg"));
    pair_row("head–neck offset at 3:00 (mm)", at(ant, "offset_mm"));
    pair_row("offset ratio at 3:00 (Eijer: ≈ 0.21 normal, 0.13 impinging)", at(ant, "offset_ratio"));
  }
  const auto& ns = at(m, "neck_sections");
  if (ns.is_object()) {
    const auto& j = at(ns, "at_junction");
    pair_row(fmt::format("neck section at the junction, {} mm from the head centre (mm²)", resection_mm(number(j, "distance_mm"))),
             at(j, "area_mm2"));
    const auto& mins = at(ns, "minimum_beyond_junction");
    if (mins.is_object()) {
      const auto& b = at(mins, "before");
      const auto& a = at(mins, "after");
      rows.push_back({fmt::format("smallest neck section beyond the junction (mm²; at {} → {} mm)", resection_mm(number(b, "distance_mm")),
                                  resection_mm(number(a, "distance_mm"))),
                      resection_pair_cell(at(b, "area_mm2"), "before"), resection_pair_cell(at(a, "area_mm2"), "after")});
    }
    int k = 1;
    for (const auto& r : at(ns, "at_regions").is_array() ? at(ns, "at_regions") : nlohmann::json::array()) {
      pair_row(fmt::format("neck section through region {}, {} mm (mm²)", k++, resection_mm(number(r, "distance_mm"))), at(r, "area_mm2"));
    }
  }
  const auto& depth = at(m, "depth");
  if (depth.is_object())
    rows.push_back({"deepest cut below the original surface (mm)", "0", format_number(number(depth, "max_mm"))});
  return rows;
}

// Alpha angle per clock position, before and after, as a line over the clock (12:00 → 11:30).
std::string resection_alpha_chart(const nlohmann::json& m) {
  if (!m.contains("clocks") || !m["clocks"].is_array() || m["clocks"].empty()) return "";
  std::vector<double> xs;
  Series before{"before", {}}, after{"after", {}};
  for (const auto& c : m["clocks"]) {
    xs.push_back(number(c, "clock_h", std::nan("")));
    const auto& a = c.contains("alpha_deg") ? c["alpha_deg"] : nlohmann::json();
    before.values.push_back(number(a, "before"));
    after.values.push_back(number(a, "after"));
  }
  return "<figure>" +
         svg_line_chart(xs, {before, after}, "clock position (hours: 0 = 12 superior, 3 anterior, 6 inferior, 9 posterior)",
                        {.title = "Alpha angle per clock position, before and after the resection", .y_label = "alpha (deg)"}) +
         "<figcaption>Nötzli's alpha angle in radial planes about the pre-operative neck axis, both femurs measured "
         "in the pre-operative head sphere.</figcaption></figure>";
}

// Resection plan (`orthosim resect`): regions, closed loop, safety numbers and a 3-D view of the
// resection on the femur (the depth map when femur_resected_depth.ply is there). A plan whose
// target is not reached says so first.
Section resection_section(OutputDocument& doc, const fs::path& root, ReportContext& context) {
  doc.used = true;
  const auto& j = doc.json;
  std::string html;
  std::vector<std::string> short_rows;
  for (const auto& c : j.value("closed_loop", nlohmann::json::array()))
    if (c.is_object() && c.contains("reached") && c["reached"].is_boolean() && !c["reached"].get<bool>())
      short_rows.push_back(fmt::format("{} reaches {}° of the target {}°", rom::movement_title(c.value("motion", "")),
                                       format_number(number(c, "after_deg")), format_number(number(c, "target_deg"))));
  const bool not_reached = (j.contains("reached") && j["reached"].is_boolean() && !j["reached"].get<bool>()) || !short_rows.empty();
  if (not_reached) {
    std::string list;
    for (const auto& r : short_rows) list += (list.empty() ? "" : "; ") + r;
    html += "<p class=\"warn banner\" id=\"resection-not-reached\"><strong>Target not reached.</strong> " +
            escape_xml(list.empty() ? "The plan does not reach its target (resection.json: reached = false)." : list + ".") +
            " This plan is not a solution; see the messages below.</p>";
  }
  html += html_paragraph(fmt::format(
      "Method: {}. Total resection volume {} mm³ in {} region(s).", j.value("method", "?"),
      format_number(number(j, "total_volume_mm3")), j.value("regions", nlohmann::json::array()).size()));
  for (const auto& m : j.value("messages", nlohmann::json::array()))
    if (m.is_string()) html += html_paragraph(m.get<std::string>());
  std::vector<std::vector<std::string>> regions;
  int k = 1;
  for (const auto& r : j.value("regions", nlohmann::json::array())) {
    regions.push_back({fmt::format("region {}", k++), format_number(number(r, "volume_mm3")),
                       format_number(number(r, "max_depth_mm")), r.value("clock", "—")});
  }
  if (j.contains("slivers") && j["slivers"].is_object() && j["slivers"].value("count", 0) > 0) {
    regions.push_back({fmt::format("{} slivers (each below {} mm³)", j["slivers"].value("count", 0),
                                   format_number(number(j["slivers"], "below_mm3"))),
                       format_number(number(j["slivers"], "volume_mm3")), "—", "—"});
  }
  if (!regions.empty()) html += html_table({"region", "volume (mm³)", "max depth (mm)", "clock"}, regions, "resection-regions");
  std::vector<std::vector<std::string>> loop;
  bool any_reached_key = false;
  for (const auto& c : j.value("closed_loop", nlohmann::json::array()))
    any_reached_key = any_reached_key || (c.is_object() && c.contains("reached") && c["reached"].is_boolean());
  for (const auto& c : j.value("closed_loop", nlohmann::json::array())) {
    std::vector<std::string> row{rom::movement_title(c.value("motion", "")), format_number(number(c, "target_deg")),
                                 format_number(number(c, "before_deg")), format_number(number(c, "after_deg"))};
    if (any_reached_key)
      row.push_back(c.contains("reached") && c["reached"].is_boolean() ? (c["reached"].get<bool>() ? "yes" : "NO") : "—");
    loop.push_back(row);
  }
  if (!loop.empty()) {
    std::vector<std::string> headers{"movement", "target (deg)", "before (deg)", "after (deg)"};
    if (any_reached_key) headers.push_back("target reached");
    html += "<h3>Closed loop: ROM re-simulated on the resected femur</h3>" + html_table(headers, loop, "resection-closed-loop");
  }
  const bool has_metrics = j.contains("metrics") && j["metrics"].is_object();
  std::vector<std::vector<std::string>> safety;
  if (has_metrics) {
    safety = resection_metric_rows(j["metrics"]);
  } else {  // resection.json written before the metrics
    for (const char* key : {"alpha_deg", "neck_area_mm2"}) {
      if (j.contains(key) && j[key].is_object()) {
        safety.push_back({key == std::string("alpha_deg") ? "alpha angle (deg)" : "minimum neck cross-section (mm²)",
                          format_number(number(j[key], "before")), format_number(number(j[key], "after"))});
      }
    }
    if (j.contains("alpha_at_resection_deg") && j["alpha_at_resection_deg"].is_object()) {
      const auto& a = j["alpha_at_resection_deg"];
      safety.push_back({fmt::format("alpha angle at {} o'clock (deg)", a.value("clock", "?")),
                        format_number(number(a, "before")), format_number(number(a, "after"))});
    }
  }
  if (!safety.empty()) html += "<h3>Safety and shape</h3>" + html_table({"", "before", "after"}, safety, "resection-safety");
  if (has_metrics) {
    const auto& m = j["metrics"];
    html += resection_alpha_chart(m);
    if (m.contains("unchanged_by_construction") && m["unchanged_by_construction"].is_array() &&
        !m["unchanged_by_construction"].empty()) {
      std::string items;
      for (const auto& u : m["unchanged_by_construction"])
        if (u.is_string()) items += "<li>" + escape_xml(u.get<std::string>()) + "</li>";
      html += "<p>Figures that cannot change by construction:</p><ul id=\"resection-unchanged\">" + items + "</ul>";
    }
  }
  if (context.include_3d) {
    const fs::path dir = (root / doc.relative_path).parent_path();
    const auto femur = load_mesh(resolve("femur_resected.stl", root, dir));
    const auto volume = load_mesh(resolve("resection.stl", root, dir));
    std::optional<resection::DepthMesh> depth;
    if (const auto path = resolve("femur_resected_depth.ply", root, dir)) {
      try {
        depth = resection::read_depth_ply(*path);
      } catch (const Error&) {
        depth.reset();  // the plain view below
      }
    }
    const std::string id = j.value("method", "volume") == "volume" ? "resection-view" : "resection-view-" + j.value("method", "");
    if (depth && !depth->mesh.triangles.empty()) {
      double max_depth = 0;
      for (float d : depth->depth_mm) max_depth = std::max(max_depth, static_cast<double>(d));
      ViewerMesh v{"resected femur, coloured by depth", &depth->mesh, Eigen::Isometry3d::Identity(), {0.86f, 0.80f, 0.70f, 1.0f}, {}};
      v.vertex_rgb.reserve(depth->depth_mm.size());
      for (float d : depth->depth_mm) v.vertex_rgb.push_back(resection::depth_colour(d, max_depth));
      const auto shallow = resection::depth_colour(1e-2, 1.0), deep = resection::depth_colour(max_depth, max_depth);
      ++context.viewers;
      html += "<h3>Depth of the resection on the femur</h3>" +
              viewer_figure(id,
                            fmt::format("Resected femur coloured by the depth of the cut below the original surface: bone "
                                        "colour untouched, yellow just below, dark red at the deepest {} mm (femur coordinates)",
                                        format_number(max_depth)),
                            {v}, {}, volume && !volume->triangles.empty() ? std::optional<ViewerFocus>(joint_focus(j, *volume)) : std::nullopt) +
              fmt::format("<p class=\"note\" id=\"resection-depth-legend\"><span class=\"swatch\" style=\"background:rgb({},{},{})\"></span>0 mm "
                          "<span class=\"swatch\" style=\"background:rgb({},{},{})\"></span>{} mm</p>",
                          int(shallow[0] * 255), int(shallow[1] * 255), int(shallow[2] * 255), int(deep[0] * 255), int(deep[1] * 255),
                          int(deep[2] * 255), format_number(max_depth));
    } else if (femur && volume && !volume->triangles.empty()) {
      ++context.viewers;
      html += "<h3>Resection volume on the femur</h3>" +
              viewer_figure(id, "Resected femur (blue) and the bone to remove (red), femur coordinates",
                            {{"resected femur", &*femur, Eigen::Isometry3d::Identity(), {0.55f, 0.72f, 0.92f, 1.0f}, {}},
                             {"resection volume", &*volume, Eigen::Isometry3d::Identity(), {0.9f, 0.2f, 0.15f, 1.0f}, {}}},
                            {}, joint_focus(j, *volume));
    }
  }
  // Two plans (the demo runs both methods) need two anchors.
  const std::string method = j.value("method", "volume");
  return {method == "volume" ? "resection" : "resection-" + method,
          method == "volume" ? "Resection plan, verified by re-simulation"
                             : "Resection plan (" + method + " method), verified by re-simulation",
          html + from_file(doc)};
}

// The generated inputs of a run (phantoms, simulated ultrasound sessions): one table with their
// defining parameters instead of a section per file; each full document folds out below it.
Section inputs_section(const std::vector<OutputDocument*>& docs) {
  std::vector<std::vector<std::string>> rows;
  std::string details;
  for (auto* doc : docs) {
    doc->used = true;
    const auto& j = doc->json;
    std::string what;
    if (doc->schema.rfind("orthosim.phantom", 0) == 0 && j.contains("parameters")) {
      const auto& p = j["parameters"];
      what = fmt::format("{} {} hip phantom, head radius {} mm, alpha {}°", p.value("side", "?"), p.value("variant", "?"),
                         format_number(number(p, "head_radius_mm")), format_number(number(p, "alpha_deg")));
    } else if (doc->schema.rfind("orthosim.us_session", 0) == 0) {
      what = fmt::format("simulated A-mode session: {} frames, sphere radius {} mm, speed of sound {} m/s",
                         j.value("frames", nlohmann::json::array()).size(), format_number(number(j, "sphere_radius_mm")),
                         format_number(number(j, "speed_of_sound_m_per_s")));
    }
    const std::string seed = j.contains("seed") && j["seed"].is_number_unsigned() ? std::to_string(j["seed"].get<std::uint64_t>()) : "—";
    rows.push_back({doc->relative_path, doc->schema, what, seed});
    details += "<details><summary>" + escape_xml(doc->relative_path) + "</summary>" + json_to_html(j) + "</details>";
  }
  return {"inputs", "Generated inputs (phantoms, simulated sessions)",
          html_table({"file", "schema", "what", "seed"}, rows, "inputs") + details};
}

}  // namespace

std::vector<Section> render_sections(OutputSet& outputs, ReportContext& context) {
  std::vector<Section> sections;
  for (auto* doc : outputs.with_schema("orthosim.summary")) sections.push_back(summary_section(*doc));
  if (!outputs.with_schema("orthosim.rom").empty()) sections.push_back(rom_section(outputs, context));
  for (auto* doc : outputs.with_schema("orthosim.resection")) sections.push_back(resection_section(*doc, outputs.root, context));
  for (auto* doc : outputs.with_schema("orthosim.register_study")) sections.push_back(registration_section(*doc));
  for (auto* doc : outputs.with_schema("orthosim.us_calibration")) sections.push_back(calibration_section(*doc));
  if (!outputs.with_schema("orthosim.verify_impingement").empty()) sections.push_back(verification_section(outputs));
  std::vector<OutputDocument*> inputs;
  for (auto* doc : outputs.with_schema("orthosim.phantom")) inputs.push_back(doc);
  for (auto* doc : outputs.with_schema("orthosim.us_session")) inputs.push_back(doc);
  if (!inputs.empty()) sections.push_back(inputs_section(inputs));
  for (auto& doc : outputs.documents) {
    if (doc.used) continue;
    doc.used = true;
    sections.push_back({section_id(doc.relative_path), doc.relative_path + " (" + doc.schema + ")",
                        json_to_html(doc.json)});
  }
  return sections;
}

}  // namespace orthosim::report
