// orthosim command-line entry point: builds the CLI11 tree from the registered subcommands and
// maps errors to exit codes (DESIGN.md, Conventions: Errors): 2 for bad input, 1 for failures.
#include <algorithm>
#include <iostream>
#include <map>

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
  orthosim::cli::register_all(app);
  try {
    app.parse(argc, argv);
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
