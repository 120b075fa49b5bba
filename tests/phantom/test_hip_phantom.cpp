// The parametric hip phantom (phantom/hip_phantom.hpp) against its own ground truth: closed
// outward surfaces, landmarks on the construction, joint space, alpha and CE angles measured on
// the meshes, mirror symmetry and determinism. Low resolutions: none of these needs more.
#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <cmath>
#include <functional>
#include <map>
#include <tuple>

#include "orthosim/anatomy/alpha_angle.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/geometry/closest_point_triangle.hpp"
#include "orthosim/geometry/sphere_fit.hpp"
#include "orthosim/mesh/checks.hpp"
#include "orthosim/phantom/hip_phantom.hpp"
#include "support/cli.hpp"
#include "support/sanitizer.hpp"

namespace {
using namespace orthosim;
using Eigen::Vector3d;
using anatomy::Side;
using phantom::HipVariant;

constexpr std::size_t kLow = 6000;
constexpr std::size_t kMedium = 12000;

phantom::HipPhantomParameters params(HipVariant v, Side s = Side::left, std::size_t facets = kMedium) {
  phantom::HipPhantomParameters p;
  p.variant = v;
  p.side = s;
  return phantom::low_resolution(p, facets);
}

const phantom::HipPhantom& cached(HipVariant v, Side s = Side::left, std::size_t facets = kMedium) {
  static std::map<std::tuple<int, int, std::size_t>, phantom::HipPhantom> cache;
  const auto key = std::make_tuple(static_cast<int>(v), static_cast<int>(s), facets);
  auto it = cache.find(key);
  if (it == cache.end()) it = cache.emplace(key, phantom::make_hip_phantom(params(v, s, facets))).first;
  return it->second;
}

/// Minimum distance between two meshes: vertex-to-triangle both ways, over the pairs within
/// `reach` (a bucket grid of triangle bounding boxes makes the brute force cheap).
double min_distance_one_way(const mesh::TriangleMesh& from, const mesh::TriangleMesh& to, double reach) {
  const double cell = reach;
  auto key = [&](const Vector3d& p) {
    return std::make_tuple(static_cast<int>(std::floor(p.x() / cell)), static_cast<int>(std::floor(p.y() / cell)),
                           static_cast<int>(std::floor(p.z() / cell)));
  };
  std::map<std::tuple<int, int, int>, std::vector<std::size_t>> grid;
  for (std::size_t t = 0; t < to.triangle_count(); ++t) {
    Vector3d lo = to.corner(t, 0).cwiseMin(to.corner(t, 1)).cwiseMin(to.corner(t, 2));
    Vector3d hi = to.corner(t, 0).cwiseMax(to.corner(t, 1)).cwiseMax(to.corner(t, 2));
    const auto [x0, y0, z0] = key(lo);
    const auto [x1, y1, z1] = key(hi);
    for (int x = x0; x <= x1; ++x)
      for (int y = y0; y <= y1; ++y)
        for (int z = z0; z <= z1; ++z) grid[{x, y, z}].push_back(t);
  }
  double best = reach * reach;
  for (const auto& p : from.vertices) {
    const auto [x, y, z] = key(p);
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          auto it = grid.find({x + dx, y + dy, z + dz});
          if (it == grid.end()) continue;
          for (std::size_t t : it->second) {
            best = std::min(best, geometry::closest_point_on_triangle(p, to.corner(t, 0), to.corner(t, 1), to.corner(t, 2)).squared_distance);
          }
        }
  }
  return std::sqrt(best);
}

double min_distance(const mesh::TriangleMesh& a, const mesh::TriangleMesh& b, double reach = 6.0) {
  return std::min(min_distance_one_way(a, b, reach), min_distance_one_way(b, a, reach));
}

