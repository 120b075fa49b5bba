// The ROM search wired to the real collision engine, on the closed-form synthetic hip.
#include <gtest/gtest.h>

#include "orthosim/rom/hip_setup.hpp"
#include "rom/synthetic_hip.hpp"

namespace orthosim::rom {
namespace {

struct Engine {
  test::SyntheticHip hip = test::make_synthetic_hip();
  RomOptions options;
  std::unique_ptr<PreparedHip> prepared =
      prepare_hip(hip.pelvis, hip.femur, hip.landmarks, {}, options, "pelvis", "femur");
};

Engine& engine() {
  static Engine e;
  return e;
}

TEST(RomEngine, RefinedAnglesAgreeWithABruteForceSweep) {
  Engine& e = engine();
  for (const char* name : {"abduction", "ir90"}) {
    const Motion m = builtin_motion(name);
    const MotionResult r = simulate_motion(e.prepared->model, m, e.options);
    ASSERT_TRUE(r.search.impinged);
    EXPECT_NEAR(r.search.rom_deg, e.hip.expected_deg(), 0.1) << name;
    // 0.01° brute force from 2° below the seed angle (free there by the seed sweep).
    const ProbeFn probe = make_probe(e.prepared->model, m, e.options);
    double brute = r.search.rom_deg_seed_steps - 2;
    for (int k = 1; k <= 400; ++k) {
      const double s = r.search.rom_deg_seed_steps - 2 + 0.01 * k;
      if (probe(s, false).impinging) break;
      brute = s;
    }
    EXPECT_NEAR(r.search.rom_deg, brute, 0.02) << name;
    EXPECT_LE(r.search.first_contact_deg - r.search.rom_deg, 0.01 + 1e-9);
  }
}

TEST(RomEngine, DepthAtTheSeedStepIsTheOvershoot) {
  Engine& e = engine();
  const MotionResult r = simulate_motion(e.prepared->model, builtin_motion("abduction"), e.options);
  ASSERT_TRUE(r.impingement);
  // At the first impinging 1° step the neck has passed the contact angle by δ: the rim edge
  // sits Ri·cos φ below the neck surface distance … penetration ≈ rn − Ri·cos(φ_step).
  const double phi = r.search.first_impinging_step_deg * std::numbers::pi / 180;
  const double expected = e.hip.neck_radius - e.hip.cup_inner * std::cos(phi);
  EXPECT_NEAR(r.impingement->depth_mm, std::max(0.0, expected), 0.1);
  EXPECT_NEAR(r.impingement->centroid_mm.norm(), e.hip.cup_inner, 0.5);
}

}  // namespace
}  // namespace orthosim::rom
