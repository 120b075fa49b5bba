#pragma once
// JSON values shared by the command files' outputs.
#include <cmath>

#include <nlohmann/json.hpp>

namespace orthosim::cli {

/// `x`, or JSON null where x is NaN or infinite (JSON has no number for them).
inline nlohmann::json finite_or_null(double x) {
  return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(nullptr);
}

}  // namespace orthosim::cli