double distance_to_mesh(const Vector3d& p, const mesh::TriangleMesh& m) {
  double best = 1e18;
  for (std::size_t t = 0; t < m.triangle_count(); ++t) {
    best = std::min(best, geometry::closest_point_on_triangle(p, m.corner(t, 0), m.corner(t, 1), m.corner(t, 2)).squared_distance);
  }
  return std::sqrt(best);
}

std::vector<Vector3d> region_vertices(const mesh::TriangleMesh& m, const std::vector<std::uint8_t>& labels,
                                      const std::vector<std::string>& names, const std::string& name) {
  const auto id = static_cast<std::uint8_t>(std::find(names.begin(), names.end(), name) - names.begin());
  std::vector<Vector3d> out;
  for (std::size_t t = 0; t < m.triangle_count(); ++t) {
    if (labels[t] == id) for (int c = 0; c < 3; ++c) out.push_back(m.corner(t, c));
  }
  return out;
}

TEST(HipPhantom, EveryVariantAndSideIsAClosedOutwardManifoldAtTwoResolutions) {
  ORTHOSIM_RELEASE_SUITE_ONLY("2 min; the other HipPhantom tests build every variant once");
  for (auto v : {HipVariant::kHealthy, HipVariant::kCam, HipVariant::kPincer, HipVariant::kMixed}) {
    for (auto s : {Side::left, Side::right}) {
      for (std::size_t facets : {kLow, kMedium}) {
        const auto& ph = cached(v, s, facets);
        for (const auto* m : {&ph.pelvis, &ph.femur}) {
          const mesh::MeshCheck c = mesh::check_mesh(*m);
          SCOPED_TRACE(std::string(phantom::to_string(v)) + " " + anatomy::to_string(s) + " " +
                       std::to_string(facets) + (m == &ph.pelvis ? " pelvis" : " femur"));
          EXPECT_TRUE(c.watertight());
          EXPECT_TRUE(c.manifold());
          EXPECT_TRUE(c.outward_oriented());
          EXPECT_EQ(c.non_finite_vertices, 0u);
          // The facet count follows the request (within 15 %).
          EXPECT_NEAR(static_cast<double>(m->triangle_count()), static_cast<double>(facets), 0.15 * facets);
        }
        EXPECT_EQ(ph.pelvis_regions.size(), ph.pelvis.triangle_count());
        EXPECT_EQ(ph.femur_regions.size(), ph.femur.triangle_count());
      }
    }
  }
}

TEST(HipPhantom, LandmarksAgreeWithTheFittedSpheresAndFormTheAnteriorPelvicPlane) {
  const auto& ph = cached(HipVariant::kHealthy);
  const auto& L = ph.landmarks;
  for (const char* n : {"ASIS_L", "ASIS_R", "PT_L", "PT_R", "HC", "FHC", "FE_MED", "FE_LAT"}) EXPECT_TRUE(L.has(n)) << n;
  // HC = acetabulum sphere centre, FHC = head sphere centre, within 0.1 mm.
  const auto cup = region_vertices(ph.pelvis, ph.pelvis_regions, phantom::pelvis_region_names(), "acetabulum");
  const auto head = region_vertices(ph.femur, ph.femur_regions, phantom::femur_region_names(), "head");
  const geometry::SphereFit cup_fit = geometry::fit_sphere(cup);
  const geometry::SphereFit head_fit = geometry::fit_sphere(head);
  EXPECT_LT((cup_fit.centre - L.at("HC")).norm(), 0.1);
  EXPECT_LT((head_fit.centre - L.at("FHC")).norm(), 0.1);
  EXPECT_NEAR(cup_fit.radius, 27.0, 0.1);
  EXPECT_NEAR(head_fit.radius, 24.0, 0.1);
  // The anterior pelvic plane holds both ASIS and the PT midpoint, and the pelvic frame built
  // from it (Fig. 5-10) is the phantom's frame: X lateral (+x for a left hip), Z superior.
  const Vector3d pt_mid = 0.5 * (L.at("PT_L") + L.at("PT_R"));
  const Vector3d x = (L.at("ASIS_L") - L.at("ASIS_R")).normalized();
  const Vector3d normal = x.cross(pt_mid - L.at("ASIS_R")).normalized();
  EXPECT_NEAR(normal.dot(L.at("ASIS_L") - L.at("ASIS_R")), 0.0, 1e-9);
  EXPECT_NEAR(std::abs(normal.y()), 1.0, 1e-9);
  EXPECT_NEAR(x.x(), 1.0, 1e-12);
  // The left-side landmarks lie on the hemipelvis surface.
  EXPECT_LT(distance_to_mesh(L.at("ASIS_L"), ph.pelvis), 0.3);
  EXPECT_LT(distance_to_mesh(L.at("PT_L"), ph.pelvis), 0.3);
  // Femoral frame = pelvic frame in the neutral pose: epicondyle midpoint straight below FHC.
  const Vector3d fe_mid = 0.5 * (L.at("FE_MED") + L.at("FE_LAT"));
  EXPECT_NEAR((L.at("FHC") - fe_mid).normalized().z(), 1.0, 1e-12);
  EXPECT_GT((L.at("FHC") - fe_mid).norm(), 350.0);
}

