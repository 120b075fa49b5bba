#pragma once
// Parsing of option values shared by several subcommands.
#include <string>

#include <Eigen/Core>

namespace orthosim::cli {

/// "x,y,z" (commas or spaces) → a finite vector; InputError naming `option` otherwise.
Eigen::Vector3d parse_xyz(const std::string& text, const std::string& option);

}  // namespace orthosim::cli
