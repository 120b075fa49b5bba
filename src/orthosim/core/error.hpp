#pragma once
// Error types. Every message names the input and the defect, e.g.
// "femur.stl: triangle 1203 has a NaN vertex" (DESIGN.md, Conventions: Errors).
#include <stdexcept>
#include <string>

namespace orthosim {

/// Base of every error orthosim throws on purpose.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// The user's input is wrong (file, option, landmark, pose ...). The CLI exits with code 2.
class InputError : public Error {
 public:
  using Error::Error;
  /// Builds "<source>: <what>", the one-line form the CLI prints.
  InputError(const std::string& source, const std::string& what) : Error(source + ": " + what) {}
};

/// A computation could not complete (no convergence, internal invariant broken). Exit code 1.
class ComputationError : public Error {
 public:
  using Error::Error;
};

}  // namespace orthosim
