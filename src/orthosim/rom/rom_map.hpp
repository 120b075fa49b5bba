#pragma once
// ROM map: the impingement-free region over a grid of two joint angles (e.g. flexion 0–120° ×
// rotation −60–60° at 2°), evaluated cell by cell in parallel (TBB) into a preallocated array, so
// the result does not depend on the thread count or scheduling.
#include <string>
#include <vector>

#include "orthosim/rom/joint.hpp"

namespace orthosim::rom {

/// One axis of the map: a joint angle name (flexion, extension, abduction, adduction,
/// rotation/ir, er) and its range in degrees.
struct MapAxis {
  std::string angle;
  double lo_deg = 0;
  double hi_deg = 0;
  double step_deg = 1;
  std::vector<double> values() const;  ///< lo, lo+step, … ≤ hi (+1e-9)
};

/// Parses "A:lo:hi:step,B:lo:hi:step"; InputError(source) on a bad spec or when A and B name
/// one joint angle (flexion and extension, say).
std::pair<MapAxis, MapAxis> parse_map_spec(const std::string& spec, const std::string& source = "--map");

/// Sets the named angle of `angles` to `value`, leaving the other two (extension, adduction and er
/// are the negatives of flexion, abduction and rotation: "extension" 10 sets flexion_deg = −10).
/// InputError("--map", …) for an unknown name.
void set_angle(JointAngles& angles, const std::string& name, double value);

struct RomMap {
  MapAxis a, b;
  std::vector<double> a_values, b_values;
  /// free[i * b_values.size() + j] for a_values[i], b_values[j]: 1 impingement-free, 0 not.
  std::vector<std::uint8_t> free;
  std::size_t free_count() const;
};

/// Evaluates every cell (other angles from `base`) with the model's evaluator.
RomMap compute_rom_map(const JointModel& model, const MapAxis& a, const MapAxis& b,
                       const RomOptions& options, const JointAngles& base = {});

/// map.csv: header "<a>_deg,<b>_deg,free", one row per cell.
std::string rom_map_csv(const RomMap& map);
/// map.svg: the grid (free cells green, impinging red) with labelled axes.
std::string rom_map_svg(const RomMap& map, const std::string& title);

}  // namespace orthosim::rom
