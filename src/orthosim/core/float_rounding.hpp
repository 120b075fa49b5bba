#pragma once
// A float as it is stored, read back as a double; and doubles rounded to float up or down.
//
// Bounds that are stored in float (sphere-tree centres and radii, grid-entry balls) are made
// rigorous by measuring them from the float as stored: radius = max |corner − centre as
// stored|. The obvious static_cast<double>(static_cast<float>(x)) is not enough with Debian
// 12's GCC 12.2 at -O3: where the three components are vectorised, it was seen to forward the
// unrounded doubles of the first two lanes past the float store. (In a trial of float coins
// for spatial/point_mesh_query, a coin's thickness measured about the unrounded centre came
// out 1.3e-6 mm thinner than the stored coin needed, and a closest-point query lost its answer
// to a triangle 2.5e-6 mm farther; a 20-line reproduction gives the unrounded x and y at -O3
// and the rounded ones at -O2.) Reading through a volatile forces the value the memory holds;
// these run at build time only.
#include <cmath>
#include <limits>

namespace orthosim {

/// The double value of `f` as stored in memory.
inline double stored_float(float f) {
  const volatile float v = f;
  return static_cast<double>(v);
}

/// The smallest float not below x (+∞ above the float range; NaN stays NaN).
inline float float_above(double x) {
  if (!(x <= static_cast<double>(std::numeric_limits<float>::max()))) {
    return std::isnan(x) ? std::numeric_limits<float>::quiet_NaN() : std::numeric_limits<float>::infinity();
  }
  const float f = static_cast<float>(x);
  return stored_float(f) >= x ? f : std::nextafter(f, std::numeric_limits<float>::infinity());
}

/// The largest float not above x (−∞ below the float range; NaN stays NaN).
inline float float_below(double x) {
  if (!(x >= -static_cast<double>(std::numeric_limits<float>::max()))) {
    return std::isnan(x) ? std::numeric_limits<float>::quiet_NaN() : -std::numeric_limits<float>::infinity();
  }
  const float f = static_cast<float>(x);
  return stored_float(f) <= x ? f : std::nextafter(f, -std::numeric_limits<float>::infinity());
}

}  // namespace orthosim
