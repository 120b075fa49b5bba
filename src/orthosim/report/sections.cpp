#include "orthosim/report/sections.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "orthosim/report/json_tables.hpp"
#include "orthosim/report/svg.hpp"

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

}  // namespace

std::vector<Section> render_sections(OutputSet& outputs, ReportContext& /*context*/) {
  std::vector<Section> sections;
  for (auto* doc : outputs.with_schema("orthosim.summary")) sections.push_back(summary_section(*doc));
  for (auto* doc : outputs.with_schema("orthosim.register_study")) sections.push_back(registration_section(*doc));
  for (auto* doc : outputs.with_schema("orthosim.us_calibration")) sections.push_back(calibration_section(*doc));
  if (!outputs.with_schema("orthosim.verify_impingement").empty()) sections.push_back(verification_section(outputs));
  for (auto& doc : outputs.documents) {
    if (doc.used) continue;
    doc.used = true;
    sections.push_back({section_id(doc.relative_path), doc.relative_path + " (" + doc.schema + ")",
                        json_to_html(doc.json)});
  }
  return sections;
}

}  // namespace orthosim::report
