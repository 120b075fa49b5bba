// Acceptance of issue 5 on the hip phantoms (issue 3): cam vs healthy femur on the same pelvis,
// right = mirrored left, invariance under a rigid motion of the whole input.
#include <gtest/gtest.h>

#include <map>
#include <random>

#include "orthosim/phantom/hip_phantom.hpp"
#include "orthosim/rom/hip_setup.hpp"

namespace orthosim::rom {
namespace {

constexpr std::size_t kFacets = 40000;

std::map<std::string, MotionResult> six(const mesh::TriangleMesh& pelvis, const mesh::TriangleMesh& femur,
                                        const anatomy::Landmarks& landmarks) {
  RomOptions o;
  const auto hip = prepare_hip(pelvis, femur, landmarks, {}, o, "pelvis", "femur");
  std::map<std::string, MotionResult> out;
  for (const auto& n : six_movement_names()) out[n] = simulate_motion(hip->model, builtin_motion(n), o);
  return out;
}

const phantom::HipPhantom& phantom_of(phantom::HipVariant v, anatomy::Side s) {
  static std::map<std::pair<int, int>, phantom::HipPhantom> cache;
  const auto key = std::make_pair(static_cast<int>(v), static_cast<int>(s));
  auto it = cache.find(key);
  if (it == cache.end()) {
    phantom::HipPhantomParameters p;
    p.variant = v;
    p.side = s;
    it = cache.emplace(key, phantom::make_hip_phantom(phantom::low_resolution(p, kFacets))).first;
  }
  return it->second;
}

std::map<std::string, MotionResult>& healthy_left() {
  static auto r = [] {
    const auto& h = phantom_of(phantom::HipVariant::kHealthy, anatomy::Side::left);
    return six(h.pelvis, h.femur, h.landmarks);
  }();
  return r;
}

TEST(RomPhantom, CamReducesIr90AndFlexionNotAbductionOrEr90) {
  const auto& healthy = healthy_left();
  const auto& camp = phantom_of(phantom::HipVariant::kCam, anatomy::Side::left);
  const auto& hp = phantom_of(phantom::HipVariant::kHealthy, anatomy::Side::left);
  const auto cam = six(hp.pelvis, camp.femur, camp.landmarks);  // same pelvis
  for (const auto& n : six_movement_names()) {
    std::cout << n << ": healthy " << healthy.at(n).search.rom_deg << " (" << healthy.at(n).search.rom_deg_seed_steps
              << ")  cam " << cam.at(n).search.rom_deg << " (" << cam.at(n).search.rom_deg_seed_steps << ")";
    if (cam.at(n).impingement) std::cout << "  cam: " << cam.at(n).impingement->clock << " " << cam.at(n).impingement->structures.front();
    std::cout << "\n";
  }
  EXPECT_GE(healthy.at("ir90").search.rom_deg - cam.at("ir90").search.rom_deg, 10.0);
  EXPECT_GE(healthy.at("flexion").search.rom_deg - cam.at("flexion").search.rom_deg, 5.0);
  EXPECT_LE(std::abs(healthy.at("abduction").search.rom_deg - cam.at("abduction").search.rom_deg), 3.0);
  EXPECT_LE(std::abs(healthy.at("er90").search.rom_deg - cam.at("er90").search.rom_deg), 3.0);
  // A physiologically plausible bony range for the healthy hip.
  EXPECT_GE(healthy.at("flexion").search.rom_deg, 95.0);
  EXPECT_LE(healthy.at("flexion").search.rom_deg, 135.0);
  EXPECT_GE(healthy.at("ir90").search.rom_deg, 15.0);
  for (const auto& n : six_movement_names()) EXPECT_TRUE(healthy.at(n).search.impinged) << n;
}

TEST(RomPhantom, RightHipIsTheMirroredLeftHip) {
  const auto& left = healthy_left();
  const auto& r = phantom_of(phantom::HipVariant::kHealthy, anatomy::Side::right);
  const auto right = six(r.pelvis, r.femur, r.landmarks);
  for (const auto& n : six_movement_names()) {
    EXPECT_NEAR(right.at(n).search.rom_deg, left.at(n).search.rom_deg, 0.05) << n;
    if (left.at(n).impingement && right.at(n).impingement) {
      EXPECT_NEAR(right.at(n).impingement->clock_hours, left.at(n).impingement->clock_hours, 0.05) << n;
    }
  }
}

TEST(RomPhantom, RigidMotionOfTheWholeInputChangesNothing) {
  const auto& left = healthy_left();
  const auto& h = phantom_of(phantom::HipVariant::kHealthy, anatomy::Side::left);
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> u(-1, 1);
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = Eigen::AngleAxisd(2.5, Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized()).toRotationMatrix();
  t.translation() = Eigen::Vector3d(250 * u(rng), 250 * u(rng), 250 * u(rng));
  mesh::TriangleMesh pelvis = h.pelvis, femur = h.femur;
  for (auto& v : pelvis.vertices) v = t * v;
  for (auto& v : femur.vertices) v = t * v;
  anatomy::Landmarks l;
  for (const auto& lm : h.landmarks.all()) l.add(lm.name, t * lm.position_mm);
  const auto moved = six(pelvis, femur, l);
  for (const auto& n : six_movement_names()) {
    EXPECT_NEAR(moved.at(n).search.rom_deg, left.at(n).search.rom_deg, 0.05) << n;
  }
}

TEST(RomPhantom, RefinedIr90AgreesWithABruteForceSweep) {
  const auto& h = phantom_of(phantom::HipVariant::kCam, anatomy::Side::left);
  RomOptions o;
  const auto hip = prepare_hip(h.pelvis, h.femur, h.landmarks, {}, o, "pelvis", "femur");
  const Motion m = builtin_motion("ir90");
  const MotionResult r = simulate_motion(hip->model, m, o);
  ASSERT_TRUE(r.search.impinged);
  const ProbeFn probe = make_probe(hip->model, m, o);
  double brute = r.search.rom_deg_seed_steps;
  for (int k = 1; k <= 100; ++k) {
    const double s = r.search.rom_deg_seed_steps + 0.01 * k;
    if (probe(s, false).impinging) break;
    brute = s;
  }
  EXPECT_NEAR(r.search.rom_deg, brute, 0.02);
}

}  // namespace
}  // namespace orthosim::rom
