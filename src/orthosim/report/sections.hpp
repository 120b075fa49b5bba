#pragma once
// The report's sections, one renderer per kind of output (internal to the report module).
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "orthosim/report/html.hpp"

namespace orthosim::report {

struct OutputDocument {
  std::string relative_path;
  std::string schema;
  nlohmann::json json;
  bool used = false;  ///< set by the renderer that shows it
};

struct OutputSet {
  std::filesystem::path root;
  std::vector<OutputDocument> documents;
  /// Documents whose schema starts with `prefix`, in path order.
  std::vector<OutputDocument*> with_schema(const std::string& prefix);
};

struct ReportContext {
  bool include_3d = true;
  int viewers = 0;  ///< WebGL views emitted so far (the page includes the viewer script if > 0)
};

/// Dedicated sections for known schemas, then a generic section for every document not used.
std::vector<Section> render_sections(OutputSet& outputs, ReportContext& context);

}  // namespace orthosim::report
