#pragma once
// Runs orthosim itself as a child process (the demo chains the same subcommands a user runs).
#include <filesystem>
#include <string>
#include <vector>

namespace orthosim::cli {

struct ChildResult {
  int exit_code = -1;
  std::string out;  ///< captured stdout
  std::string err;  ///< captured stderr
};

/// Runs this executable (/proc/self/exe) with `args` in working directory `cwd` (empty: this
/// process's); stdout and stderr are captured.
ChildResult run_self(const std::vector<std::string>& args, const std::filesystem::path& cwd = {});

}  // namespace orthosim::cli
