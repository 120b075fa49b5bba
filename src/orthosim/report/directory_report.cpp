#include "orthosim/report/directory_report.hpp"

#include <algorithm>
#include <fmt/format.h>
#include <map>
#include <nlohmann/json.hpp>

#include "orthosim/core/atomic_file.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/report/html.hpp"
#include "orthosim/report/json_tables.hpp"
#include "orthosim/report/sections.hpp"

namespace orthosim::report {
namespace fs = std::filesystem;

DirectoryReport build_directory_report(const fs::path& dir, const DirectoryReportOptions& options) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw InputError(dir.string(), "is not a directory");
  OutputSet outputs;
  outputs.root = dir;
  std::vector<fs::path> files;
  for (auto it = fs::recursive_directory_iterator(dir, ec); !ec && it != fs::recursive_directory_iterator(); ++it) {
    if (it->is_regular_file() && it->path().extension() == ".json") files.push_back(it->path());
  }
  std::sort(files.begin(), files.end());
  for (const auto& file : files) {
    nlohmann::json doc;
    try {
      doc = nlohmann::json::parse(read_file(file));
    } catch (const nlohmann::json::exception&) {
      continue;  // not ours (or not JSON): a report shows outputs, it does not validate folders
    }
    if (!doc.is_object() || !doc.contains("schema") || !doc["schema"].is_string()) continue;
    outputs.documents.push_back({fs::relative(file, dir).string(), doc["schema"].get<std::string>(), std::move(doc)});
  }
  if (outputs.documents.empty()) {
    throw InputError(dir.string(), "holds no orthosim output (no JSON file with a \"schema\" field)");
  }
  ReportContext context{options.include_3d, 0};
  std::vector<Section> sections = render_sections(outputs, context);
  DirectoryReport report;
  for (const auto& doc : outputs.documents) {
    if (doc.used) report.files_used.push_back(doc.relative_path);
  }
  for (const auto& s : sections) report.sections.push_back(s.id);
  std::string summary;
  for (const auto& doc : outputs.documents) {
    if (doc.schema.rfind("orthosim.summary", 0) == 0) summary = doc.json.dump();
  }
  report.html = render_page(options.title,
                            fmt::format("{} outputs from {}", outputs.documents.size(),
                                        options.shown_directory.empty() ? dir.string() : options.shown_directory),
                            sections, summary, context.viewers > 0);
  return report;
}

}  // namespace orthosim::report
