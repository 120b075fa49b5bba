#include "orthosim/report/html.hpp"

#include <fmt/format.h>

#include "orthosim/core/version.hpp"
#include "orthosim/report/svg.hpp"
#include "orthosim/report/viewer.hpp"

namespace orthosim::report {

std::string html_table(const std::vector<std::string>& headers,
                       const std::vector<std::vector<std::string>>& rows, const std::string& id) {
  std::string s = id.empty() ? "<table>" : "<table id=\"" + escape_xml(id) + "\">";
  s += "<thead><tr>";
  for (const auto& h : headers) s += "<th>" + escape_xml(h) + "</th>";
  s += "</tr></thead><tbody>";
  for (const auto& row : rows) {
    s += "<tr>";
    for (const auto& cell : row) s += "<td>" + escape_xml(cell) + "</td>";
    s += "</tr>";
  }
  return s + "</tbody></table>";
}

std::string html_paragraph(const std::string& text, const std::string& css_class) {
  return (css_class.empty() ? "<p>" : "<p class=\"" + css_class + "\">") + escape_xml(text) + "</p>";
}

std::string render_page(const std::string& title, const std::string& subtitle,
                        const std::vector<Section>& sections, const std::string& summary_json,
                        bool include_viewer_script, const std::string& footer) {
  std::string toc;
  for (const auto& s : sections) {
    toc += fmt::format("<li><a href=\"#{}\">{}</a></li>", escape_xml(s.id), escape_xml(s.title));
  }
  std::string body;
  for (const auto& s : sections) {
    body += fmt::format("<section id=\"{}\"><h2>{}</h2>{}</section>\n", escape_xml(s.id), escape_xml(s.title), s.html);
  }
  std::string summary;
  if (!summary_json.empty()) {
    // "</" cannot end the script element early: escape the slash.
    std::string safe;
    for (std::size_t i = 0; i < summary_json.size(); ++i) {
      if (summary_json[i] == '<' && i + 1 < summary_json.size() && summary_json[i + 1] == '/') {
        safe += "<\\/";
        ++i;
      } else {
        safe += summary_json[i];
      }
    }
    summary = "<script type=\"application/json\" id=\"summary\">" + safe + "</script>\n";
  }
  return fmt::format(R"(<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{0}</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<style>
body {{ font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 0 auto; max-width: 1100px; padding: 1rem 2rem; color: #222; }}
h1 {{ margin-bottom: 0.2rem; }} .subtitle {{ color: #555; margin-top: 0; }}
section {{ border-top: 1px solid #ccc; padding-top: 0.5rem; margin-top: 1.5rem; }}
table {{ border-collapse: collapse; margin: 0.5rem 0 1rem; font-variant-numeric: tabular-nums; }}
th, td {{ border: 1px solid #ccc; padding: 0.25rem 0.6rem; text-align: right; }}
th {{ background: #f3f3f3; }} td:first-child, th:first-child {{ text-align: left; }}
figure {{ margin: 0.5rem 0 1rem; }} figcaption {{ font-size: 0.9rem; color: #444; }}
canvas {{ border: 1px solid #ccc; cursor: grab; max-width: 100%; }}
.swatch {{ display: inline-block; width: 0.8rem; height: 0.8rem; margin: 0 0.25rem 0 0.6rem; vertical-align: middle; }}
.note {{ color: #555; font-size: 0.9rem; }} .warn {{ color: #a33; }}
.banner {{ border: 2px solid #a33; background: #fdecea; padding: 0.6rem 0.8rem; }}
.charts {{ display: flex; flex-wrap: wrap; gap: 1rem; }}
nav ul {{ columns: 2; }}
</style></head><body>
<h1>{0}</h1><p class="subtitle">{1}</p>
<nav><ul>{2}</ul></nav>
{3}<script>{4}</script>
{5}<footer class="note">orthosim {6} — {7}bony simulation: no soft tissue, labrum or cartilage is modelled.</footer>
</body></html>
)",
                     escape_xml(title), escape_xml(subtitle), toc, summary,
                     include_viewer_script ? viewer_script() : std::string(), body, kVersion,
                     footer.empty() ? std::string() : escape_xml(footer) + "; ");
}

}  // namespace orthosim::report
