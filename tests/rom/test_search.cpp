#include "orthosim/rom/search.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "orthosim/core/error.hpp"

namespace orthosim::rom {
namespace {

// Analytic fixture: a clearance that closes as the angle grows, d(s) = a·(root − s) + thr, so
// that the bones touch (d < thr) exactly beyond s = root. Sign and slope are known; a curved
// variant checks the interpolation is not only exact for lines.
struct Fixture {
  double root = 0;
  double slope = 0.7;     // mm per degree
  double curvature = 0;   // mm per degree²
  double threshold = 0.1;
  int calls = 0;
  double distance(double s) const {
    const double x = root - s;
    return slope * x + curvature * x * std::abs(x) + threshold;
  }
  ProbeFn fn() {
    return [this](double s, bool want) {
      ++calls;
      const double d = distance(s);
      return Probe{d < threshold, want ? d : std::numeric_limits<double>::infinity()};
    };
  }
};

TEST(RomSearch, SeedStepsAreTheLastFreeIncrement) {
  Fixture f;
  f.root = 37.4;
  SearchOptions o;
  o.refine = false;
  const SearchResult r = search_rom(f.fn(), o);
  EXPECT_TRUE(r.impinged);
  EXPECT_FALSE(r.start_impinging);
  EXPECT_DOUBLE_EQ(r.rom_deg_seed_steps, 37.0);
  EXPECT_DOUBLE_EQ(r.first_impinging_step_deg, 38.0);
  EXPECT_DOUBLE_EQ(r.rom_deg, 37.0);
  EXPECT_EQ(r.step_evaluations, 39);  // s = 0 .. 38
}

TEST(RomSearch, RefinementBracketsTheRootToTheTolerance) {
  for (double root : {0.37, 12.004, 37.4, 88.999, 101.5}) {
    for (double curvature : {0.0, 0.05, -0.002}) {
      Fixture f;
      f.root = root;
      f.curvature = curvature;
      const SearchResult r = search_rom(f.fn());
      ASSERT_TRUE(r.impinged);
      EXPECT_LE(r.rom_deg, root + 1e-9) << root;
      EXPECT_GT(r.first_contact_deg, root - 1e-9) << root;
      EXPECT_LE(r.first_contact_deg - r.rom_deg, 0.01 + 1e-9) << root;
      EXPECT_EQ(std::floor(root), r.rom_deg_seed_steps);
    }
  }
}

TEST(RomSearch, RefinementWithoutDistanceBisects) {
  // A probe that never reports a distance: the refinement must still close the bracket.
  const double root = 53.2468;
  int calls = 0;
  ProbeFn probe = [&](double s, bool) {
    ++calls;
    return Probe{s > root, std::numeric_limits<double>::infinity()};
  };
  const SearchResult r = search_rom(probe);
  EXPECT_LE(r.rom_deg, root);
  EXPECT_GT(r.first_contact_deg, root);
  EXPECT_LE(r.first_contact_deg - r.rom_deg, 0.01 + 1e-9);
  EXPECT_LE(r.refine_evaluations, 16);
}

TEST(RomSearch, InterpolationNeedsFewProbesOnALinearClearance) {
  Fixture f;
  f.root = 64.321;
  const SearchResult r = search_rom(f.fn());
  EXPECT_LE(r.refine_evaluations, 4);
  EXPECT_LE(r.first_contact_deg - r.rom_deg, 0.01 + 1e-9);
}

TEST(RomSearch, AgreesWithABruteForceSweep) {
  // Non-monotone clearance with a single first contact: refined = brute-force 0.01° within 0.02°.
  auto d = [](double s) { return 3.0 * std::cos(s * 0.05) + 0.4 * std::sin(s * 0.7) - 1.0; };
  ProbeFn probe = [&](double s, bool want) {
    return Probe{d(s) < 0.1, want ? d(s) : std::numeric_limits<double>::infinity()};
  };
  double brute = 0;
  for (int k = 1; k <= 18000; ++k) {
    if (d(k * 0.01) < 0.1) break;
    brute = k * 0.01;
  }
  const SearchResult r = search_rom(probe);
  EXPECT_NEAR(r.rom_deg, brute, 0.02);
}

TEST(RomSearch, NoImpingementWithinTheLimit) {
  Fixture f;
  f.root = 500;
  SearchOptions o;
  o.limit_deg = 42.5;
  const SearchResult r = search_rom(f.fn(), o);
  EXPECT_FALSE(r.impinged);
  EXPECT_DOUBLE_EQ(r.rom_deg_seed_steps, 42.5);
  EXPECT_DOUBLE_EQ(r.rom_deg, 42.5);
}

TEST(RomSearch, StartPoseImpinging) {
  Fixture f;
  f.root = -3;
  const SearchResult r = search_rom(f.fn());
  EXPECT_TRUE(r.start_impinging);
  EXPECT_EQ(r.rom_deg, 0);
}

TEST(RomSearch, CustomStep) {
  Fixture f;
  f.root = 37.4;
  SearchOptions o;
  o.step_deg = 5;
  const SearchResult r = search_rom(f.fn(), o);
  EXPECT_DOUBLE_EQ(r.rom_deg_seed_steps, 35.0);
  EXPECT_NEAR(r.rom_deg, 37.4, 0.01);
  o.step_deg = 0;
  EXPECT_THROW(search_rom(f.fn(), o), InputError);
}

}  // namespace
}  // namespace orthosim::rom
