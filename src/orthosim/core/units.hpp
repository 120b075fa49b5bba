#pragma once
// Units: millimetres and degrees at every interface, radians inside (DESIGN.md).
#include <numbers>
#include <string>

#include "orthosim/core/error.hpp"

namespace orthosim {

constexpr double deg_to_rad(double deg) { return deg * std::numbers::pi / 180.0; }
constexpr double rad_to_deg(double rad) { return rad * 180.0 / std::numbers::pi; }

/// Length unit of an input file; OpenSim VTP files are in metres.
enum class LengthUnit { millimetre, metre };

/// Factor that converts a length in `unit` to millimetres.
constexpr double to_mm_factor(LengthUnit unit) { return unit == LengthUnit::metre ? 1000.0 : 1.0; }

/// Parses "mm" or "m" (the CLI's --units); `source` names the option in the error.
inline LengthUnit parse_length_unit(const std::string& text, const std::string& source = "--units") {
  if (text == "mm") return LengthUnit::millimetre;
  if (text == "m") return LengthUnit::metre;
  throw InputError(source, "unknown unit '" + text + "' (expected mm or m)");
}

}  // namespace orthosim
