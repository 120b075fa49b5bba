// `orthosim report DIR`: builds report.html from whatever command outputs DIR holds.
#include <iostream>

#include "command.hpp"
#include "orthosim/core/atomic_file.hpp"
#include "orthosim/report/directory_report.hpp"

namespace orthosim::cli {
namespace {

void register_report_command(CLI::App& root) {
  struct Options {
    std::string dir;
    std::string out;
    bool no_3d = false;
    std::string title = "orthosim planning report";
  };
  auto options = std::make_shared<Options>();
  CLI::App* cmd = root.add_subcommand(
      "report", "Build a self-contained report.html (tables, SVG plots, 3-D views) from the outputs in DIR");
  cmd->add_option("dir", options->dir, "Directory holding orthosim outputs (searched recursively)")->required();
  cmd->add_option("--out", options->out, "Output HTML file (default DIR/report.html)");
  cmd->add_option("--title", options->title, "Page title");
  cmd->add_flag("--no-3d", options->no_3d, "Leave out the WebGL views (smaller page)");
  cmd->callback([options] {
    report::DirectoryReportOptions report_options;
    report_options.title = options->title;
    report_options.include_3d = !options->no_3d;
    const auto report = report::build_directory_report(options->dir, report_options);
    const std::filesystem::path out =
        options->out.empty() ? std::filesystem::path(options->dir) / "report.html" : std::filesystem::path(options->out);
    write_text_atomically(out, report.html);
    std::cout << "report: " << out.string() << " (" << report.sections.size() << " sections from "
              << report.files_used.size() << " outputs)\n";
  });
}

}  // namespace
ORTHOSIM_REGISTER_COMMAND(register_report_command);
}  // namespace orthosim::cli
