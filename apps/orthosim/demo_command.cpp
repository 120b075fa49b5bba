// `orthosim demo`: the main job on the built-in phantoms (issue "The main job"). It chains the
// same subcommands a user would run — each stage is a child `orthosim …` process — so that the
// demo exercises exactly the public interface, then writes summary.json and report.html.
// Everything is built in DIR.partial-<pid> and renamed onto DIR at the end: a failed demo
// leaves no half-written result behind.
#include <algorithm>
#include <unistd.h>

#include <chrono>
#include <fmt/format.h>
#include <functional>
#include <iostream>
#include <nlohmann/json.hpp>

#include "command.hpp"
#include "demo_stages.hpp"
#include "orthosim/core/atomic_file.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/core/provenance.hpp"
#include "orthosim/report/directory_report.hpp"
#include "subprocess.hpp"

namespace orthosim::cli {
namespace fs = std::filesystem;

DemoRun::DemoRun(fs::path staging, bool quick, std::uint64_t seed)
    : staging_(std::move(staging)), quick_(quick), seed_(seed), start_(std::chrono::steady_clock::now()) {}

double DemoRun::elapsed_s() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
}

void DemoRun::progress(const std::string& what) const {
  std::cerr << fmt::format("[demo {:6.1f} s] {}: {}\n", elapsed_s(), stage_, what) << std::flush;
}

std::string DemoRun::run(const std::vector<std::string>& args, std::initializer_list<int> accepted) const {
  std::string line;
  for (const auto& a : args) line += " " + a;
  progress("orthosim" + line);
  const ChildResult r = run_self(args, staging_);
  if (std::find(accepted.begin(), accepted.end(), r.exit_code) == accepted.end()) {
    std::string err = r.err;
    while (!err.empty() && err.back() == '\n') err.pop_back();
    const auto last = err.rfind('\n');
    throw ComputationError(fmt::format("demo stage '{}': `orthosim{}` failed (exit {}): {}", stage_, line,
                                       r.exit_code, last == std::string::npos ? err : err.substr(last + 1)));
  }
  return r.out;
}

nlohmann::json DemoRun::read_json(const fs::path& relative) const {
  try {
    return nlohmann::json::parse(read_file(staging_ / relative));
  } catch (const nlohmann::json::exception& e) {
    throw ComputationError(fmt::format("demo: {} is not valid JSON: {}", relative.string(), e.what()));
  }
}

void DemoRun::stage(const std::string& name, const std::string& description, const std::function<nlohmann::json()>& body) {
  stage_ = name;
  const double t0 = elapsed_s();
  progress(description);
  nlohmann::json result = body();
  const double seconds = elapsed_s() - t0;
  progress(fmt::format("done in {:.1f} s", seconds));
  timings_.push_back({{"stage", name}, {"description", description}, {"seconds", seconds}});
  summary_[name] = std::move(result);
}

namespace {

void register_demo_command(CLI::App& root) {
  struct Options {
    std::string out = "out/demo";
    bool quick = false;
    std::uint64_t seed = 1;
  };
  auto options = std::make_shared<Options>();
  CLI::App* cmd = root.add_subcommand(
      "demo", "Run the main job on the built-in phantoms: phantoms, ROM, resection, registration study, "
              "ultrasound calibration, impingement verification; writes summary.json and report.html");
  cmd->add_option("--out", options->out, "Output directory (replaced when the demo succeeds)")->capture_default_str();
  cmd->add_flag("--quick", options->quick, "Smaller phantoms and Monte-Carlo counts (< 20 s)");
  cmd->add_option("--seed", options->seed, "Seed of every random process")->capture_default_str();
  cmd->callback([options] {
    const fs::path out = options->out;
    if (out.has_parent_path()) ensure_output_directory(out.parent_path());
    fs::path staging = out;
    staging += ".partial-" + std::to_string(::getpid());
    std::error_code ec;
    fs::remove_all(staging, ec);
    ensure_output_directory(staging);
    try {
      DemoRun run(staging, options->quick, options->seed);
      run_demo_stages(run);
      nlohmann::json summary = make_output_document("orthosim.summary/1");
      summary["seed"] = options->seed;
      summary["quick"] = options->quick;
      summary["stages"] = run.summary();
      summary["timing_s"] = run.timings();
      summary["total_s"] = run.elapsed_s();
      write_json_atomically(staging / "summary.json", summary);
      report::DirectoryReportOptions report_options;
      report_options.title = "orthosim demo — planning report on the built-in phantoms";
      report_options.shown_directory = out.string();  // where it will be, not the staging folder
      const auto report = report::build_directory_report(staging, report_options);
      write_text_atomically(staging / "report.html", report.html);
      fs::remove_all(out, ec);
      fs::rename(staging, out, ec);
      if (ec) throw InputError(out.string(), "cannot move the finished demo into place: " + ec.message());
      std::cout << format_demo_summary(summary) << fmt::format("\nOutputs in {}; open {}\n", out.string(),
                                                              (out / "report.html").string());
    } catch (...) {
      fs::remove_all(staging, ec);
      throw;
    }
  });
}

}  // namespace
ORTHOSIM_REGISTER_COMMAND(register_demo_command);
}  // namespace orthosim::cli
