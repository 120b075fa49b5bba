#pragma once
// Subcommand registry. Each apps/orthosim/<command>.cpp registers itself with
//   ORTHOSIM_REGISTER_COMMAND(register_mesh_commands);
// where register_mesh_commands(CLI::App& root) adds its subcommands, so that adding a command
// never means editing main.cpp. Groups shared by several files ("simulate", "verify") are made
// with `group()`.
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

namespace orthosim::cli {

using Registrar = std::function<void(CLI::App& root)>;

/// Adds a registrar; called from static initialisers only.
bool add_registrar(const char* name, Registrar registrar);

/// Calls every registrar, sorted by name, so that --help is deterministic.
void register_all(CLI::App& root);

/// Thrown by a command after its outputs are written, when the answer is complete but says
/// "no" in a way scripts must see (e.g. `resect`: a target not reached, exit 3). main() returns
/// `code`.
struct ExitStatus {
  int code = 0;
};

/// The subcommand `name` of `parent`, created with `description` if it does not exist yet.
CLI::App& group(CLI::App& parent, const std::string& name, const std::string& description);

/// "orthosim: unknown command 'bogus' (commands: …)" when the words of `argv` (options of each
/// level and their values skipped) name a subcommand that `root`'s tree does not have at a level
/// that requires one ("orthosim simulate: unknown command …" for a group); nothing otherwise.
std::optional<std::string> unknown_command(const CLI::App& root, int argc, const char* const* argv);

}  // namespace orthosim::cli

#define ORTHOSIM_REGISTER_COMMAND(fn) \
  [[maybe_unused]] static const bool orthosim_registered_##fn = ::orthosim::cli::add_registrar(#fn, fn)