TEST(HipPhantom, BonesDoNotTouchInNeutralAndTheGapIsTheJointSpace) {
  // Every variant at a low resolution: the bones are apart by the joint space less the chord
  // error of the cup's facets (concave side, about edge²/(6·radius)).
  for (auto v : {HipVariant::kHealthy, HipVariant::kCam, HipVariant::kPincer, HipVariant::kMixed}) {
    const auto& ph = cached(v);
    const double d = min_distance(ph.pelvis, ph.femur);
    EXPECT_GT(d, 2.8) << phantom::to_string(v);
    EXPECT_LT(d, 3.0 + 1e-3) << phantom::to_string(v);
  }
  // The dissertation's resolution (femur 65k, pelvis 80k facets): the gap is the joint space.
  phantom::HipPhantomParameters p;
  p.variant = HipVariant::kMixed;
  p.joint_space_mm = 1.5;
  const auto ph = phantom::make_hip_phantom(p);
  EXPECT_NEAR(min_distance(ph.pelvis, ph.femur), 1.5, 0.03);
}

TEST(HipPhantom, MeasuredAlphaAngleIsTheRequestedOne) {
  for (double alpha : {42.0, 55.0, 70.0, 85.0}) {
    auto p = params(HipVariant::kCam);
    p.alpha_deg = alpha;
    const auto ph = phantom::make_hip_phantom(p);
    // Measured again here from the mesh and the landmarks, as `anatomy alpha` does.
    const Vector3d fhc = ph.landmarks.at("FHC");
    const Vector3d sup = (fhc - 0.5 * (ph.landmarks.at("FE_MED") + ph.landmarks.at("FE_LAT"))).normalized();
    const auto r = anatomy::measure_alpha_angle(ph.femur, fhc, sup, -Vector3d::UnitY());
    EXPECT_NEAR(r.max_alpha_deg, alpha, 3.0) << "requested " << alpha;
    EXPECT_NEAR(ph.truth.alpha_max_deg, alpha, 3.0);
    // The phantom's head is an exact sphere: the threshold derived from its sphericity is the
    // floor the cam was calibrated at, and the contour leaves the circle once, for the neck.
    EXPECT_DOUBLE_EQ(r.threshold_mm, p.alpha_tolerance_mm);
    EXPECT_LT(r.head.surface_tolerance_mm, 0.1);
    EXPECT_TRUE(r.warnings.empty()) << r.warnings.front();
    EXPECT_FALSE(r.max_exit.returns_inside);
    EXPECT_EQ(r.max_exit.ignored_exceedances, 0);
  }
  const auto& healthy = cached(HipVariant::kHealthy);
  EXPECT_NEAR(healthy.truth.alpha_max_deg, 42.0, 4.0);
  EXPECT_LT(healthy.truth.alpha_max_deg, 50.0);  // below the 55° cam threshold (Nötzli)
}

