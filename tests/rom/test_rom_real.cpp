// Range of motion on real segmented hips (issue 21 acceptance) and on a joint without joint
// space: the six motions in physiological bony ranges, contacts inside the socket counted as
// articular and not as impingement, the answer nearly independent of which sphere centre is the
// hip centre.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <sstream>
#include <vector>

#include <fmt/format.h>

#include <nlohmann/json.hpp>

#include "orthosim/core/error.hpp"
#include "orthosim/phantom/hip_phantom.hpp"
#include "orthosim/rom/hip_setup.hpp"
#include "support/cli.hpp"
#include "support/real_data.hpp"
#include "support/sanitizer.hpp"

namespace orthosim::rom {
namespace {

using nlohmann::json;

// The ranges of bony (no soft tissue) ROM the issue and ../shared/data/real/README.md give.
const std::map<std::string, std::pair<double, double>>& physiological_ranges() {
  static const std::map<std::string, std::pair<double, double>> r{
      {"flexion", {100, 145}}, {"extension", {25, 95}}, {"abduction", {40, 90}},
      {"adduction", {15, 50}}, {"er90", {50, 120}},     {"ir90", {10, 55}}};
  return r;
}

json run_rom(const std::filesystem::path& dir, const std::string& extra, const test::TempDir& out) {
  const auto r = test::run_cli(fmt::format("rom --pelvis {0}/pelvis.stl --femur {0}/femur.stl --landmarks "
                                           "{0}/landmarks.mrk.json {1} --quiet --out {2}",
                                           dir.string(), extra, out.path().string()));
  EXPECT_EQ(r.exit_code, 0) << r.err;
  if (r.exit_code != 0) return json();
  return json::parse(test::slurp(out / "rom.json"));
}

void expect_physiological(const json& doc, const std::string& name) {
  ASSERT_TRUE(doc.is_object()) << name;
  for (const auto& m : doc["motions"]) {
    const std::string motion = m["name"];
    const auto [lo, hi] = physiological_ranges().at(motion);
    const double rom = m["rom_deg"];
    EXPECT_TRUE(m["impinged"].get<bool>()) << name << " " << motion;
    EXPECT_FALSE(m["start_impinging"].get<bool>()) << name << " " << motion;
    EXPECT_GE(rom, lo) << name << " " << motion;
    EXPECT_LE(rom, hi) << name << " " << motion;
    // Ended by an extra-articular contact, named from the geometry.
    EXPECT_EQ(m["impingement"]["articular_contact_count"].get<int>(), 0) << name << " " << motion;
    for (const auto& s : m["impingement"]["structures"]) {
      EXPECT_EQ(s.get<std::string>().find("(articular)"), std::string::npos) << name << " " << motion << ": " << s;
    }
    // The issue: "with articular contacts excluded this should be a few degrees".
    EXPECT_LT(std::abs(m["centre_sensitivity_deg"].get<double>()), 5.0) << name << " " << motion;
  }
}

TEST(RomReal, LibhipM1GivesPhysiologicalRangesFromAHemipelvisAndAProximalFemur) {
  ORTHOSIM_REAL_CASE_OR_SKIP(dir, "libhip_m1_l");
  test::TempDir out;
  const json doc = run_rom(dir, "", out);
  expect_physiological(doc, "libhip_m1_l");
  EXPECT_EQ(doc["frames"]["pelvic_frame"]["method"], "left-axis");
  EXPECT_EQ(doc["frames"]["femoral_frame"]["method"], "shaft");
  EXPECT_EQ(doc["frames"]["side"], "left");
  EXPECT_GT(doc["joint_space_at_neutral"]["min_mm"].get<double>(), 0.5);
  EXPECT_FALSE(doc["notes"].empty());  // says how the frames were made from partial anatomy
}

TEST(RomReal, BmfGivesPhysiologicalRangesOnceItsLeftRightAxisIsGiven) {
  ORTHOSIM_REAL_CASE_OR_SKIP(dir, "bmf_vhf_r");
  {
    // Its markups say LPS, but its +x is anterior: refused, with the remedy.
    const auto r = test::run_cli(fmt::format("rom --pelvis {0}/pelvis.stl --femur {0}/femur.stl --landmarks "
                                             "{0}/landmarks.mrk.json --quiet --out /nonexistent/never",
                                             dir.string()));
    EXPECT_EQ(r.exit_code, 2);
    EXPECT_NE(r.err.find("is not the patient's left-right axis"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("--left-axis"), std::string::npos) << r.err;
  }
  test::TempDir out;
  const json doc = run_rom(dir, "--left-axis +y", out);
  expect_physiological(doc, "bmf_vhf_r");
  EXPECT_EQ(doc["frames"]["side"], "right");
  EXPECT_EQ(doc["frames"]["femoral_frame"]["method"], "epicondyles");
  // The head nearly touches the socket (0.2 mm): with articular contacts counted, extension
  // and ER90 end inside the socket, far below their bony range.
  test::TempDir out2;
  const json with = run_rom(dir, "--left-axis +y --include-articular", out2);
  ASSERT_TRUE(with.is_object());
  double lowest_er90 = 1e9;
  for (const auto& m : with["motions"]) {
    if (m["name"] == "er90") lowest_er90 = m["rom_deg"];
  }
  EXPECT_LT(lowest_er90, physiological_ranges().at("er90").first);
}

TEST(ImpingeReal, HeadOnSocketContactsAreArticularAndNotImpingement) {
  ORTHOSIM_REAL_CASE_OR_SKIP(dir, "bmf_vhf_r");
  test::TempDir out;
  auto impinge = [&](const std::string& extra) {
    const auto r = test::run_cli(fmt::format("impinge --pelvis {0}/pelvis.stl --femur {0}/femur.stl --landmarks "
                                             "{0}/landmarks.mrk.json --left-axis +y --flexion -25 --threshold 0.5 --json "
                                             "--contacts {1}/contacts.csv {2}",
                                             dir.string(), out.path().string(), extra));
    EXPECT_EQ(r.exit_code, 0) << r.err;
    return r.exit_code == 0 ? json::parse(r.out) : json();
  };
  // 25° of extension: the head lies within 0.5 mm of its socket and nothing else is near.
  const json apart = impinge("");
  ASSERT_TRUE(apart.is_object());
  EXPECT_TRUE(apart["articular_surfaces"].get<bool>());
  EXPECT_FALSE(apart["impinging"].get<bool>());
  EXPECT_EQ(apart["contact_count"].get<std::size_t>(), 0u);
  const std::size_t articular = apart["articular_contact_count"].get<std::size_t>();
  EXPECT_GT(articular, 50u);
  const json counted = impinge("--include-articular");
  ASSERT_TRUE(counted.is_object());
  EXPECT_TRUE(counted["impinging"].get<bool>());
  EXPECT_EQ(counted["contact_count"].get<std::size_t>(), articular);
  // Every contact listed is flagged articular, on the socket or the inner half of its rim.
  const std::string csv = test::slurp(out / "contacts.csv");
  EXPECT_NE(csv.find(",articular,pelvis_part,femur_on_head\n"), std::string::npos);
  std::istringstream lines(csv);
  std::string line;
  std::getline(lines, line);  // header
  std::size_t rows = 0;
  while (std::getline(lines, line)) {
    std::vector<std::string> cols;
    std::istringstream fields(line);
    for (std::string f; std::getline(fields, f, ',');) cols.push_back(f);
    ASSERT_EQ(cols.size(), 12u) << line;
    EXPECT_EQ(cols[9], "1") << line;
    EXPECT_NE(cols[10], "outside") << line;
    ++rows;
  }
  EXPECT_EQ(rows, articular);
}

TEST(RomReal, TheCoarseOpenOpenSimPelvisIsRefusedNamingTheCause) {
  ORTHOSIM_REAL_CASE_OR_SKIP(dir, "opensim_gait2392_r");
  const auto r = test::run_cli(fmt::format("rom --pelvis {0}/pelvis.stl --femur {0}/femur.stl --landmarks "
                                           "{0}/landmarks.mrk.json --left-axis -z --quiet --out /nonexistent/never",
                                           dir.string()));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_NE(r.err.find("pelvis.stl: not a closed surface"), std::string::npos) << r.err;
}

// A joint without joint space (as MRI segmentations often are): the phantom's femur scaled about
// its head centre so that the head overlaps the socket by 0.3 mm. Every pose touches inside the
// socket; none of it is impingement.
TEST(RomArticular, AHeadOverlappingItsSocketStillMovesToItsBonyRange) {
  ORTHOSIM_RELEASE_SUITE_ONLY("three ROM runs on 30k-facet phantoms");
  phantom::HipPhantomParameters p;
  p.joint_space_mm = 0.5;
  const phantom::HipPhantom ph = phantom::make_hip_phantom(phantom::low_resolution(p, 30000));
  const double scale = (ph.truth.acetabulum_radius_mm + 0.3) / ph.truth.head_radius_mm;
  mesh::TriangleMesh big = ph.femur;
  for (auto& v : big.vertices) v = ph.truth.head_centre_mm + scale * (v - ph.truth.head_centre_mm);
  RomOptions o;
  auto gap = prepare_hip(ph.pelvis, ph.femur, ph.landmarks, {}, o, "pelvis", "femur");
  auto overlap = prepare_hip(ph.pelvis, big, ph.landmarks, {}, o, "pelvis", "femur");
  ASSERT_TRUE(overlap->model.articular);
  for (const auto& n : six_movement_names()) {
    const MotionResult a = simulate_motion(gap->model, builtin_motion(n), o);
    const MotionResult b = simulate_motion(overlap->model, builtin_motion(n), o);
    EXPECT_FALSE(b.search.start_impinging) << n;
    ASSERT_TRUE(b.impingement) << n;
    EXPECT_EQ(b.impingement->articular_contact_count, 0u) << n;
    // A femur 3 % larger meets the pelvis at a somewhat different angle (its neck is thicker, its
    // shaft farther out), never at the start.
    EXPECT_LT(std::abs(b.search.rom_deg - a.search.rom_deg), 10.0) << n;
  }
  // Counting head-on-socket contacts, the overlapping bones already touch at neutral: refused
  // with the location, not a silent ROM of 0.
  RomOptions all = o;
  all.include_articular = true;
  try {
    prepare_hip(ph.pelvis, big, ph.landmarks, {}, all, "pelvis", "femur");
    FAIL() << "expected the neutral pose to be refused";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("femoral head vs acetabular"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("(articular)"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace orthosim::rom
