#include "orthosim/rom/search.hpp"

#include <algorithm>
#include <cmath>

#include "orthosim/core/error.hpp"

namespace orthosim::rom {

SearchResult search_rom(const ProbeFn& probe, const SearchOptions& o) {
  if (!(o.step_deg > 0) || !std::isfinite(o.step_deg)) {
    throw InputError("--step", "the step must be a positive number of degrees");
  }
  if (!(o.limit_deg > 0) || !std::isfinite(o.limit_deg)) {
    throw InputError("--limit", "the limit must be a positive number of degrees");
  }
  if (!(o.tolerance_deg > 0)) throw InputError("--tolerance", "the tolerance must be positive");
  SearchResult r;
  // The sweep only needs the impinging flag; the distance (an extra query) is asked for only at
  // the two ends of the bracket and inside it.
  const Probe at_start = probe(0.0, false);
  ++r.step_evaluations;
  if (at_start.impinging) {
    r.start_impinging = true;
    r.impinged = true;
    return r;
  }
  // The dissertation's sweep (§5.2): fixed increments until the first impingement.
  double free_s = 0;
  double hit_s = -1;
  for (long k = 1;; ++k) {
    const double s = std::min(static_cast<double>(k) * o.step_deg, o.limit_deg);
    const Probe p = probe(s, false);
    ++r.step_evaluations;
    if (p.impinging) {
      hit_s = s;
      break;
    }
    free_s = s;
    if (s >= o.limit_deg) break;
  }
  r.rom_deg_seed_steps = free_s;
  r.rom_deg = free_s;
  if (hit_s < 0) {
    r.impinged = false;
    r.first_contact_deg = free_s;
    return r;
  }
  r.impinged = true;
  r.first_impinging_step_deg = hit_s;
  r.first_contact_deg = hit_s;
  if (!o.refine) return r;

  // Refinement in [lo free, hi impinging]. g = distance − threshold is > 0 at lo and ≤ 0 at hi
  // when the probe's distance is consistent with its flag; interpolating g = 0 finds the contact
  // angle in a few probes on smooth surfaces (regula falsi, Illinois variant so that a stagnant
  // end does not slow it down), and bisection takes over otherwise.
  double lo = free_s, hi = hit_s;
  int kept_side = 0;  // +1: lo kept last time, −1: hi kept
  auto evaluate = [&](double s) {
    ++r.refine_evaluations;
    return probe(s, true);
  };
  double g_lo = evaluate(lo).distance_mm - o.threshold_mm;
  double g_hi = evaluate(hi).distance_mm - o.threshold_mm;
  while (hi - lo > o.tolerance_deg * (1 + 1e-9) && r.refine_evaluations < o.max_refine_evaluations) {
    const double w = hi - lo;
    double c = 0.5 * (lo + hi);
    if (std::isfinite(g_lo) && std::isfinite(g_hi) && g_lo > 0 && g_hi < g_lo) {
      c = lo + w * g_lo / (g_lo - g_hi);
      c = std::clamp(c, lo + 0.05 * w, hi - 0.05 * w);
    }
    const Probe p = evaluate(c);
    if (p.impinging) {
      hi = c;
      g_hi = p.distance_mm - o.threshold_mm;
      if (kept_side == 1) g_lo *= 0.5;
      kept_side = 1;
      // Close from below: one tolerance under the new impinging end.
      const double below = hi - o.tolerance_deg;
      if (below > lo && r.refine_evaluations < o.max_refine_evaluations) {
        const Probe q = evaluate(below);
        if (!q.impinging) {
          lo = below;
          g_lo = q.distance_mm - o.threshold_mm;
        } else {
          hi = below;
          g_hi = q.distance_mm - o.threshold_mm;
        }
      }
    } else {
      lo = c;
      g_lo = p.distance_mm - o.threshold_mm;
      if (kept_side == -1) g_hi *= 0.5;
      kept_side = -1;
      const double above = lo + o.tolerance_deg;
      if (above < hi && r.refine_evaluations < o.max_refine_evaluations) {
        const Probe q = evaluate(above);
        if (q.impinging) {
          hi = above;
          g_hi = q.distance_mm - o.threshold_mm;
        } else {
          lo = above;
          g_lo = q.distance_mm - o.threshold_mm;
        }
      }
    }
  }
  r.rom_deg = lo;
  r.first_contact_deg = hi;
  return r;
}

}  // namespace orthosim::rom