TEST(HipPhantom, PincerCentreEdgeAngleIsTheRequestedOne) {
  EXPECT_NEAR(cached(HipVariant::kHealthy).truth.ce_angle_deg, 30.0, 2.0);
  EXPECT_NEAR(cached(HipVariant::kPincer).truth.ce_angle_deg, 40.0, 2.0);
  auto p = params(HipVariant::kPincer, Side::left, kLow);
  p.ce_angle_deg = 45.0;
  const auto ph = phantom::make_hip_phantom(p);
  EXPECT_NEAR(phantom::measure_ce_angle(ph.pelvis, Vector3d::Zero(), Vector3d::UnitZ(), Vector3d::UnitX(), 27.0), 45.0, 2.0);
  // Right side: lateral is −x.
  const auto& right = cached(HipVariant::kPincer, Side::right);
  EXPECT_NEAR(phantom::measure_ce_angle(right.pelvis, Vector3d::Zero(), Vector3d::UnitZ(), -Vector3d::UnitX(), 27.0), 40.0, 2.0);
}

TEST(HipPhantom, RightIsTheExactMirrorOfLeft) {
  const auto& l = cached(HipVariant::kMixed, Side::left);
  const auto& r = cached(HipVariant::kMixed, Side::right);
  for (auto [a, b] : {std::pair{&l.pelvis, &r.pelvis}, std::pair{&l.femur, &r.femur}}) {
    ASSERT_EQ(a->vertex_count(), b->vertex_count());
    ASSERT_EQ(a->triangle_count(), b->triangle_count());
    for (std::size_t i = 0; i < a->vertex_count(); ++i) {
      ASSERT_EQ(b->vertices[i], Vector3d(-a->vertices[i].x(), a->vertices[i].y(), a->vertices[i].z()));
    }
    for (std::size_t t = 0; t < a->triangle_count(); ++t) {
      const auto& ta = a->triangles[t];
      ASSERT_EQ(b->triangles[t], (std::array<std::int32_t, 3>{ta[0], ta[2], ta[1]}));
    }
  }
  EXPECT_EQ(l.pelvis_regions, r.pelvis_regions);
  EXPECT_EQ(l.femur_regions, r.femur_regions);
  auto mirrored = [](Vector3d v) { v.x() = -v.x(); return v; };
  EXPECT_EQ(r.landmarks.at("ASIS_R"), mirrored(l.landmarks.at("ASIS_L")));
  EXPECT_EQ(r.landmarks.at("ASIS_L"), mirrored(l.landmarks.at("ASIS_R")));
  EXPECT_EQ(r.landmarks.at("PT_R"), mirrored(l.landmarks.at("PT_L")));
  EXPECT_EQ(r.landmarks.at("FE_LAT"), mirrored(l.landmarks.at("FE_LAT")));
  EXPECT_EQ(r.landmarks.at("HC"), l.landmarks.at("HC"));
}

TEST(HipPhantom, SameParametersSameMeshesForAnyThreadCount) {
  const auto p = params(HipVariant::kCam, Side::left, kLow);
  phantom::HipPhantom one, two;
  {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, 1);
    one = phantom::make_hip_phantom(p);
  }
  {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, 2);
    two = phantom::make_hip_phantom(p);
  }
  EXPECT_EQ(one.femur.vertices, two.femur.vertices);
  EXPECT_EQ(one.femur.triangles, two.femur.triangles);
  EXPECT_EQ(one.pelvis.vertices, two.pelvis.vertices);
  EXPECT_EQ(one.pelvis.triangles, two.pelvis.triangles);
  EXPECT_EQ(one.truth.alpha_max_deg, two.truth.alpha_max_deg);
}

