#pragma once
// `orthosim report DIR`: one page from whatever command outputs DIR holds. Outputs are found by
// the "schema" field of their JSON (orthosim.<command>/<version>); known schemas get dedicated
// sections (tables, SVG plots, 3-D views), any other JSON a generic table.
#include <filesystem>
#include <string>
#include <vector>

namespace orthosim::report {

struct DirectoryReportOptions {
  std::string title = "orthosim planning report";
  bool include_3d = true;  ///< embed meshes for the WebGL views
  std::string shown_directory;  ///< the folder name the subtitle shows (default: `dir`)
};

struct DirectoryReport {
  std::string html;
  std::vector<std::string> sections;       ///< section ids, in page order
  std::vector<std::string> files_used;     ///< relative paths of the outputs read
};

/// Builds the page; InputError when `dir` is not a directory or holds no orthosim output.
DirectoryReport build_directory_report(const std::filesystem::path& dir, const DirectoryReportOptions& options = {});

}  // namespace orthosim::report
