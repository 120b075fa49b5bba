#pragma once
// Range-of-motion search along one motion (§5.2): the dissertation's method — rotate the femur in
// 1° increments from the start pose until the first impingement; the ROM is the last free angle —
// then a refinement between the last free and the first impinging angle down to 0.01°.
//
// The search knows nothing about meshes: it is driven by a probe, a function that evaluates the
// pose at motion parameter s and says whether the bones impinge and (when asked) the exact
// minimum signed distance between them. The collision engine provides the real probe
// (rom/hip_joint.hpp); tests drive the same logic with analytic distance functions.
#include <functional>
#include <limits>

namespace orthosim::rom {

struct Probe {
  bool impinging = false;
  /// Minimum signed distance between the bones (mm) when asked for; +inf when not computed.
  double distance_mm = std::numeric_limits<double>::infinity();
};

/// Evaluates the pose at motion parameter s (degrees); `want_distance` asks for the minimum
/// distance (used only by the refinement's interpolation; a probe may answer +inf beyond a bound
/// of its own — then the refinement bisects), otherwise only the impinging flag counts.
using ProbeFn = std::function<Probe(double s_deg, bool want_distance)>;

struct SearchOptions {
  double step_deg = 1.0;         ///< the dissertation's increment
  double limit_deg = 180.0;      ///< stop here: "no impingement within the limit"
  bool refine = true;
  double tolerance_deg = 0.01;   ///< width of the final bracket [last free, first impinging]
  /// The touching threshold of the probe (mm): impinging ⇔ distance < threshold. The refinement
  /// interpolates the distance towards it; it never decides impingement from it.
  double threshold_mm = 0.1;
  int max_refine_evaluations = 60;
};

struct SearchResult {
  bool start_impinging = false;  ///< s = 0 already impinges (ROM 0: the caller must say why)
  bool impinged = false;         ///< an impingement was found within the limit
  double rom_deg_seed_steps = 0; ///< last free step (the dissertation's ROM)
  double first_impinging_step_deg = 0;  ///< the step that first impinged (when impinged)
  double rom_deg = 0;            ///< refined last free angle (= seed when !refine or !impinged)
  double first_contact_deg = 0;  ///< refined first impinging angle (rom_deg < it ≤ rom_deg + tol)
  int step_evaluations = 0;
  int refine_evaluations = 0;
};

/// Walks s = step, 2·step, … (the last step clipped to the limit) until the probe impinges, then
/// refines. Refinement keeps a bracket [free, impinging] and proposes the point where the
/// distance reaches the threshold by linear interpolation (Illinois-style regula falsi, guarded
/// to stay inside the middle 90 % of the bracket), falling back to bisection when the distance is
/// not informative; after each proposal it also probes one tolerance beyond it, so the bracket
/// always closes to `tolerance_deg`.
SearchResult search_rom(const ProbeFn& probe, const SearchOptions& options = {});

}  // namespace orthosim::rom