TEST(HipPhantom, TheFemurAloneIsTheSameFemurBitForBit) {
  // Registration studies build only the femur; it must be the femur of the whole phantom.
  for (Side side : {Side::left, Side::right}) {
    const auto& both = cached(HipVariant::kCam, side);
    const phantom::HipPhantom alone = phantom::make_hip_phantom(params(HipVariant::kCam, side), phantom::PhantomBones::kFemurOnly);
    EXPECT_EQ(alone.femur.vertices, both.femur.vertices);
    EXPECT_EQ(alone.femur.triangles, both.femur.triangles);
    EXPECT_EQ(alone.femur_regions, both.femur_regions);
    EXPECT_EQ(alone.truth.head_centre_mm, both.truth.head_centre_mm);
    EXPECT_EQ(alone.truth.head_radius_mm, both.truth.head_radius_mm);
    EXPECT_EQ(alone.truth.neck_axis, both.truth.neck_axis);
    EXPECT_EQ(alone.truth.alpha_max_deg, both.truth.alpha_max_deg);
    EXPECT_EQ(alone.truth.cam_top_deg, both.truth.cam_top_deg);
    EXPECT_EQ(alone.landmarks.at("FHC"), both.landmarks.at("FHC"));
    EXPECT_EQ(alone.landmarks.at("FE_LAT"), both.landmarks.at("FE_LAT"));
    EXPECT_EQ(alone.femur_field(Vector3d(3, -2, 1)), both.femur_field(Vector3d(3, -2, 1)));
    EXPECT_EQ(alone.pelvis.triangle_count(), 0u);
    EXPECT_TRUE(alone.pelvis_regions.empty());
    EXPECT_FALSE(alone.pelvis_field);
    EXPECT_EQ(alone.truth.ce_angle_deg, 0.0);
    EXPECT_EQ(alone.truth.rim_coverage_deg, 0.0);
  }
}

TEST(HipPhantom, RegionsNameTheStructures) {
  const auto& ph = cached(HipVariant::kCam);
  std::vector<std::size_t> pelvis(phantom::pelvis_region_names().size()), femur(phantom::femur_region_names().size());
  for (auto l : ph.pelvis_regions) ++pelvis[l];
  for (auto l : ph.femur_regions) ++femur[l];
  for (std::size_t i = 0; i < pelvis.size(); ++i) EXPECT_GT(pelvis[i], 10u) << phantom::pelvis_region_names()[i];
  for (std::size_t i = 0; i < femur.size(); ++i) EXPECT_GT(femur[i], 10u) << phantom::femur_region_names()[i];
  // Acetabulum triangles lie on the cup sphere, head triangles on the head sphere.
  auto share_on_sphere = [](const std::vector<Vector3d>& pts, double r) {
    std::size_t n = 0;
    for (const auto& v : pts) n += std::abs(v.norm() - r) < 0.01;
    return static_cast<double>(n) / static_cast<double>(pts.size());
  };
  EXPECT_GT(share_on_sphere(region_vertices(ph.pelvis, ph.pelvis_regions, phantom::pelvis_region_names(), "acetabulum"), 27.0), 0.97);
  EXPECT_GT(share_on_sphere(region_vertices(ph.femur, ph.femur_regions, phantom::femur_region_names(), "head"), 24.0), 0.97);
  // The mesh lies on the implicit shape it came from.
  // The mesh lies on the implicit shape it came from: nearly every vertex within 0.05 mm (the
  // projection stops at creases and thin plates, which stay within half a voxel).
  auto on_field = [](const mesh::TriangleMesh& m, const std::function<double(const Vector3d&)>& f, double voxel) {
    std::size_t close = 0;
    for (const auto& v : m.vertices) {
      const double x = std::abs(f(v));
      close += x < 0.05;
      EXPECT_LT(x, 0.5 * voxel);
    }
    return static_cast<double>(close) / static_cast<double>(m.vertex_count());
  };
  EXPECT_GT(on_field(ph.femur, ph.femur_field, ph.truth.femur_voxel_mm), 0.98);
  EXPECT_GT(on_field(ph.pelvis, ph.pelvis_field, ph.truth.pelvis_voxel_mm), 0.95);
}

