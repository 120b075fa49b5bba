// orthosim command-line entry point: builds the CLI11 tree from the registered subcommands and
// maps errors to exit codes (DESIGN.md, Conventions: Errors): 2 for bad input, 1 for failures.
#include <algorithm>
#include <cstdlib>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <string>

#include <tbb/global_control.h>

#include "command.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/core/parse_number.hpp"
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

namespace {
// The subcommand named `word` (an option group, which has no name, is not one), or nullptr.
const CLI::App* subcommand_named(const CLI::App& app, const std::string& word) {
  const auto found = app.get_subcommands(
      [&](const CLI::App* s) { return !s->get_name().empty() && s->check_name(word); });
  return found.empty() ? nullptr : found.front();
}

// The subcommands of `app` as "a, b, c" (in registration order, which is sorted by name).
std::string subcommand_names(const CLI::App& app) {
  std::string names;
  for (const CLI::App* sub : app.get_subcommands([](const CLI::App* s) { return !s->get_name().empty(); })) {
    if (!names.empty()) names += ", ";
    names += sub->get_name();
  }
  return names;
}
}  // namespace

std::optional<std::string> unknown_command(const CLI::App& root, int argc, const char* const* argv) {
  const CLI::App* app = &root;
  std::string path = root.get_name();
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--") break;
    if (arg.size() > 1 && arg[0] == '-') {
      // An option of this level: skip its value when it takes one and it is not "--x=value".
      // (CLI11 also accepts a parent's options after a subcommand.)
      if (arg.find('=') == std::string::npos) {
        for (const CLI::App* level = app; level != nullptr; level = level->get_parent()) {
          if (const CLI::Option* option = level->get_option_no_throw(arg)) {
            if (option->get_items_expected_min() > 0) ++i;
            break;
          }
        }
      }
      continue;
    }
    if (const CLI::App* sub = subcommand_named(*app, arg)) {
      app = sub;
      path += " " + arg;
      continue;
    }
    // A positional word: the command's own argument, unless this level only holds subcommands.
    if (app->get_require_subcommand_min() == 0) break;
    // DESIGN.md's one-line form: "orthosim: error: …", naming the group the word was given to.
    const std::string group = path == root.get_name() ? "" : " of '" + path.substr(root.get_name().size() + 1) + "'";
    return root.get_name() + ": error: unknown command '" + arg + "'" + group + " (commands: " + subcommand_names(*app) + ")";
  }
  return std::nullopt;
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
    const auto n = orthosim::parse_integer(orthosim::skip_leading_space(env));
    try {
      if (!n || *n < 1 || *n > std::numeric_limits<int>::max()) throw std::invalid_argument(env);
      limit_threads(static_cast<int>(*n));
    } catch (const std::exception&) {
      std::cerr << "orthosim: error: ORTHOSIM_THREADS='" << env << "' is not a positive whole number\n";
      return 2;
    }
  }
  orthosim::cli::register_all(app);
  // Checked before parsing: CLI11 would answer "A subcommand is required", or print the help
  // with exit 0 when --help follows the unknown word.
  if (const auto unknown = orthosim::cli::unknown_command(app, argc, argv)) {
    std::cerr << *unknown << "\n";
    return 2;
  }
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
