// orthosim command-line entry point: builds the CLI11 tree from the registered subcommands and
// maps errors to exit codes (DESIGN.md, Conventions: Errors): 2 for bad input, 1 for failures.
#include <algorithm>
#include <cstdlib>
#include <iostream>
#include <map>
#include <memory>
#include <string>

#include <tbb/global_control.h>

#include "command.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/core/version.hpp"

namespace orthosim::cli {
namespace {
std::vector<std::pair<std::string, Registrar>>& registry() {
  static std::vector<std::pair<std::string, Registrar>> entries;
  return entries;
}
}  // namespace

bool add_registrar(const char* name, Registrar registrar) {
  registry().emplace_back(name, std::move(registrar));
  return true;
}

void register_all(CLI::App& root) {
  auto entries = registry();
  std::sort(entries.begin(), entries.end(),
            [](const auto& a, const auto& b) { return a.first < b.first; });
  for (auto& [name, registrar] : entries) registrar(root);
}

CLI::App& group(CLI::App& parent, const std::string& name, const std::string& description) {
  for (CLI::App* sub : parent.get_subcommands([](CLI::App*) { return true; })) {
    if (sub->get_name() == name) return *sub;
  }
  CLI::App* sub = parent.add_subcommand(name, description);
  sub->require_subcommand(1);
  return *sub;
}

}  // namespace orthosim::cli

int main(int argc, char** argv) {
  CLI::App app{
      "orthosim — simulation-assisted robotic orthopaedic surgery for femoroacetabular "
      "impingement: probe calibration, registration planning, range of motion and resection.\n"
      "Units are millimetres and degrees at every interface."};
  app.name("orthosim");
  app.set_version_flag("--version", std::string("orthosim ") + orthosim::kVersion);
  app.require_subcommand(1);
  // Worker threads: results never depend on them (every random stream is per task, reductions
  // are ordered), so this only trades speed for cores; tests run 1 vs 2 to prove it. The
  // environment variable carries the choice to the demo's child processes.
  static std::unique_ptr<tbb::global_control> thread_limit;
  auto limit_threads = [](int n) {
    if (n < 1) throw CLI::ValidationError("--threads", "must be at least 1");
    thread_limit = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                         static_cast<std::size_t>(n));
    setenv("ORTHOSIM_THREADS", std::to_string(n).c_str(), 1);
  };
  app.add_option_function<int>("--threads", limit_threads,
                               "Worker threads (default: every core, or $ORTHOSIM_THREADS)")
      ->trigger_on_parse();
  if (const char* env = std::getenv("ORTHOSIM_THREADS")) {
    try {
      std::size_t used = 0;
      const int n = std::stoi(env, &used);
      if (env[used] != '\0') throw std::invalid_argument(env);
      limit_threads(n);
    } catch (const std::exception&) {
      std::cerr << "orthosim: error: ORTHOSIM_THREADS='" << env << "' is not a positive whole number\n";
      return 2;
    }
  }
  orthosim::cli::register_all(app);
  try {
    app.parse(argc, argv);
  } catch (const orthosim::cli::ExitStatus& s) {
    return s.code;
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << "orthosim: error: " << e.what() << " (see --help)\n";
    return 2;
  } catch (const orthosim::InputError& e) {
    std::cerr << "orthosim: error: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "orthosim: internal error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
