#include "orthosim/report/sections.hpp"

#include <fmt/format.h>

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

}  // namespace

std::vector<Section> render_sections(OutputSet& outputs, ReportContext& /*context*/) {
  std::vector<Section> sections;
  for (auto* doc : outputs.with_schema("orthosim.summary")) {
    doc->used = true;
    sections.push_back({"summary", "Summary", json_to_html(doc->json, 2)});
  }
  for (auto& doc : outputs.documents) {
    if (doc.used) continue;
    doc.used = true;
    sections.push_back({section_id(doc.relative_path), doc.relative_path + " (" + doc.schema + ")",
                        json_to_html(doc.json)});
  }
  return sections;
}

}  // namespace orthosim::report