TEST(HipPhantom, RejectsBadParameters) {
  auto p = params(HipVariant::kHealthy);
  p.alpha_deg = 70.0;  // alpha needs a cam
  EXPECT_THROW(p.validate(), InputError);
  p = params(HipVariant::kCam);
  p.joint_space_mm = -1.0;
  EXPECT_THROW(phantom::make_hip_phantom(p), InputError);
  EXPECT_THROW(phantom::parse_clock("13:00", "--cam-clock"), InputError);
  EXPECT_THROW(phantom::parse_clock("1:75", "--cam-clock"), InputError);
  EXPECT_THROW(phantom::parse_hip_variant("bumpy"), InputError);
  EXPECT_DOUBLE_EQ(phantom::parse_clock("1:30", "x"), 1.5);
  EXPECT_DOUBLE_EQ(phantom::parse_clock("12", "x"), 0.0);
  EXPECT_EQ(phantom::format_clock(2.5), "2:30");
  EXPECT_EQ(phantom::format_clock(0.0), "12:00");
}

TEST(HipPhantomCli, WritesByteIdenticalFilesAndAlphaReadsThemBack) {
  test::TempDir a, b;
  const std::string args = "phantom hip --variant cam --facets 6000 --out ";
  const auto r1 = test::run_cli(args + a.path().string());
  ASSERT_EQ(r1.exit_code, 0) << r1.err;
  const auto r2 = test::run_cli(args + b.path().string());
  ASSERT_EQ(r2.exit_code, 0) << r2.err;
  for (const char* f : {"pelvis.stl", "femur.stl", "landmarks.mrk.json", "landmarks.csv", "pelvis_regions.csv",
                        "femur_regions.csv", "phantom.json"}) {
    const std::string x = test::slurp(a / f);
    EXPECT_FALSE(x.empty()) << f;
    EXPECT_EQ(x, test::slurp(b / f)) << f;
  }
  const auto info = test::run_cli("mesh info " + (a / "femur.stl").string());
  ASSERT_EQ(info.exit_code, 0) << info.err;
  EXPECT_NE(info.out.find("watertight         yes"), std::string::npos) << info.out;
  EXPECT_NE(info.out.find("outward oriented   yes"), std::string::npos) << info.out;
  const auto alpha = test::run_cli("anatomy alpha --femur " + (a / "femur.stl").string() + " --landmarks " +
                                   (a / "landmarks.mrk.json").string() + " --json");
  ASSERT_EQ(alpha.exit_code, 0) << alpha.err;
  const auto doc = nlohmann::json::parse(alpha.out);
  EXPECT_NEAR(doc["max_alpha_deg"].get<double>(), 70.0, 3.0);
  EXPECT_EQ(doc["clocks"].size(), 12u);
  const auto regions = test::slurp(a / "femur_regions.csv");
  EXPECT_EQ(regions.rfind("triangle,region\n", 0), 0u);
}

TEST(HipPhantomCli, BadInputIsAOneLineErrorWithExitCode2) {
  test::TempDir d;
  for (const std::string bad : {"--variant bumpy", "--variant healthy --alpha-deg 70", "--variant cam --cam-clock 13:00",
                                "--side middle"}) {
    const auto r = test::run_cli("phantom hip " + bad + " --facets 4000 --out " + d.path().string());
    EXPECT_EQ(r.exit_code, 2) << bad;
    EXPECT_EQ(r.err.rfind("orthosim: error: ", 0), 0u) << r.err;
  }
  const auto r = test::run_cli("anatomy alpha --femur /nonexistent.stl --landmarks /nonexistent.csv");
  EXPECT_EQ(r.exit_code, 2);
}

}  // namespace
