#pragma once
// The hip phantoms the resection tests share (issue 3): built once per variant at 40k femur
// facets (as the ROM acceptance tests: fast, the same shapes), the planner's HipModel on them,
// and the healthy phantom's ir90 (the target that restores the cam hip).
#include <map>
#include <string>

#include <gtest/gtest.h>

#include "orthosim/anatomy/frames.hpp"
#include "orthosim/phantom/hip_phantom.hpp"
#include "orthosim/resection/resection.hpp"
#include "orthosim/rom/hip_setup.hpp"
#include "orthosim/rom/motion.hpp"

namespace orthosim::resection::testing {

constexpr std::size_t kResectionPhantomFacets = 40000;

inline const phantom::HipPhantom& resection_phantom(phantom::HipVariant v) {
  static std::map<int, phantom::HipPhantom> cache;
  auto it = cache.find(static_cast<int>(v));
  if (it == cache.end()) {
    phantom::HipPhantomParameters p;
    p.variant = v;
    it = cache.emplace(static_cast<int>(v), phantom::make_hip_phantom(phantom::low_resolution(p, kResectionPhantomFacets)))
             .first;
  }
  return it->second;
}

inline HipModel resection_phantom_hip(const phantom::HipPhantom& ph, const std::string& source = "phantom") {
  HipModel hip;
  hip.pelvis = &ph.pelvis;
  hip.femur = &ph.femur;
  hip.frames = anatomy::build_hip_frames(ph.landmarks, {}, &ph.pelvis, &ph.femur);
  hip.source = source;
  return hip;
}

inline double healthy_phantom_ir90_deg() {
  static const double deg = [] {
    const auto& h = resection_phantom(phantom::HipVariant::kHealthy);
    rom::RomOptions o;
    const auto hip = rom::prepare_hip(h.pelvis, h.femur, h.landmarks, {}, o, "pelvis", "femur");
    const auto r = rom::simulate_motion(hip->model, rom::builtin_motion("ir90"), o);
    EXPECT_TRUE(r.search.impinged);
    return r.search.rom_deg;
  }();
  return deg;
}

}  // namespace orthosim::resection::testing
