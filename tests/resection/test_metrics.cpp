// The resection metrics (issue 22) against ground truth: a known shape carved from the cam
// phantom (a ball on the head–neck junction at 1:30), the phantom's implicit surfaces, an
// analytic sphere, and the invariants "identical meshes give identical numbers and say that
// nothing can change" and "what is said unchanged by construction is unchanged".
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <functional>
#include <iostream>
#include <map>
#include <unistd.h>

#include "phantom_cases.hpp"
#include "orthosim/anatomy/alpha_angle.hpp"
#include "orthosim/anatomy/frames.hpp"
#include "orthosim/anatomy/head_neck.hpp"
#include "orthosim/anatomy/landmarks.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/mesh/io.hpp"
#include "orthosim/mesh/primitives.hpp"
#include "orthosim/phantom/hip_phantom.hpp"
#include "orthosim/resection/carve.hpp"
#include "orthosim/resection/metrics.hpp"
#include "orthosim/resection/neck.hpp"

namespace orthosim::resection {
namespace {

const phantom::HipPhantom& metrics_phantom(phantom::HipVariant v) { return testing::resection_phantom(v); }

struct MetricsSetup {
  anatomy::HipFrames frames;
  NeckAxis neck;                    ///< the pre-operative head and neck, as measure_resection uses
  anatomy::ClockFrame alpha_frame;  ///< the pre-operative head and neck, as measure_resection uses
  Eigen::Vector3d head_centre;
  double head_radius = 0;
};

MetricsSetup metrics_setup(const phantom::HipPhantom& ph) {
  MetricsSetup s;
  s.frames = anatomy::build_hip_frames(ph.landmarks, {}, &ph.pelvis, &ph.femur);
  const anatomy::HeadNeck hn = anatomy::measure_head_neck(ph.femur, s.frames.head_centre_mm);
  s.neck = NeckAxis{hn.head.centre, hn.neck.axis, hn.head.radius_mm};
  const Eigen::Matrix3d axes = s.frames.femur_from_femoral_frame.linear();
  s.alpha_frame = anatomy::ClockFrame::make(hn.neck.axis, axes.col(2), -anatomy::side_sign(s.frames.side) * axes.col(1));
  s.head_centre = hn.head.centre;
  s.head_radius = hn.head.radius_mm;
  return s;
}

/// First zero of f along the ray o + t·dir (t ≤ t_max), by marching and bisection.
double first_root(const std::function<double(const Eigen::Vector3d&)>& f, const Eigen::Vector3d& o,
                  const Eigen::Vector3d& dir, double t_max, double step = 0.2) {
  double a = 0;
  for (double t = step; t <= t_max; t += step) {
    if (f(o + t * dir) >= 0) {
      double lo = a, hi = t;
      for (int i = 0; i < 40; ++i) {
        const double m = 0.5 * (lo + hi);
        (f(o + m * dir) >= 0 ? hi : lo) = m;
      }
      return 0.5 * (lo + hi);
    }
    a = t;
  }
  return std::nan("");
}

/// The star-shaped section area (½∮ρ²) of the implicit solid f in the plane through `o`
/// spanned by up/front: the ground truth of the neck sections, without any mesh.
double implicit_section_area(const std::function<double(const Eigen::Vector3d&)>& f, const Eigen::Vector3d& o,
                             const Eigen::Vector3d& up, const Eigen::Vector3d& front, double reach, int rays = 720) {
  double area = 0;
  for (int k = 0; k < rays; ++k) {
    const double phi = 2 * M_PI * k / rays;
    const double rho = first_root(f, o, std::cos(phi) * up + std::sin(phi) * front, reach);
    area += 0.5 * rho * rho * (2 * M_PI / rays);
  }
  return area;
}

double metrics_clock_gap_h(double a, double b) {
  const double d = std::fmod(std::abs(a - b), 12.0);
  return std::min(d, 12.0 - d);
}

/// The femur minus a ball, by the planner's own carve (exact sphere field).
mesh::TriangleMesh carve_ball(const mesh::TriangleMesh& femur, const Eigen::Vector3d& c, double r) {
  SolidField ball = [c, r](const Eigen::Vector3d& p, Eigen::Vector3d* g) {
    const Eigen::Vector3d d = p - c;
    if (g) *g = d.norm() > 1e-12 ? Eigen::Vector3d(d.normalized()) : Eigen::Vector3d::UnitX();
    return d.norm() - r;
  };
  return carve(femur, ball, [c, r](const Eigen::Vector3d& p) { return (p - c).norm() < r + 2.0; });
}

TEST(ResectionMetrics, DepthMapOfASphereMinusABallIsTheAnalyticDepth) {
  // A sphere of radius 20 minus a ball of radius 6 centred 22 mm out: the deepest point of the
  // cut lies 22 − 6 = 16 mm from the centre, 4 mm below the surface (distance to a sphere is
  // R − |p| inside it).
  const mesh::TriangleMesh sphere = mesh::make_icosphere(Eigen::Vector3d::Zero(), 20.0, 5);
  const Eigen::Vector3d c(0, 0, 22);
  const mesh::TriangleMesh cut = carve_ball(sphere, c, 6.0);
  const std::vector<float> depth = resection_depth_map(sphere, cut);
  ASSERT_EQ(depth.size(), cut.vertices.size());
  double max_depth = 0, worst = 0;
  for (std::size_t v = 0; v < depth.size(); ++v) {
    max_depth = std::max(max_depth, static_cast<double>(depth[v]));
    const Eigen::Vector3d& p = cut.vertices[v];
    // Every vertex: its depth is the distance to the icosphere (≈ 20 − |p| within the chord
    // error 0.02 mm of a level-5 icosphere), 0 away from the ball.
    if ((p - c).norm() > 6.0 + 1e-6) {
      EXPECT_EQ(depth[v], 0.0f) << v;
    } else {
      worst = std::max(worst, std::abs(depth[v] - (20.0 - p.norm())));
    }
  }
  EXPECT_NEAR(max_depth, 4.0, 0.03);
  EXPECT_LT(worst, 0.03);
}

TEST(ResectionMetrics, IdenticalFemursGiveIdenticalFiguresAndSayNothingCanChange) {
  const auto& cam = metrics_phantom(phantom::HipVariant::kCam);
  const MetricsSetup s = metrics_setup(cam);
  ResectionMetricsInput in{&cam.femur, &cam.femur, s.frames, {cam.truth.head_centre_mm + 20 * cam.truth.neck_axis}, "cam"};
  const ResectionMetrics m = measure_resection(in);
  ASSERT_EQ(m.clocks.size(), 24u);
  for (const auto& c : m.clocks) {
    EXPECT_EQ(c.alpha_deg.before, c.alpha_deg.after) << c.clock_h;
    EXPECT_EQ(c.offset_mm.before, c.offset_mm.after) << c.clock_h;
    EXPECT_TRUE(c.alpha_unchanged && c.offset_unchanged) << c.clock_h;
    EXPECT_TRUE(std::isfinite(c.alpha_deg.before)) << c.clock_h;
  }
  for (const auto& p : m.sections) {
    EXPECT_EQ(p.area_mm2.before, p.area_mm2.after) << p.distance_mm;
    EXPECT_TRUE(p.unchanged);
  }
  EXPECT_EQ(m.alpha_max_deg.before, m.alpha_max_deg.after);
  EXPECT_EQ(m.min_before.area_mm2.before, m.min_after.area_mm2.after);
  EXPECT_EQ(m.at_junction.area_mm2.before, m.at_junction.area_mm2.after);
  ASSERT_EQ(m.at_regions.size(), 1u);
  EXPECT_EQ(m.at_regions[0].area_mm2.before, m.at_regions[0].area_mm2.after);
  EXPECT_EQ(m.max_depth_mm, 0.0);
  EXPECT_EQ(m.changed_vertices_after, 0u);
  EXPECT_EQ(m.changed_vertices_before, 0u);
  ASSERT_EQ(m.unchanged_by_construction.size(), 1u);
  EXPECT_NE(m.unchanged_by_construction[0].find("nothing removed"), std::string::npos);
  // The phantom's calibrated cam: the maximum is the requested 70° at the lesion's clock.
  EXPECT_NEAR(m.alpha_max_deg.before, cam.truth.alpha_max_deg, 1.0);
  // The neck scan sees the junction: it starts at half a radius and the junction lies between.
  EXPECT_GT(m.junction_mm, 0.5 * s.neck.head_radius_mm);
  EXPECT_LT(m.junction_mm, s.neck.head_radius_mm);
  EXPECT_NEAR(m.sections.front().distance_mm, 0.5 * s.neck.head_radius_mm, 1e-9);
  // The old scan's minimum (1.0–1.8 R) is a plane of this one.
  const NeckSection old = minimum_neck_section(cam.femur, s.neck, s.frames.femur_from_femoral_frame.linear().col(2));
  EXPECT_LE(m.min_before.area_mm2.before, old.min_area_mm2 + 1.0);
  const nlohmann::json j = metrics_to_json(m);
  EXPECT_EQ(j["clocks"].size(), 24u);
  EXPECT_EQ(j["clocks"][6]["clock"], "3:00");
  EXPECT_EQ(j["depth"]["max_mm"], 0.0);
}

TEST(ResectionMetrics, OffsetRatioOfTheHealthyPhantomExceedsTheCamsWhereTheCamIs) {
  const auto& cam = metrics_phantom(phantom::HipVariant::kCam);
  const auto& healthy = metrics_phantom(phantom::HipVariant::kHealthy);
  auto figures = [](const phantom::HipPhantom& ph) {
    const MetricsSetup s = metrics_setup(ph);
    return measure_resection({&ph.femur, &ph.femur, s.frames, {}, "phantom"});
  };
  const ResectionMetrics c = figures(cam), h = figures(healthy);
  std::cerr << "anterior offset ratio: healthy " << h.anterior.offset_ratio.before << " (" << h.anterior.offset_mm.before
            << " mm), cam " << c.anterior.offset_ratio.before << " (" << c.anterior.offset_mm.before << " mm)\n";
  EXPECT_EQ(h.anterior.clock_h, 3.0);
  EXPECT_GT(h.anterior.offset_ratio.before, c.anterior.offset_ratio.before + 0.03);
  // Over the lesion's clocks from its centre (2:30) to 3:30 the cam lowers the offset (towards
  // 12 o'clock its arc fades and the fitted neck axes of the two femurs differ by a little); on
  // the far side (8:30 ± 1 h) the two femurs are the same shape.
  for (const auto& hc : h.clocks) {
    const auto& cc = c.clocks[static_cast<std::size_t>(hc.clock_h * 2)];
    if (hc.clock_h >= cam.parameters.cam_clock_h && hc.clock_h <= cam.parameters.cam_clock_h + 1.0) {
      EXPECT_GT(hc.offset_ratio.before, cc.offset_ratio.before + 0.02) << hc.clock_h;
    }
    if (metrics_clock_gap_h(hc.clock_h, cam.parameters.cam_clock_h + 6.0) <= 1.0) {
      EXPECT_NEAR(hc.offset_ratio.before, cc.offset_ratio.before, 0.02) << hc.clock_h;
    }
  }
  // Eijer et al. 2001: normal hips about 0.21 (≥ 0.15), impinging ones 0.13.
  EXPECT_GT(h.anterior.offset_ratio.before, 0.15);
}

TEST(ResectionMetrics, ABallCarvedAtTheJunctionAt130ChangesWhatItCrossesByTheExpectedAmount) {
  const auto& cam = metrics_phantom(phantom::HipVariant::kCam);
  const MetricsSetup s = metrics_setup(cam);
  // Two balls (radius 8 mm) in the 1:30 clock plane, each 3 mm deep into the surface, their
  // centres outside the bone on the surface normal (carve moves the vertices inside the solid
  // to its nearest boundary): one at 2° towards the neck from where the contour leaves the head
  // (point A: it moves alpha), one at 45° from the neck axis (0.7 R along it: within the neck
  // scan, as the planner's cuts).
  const double clock_deg = 45.0;
  anatomy::AlphaAngleOptions ao;
  ao.frame = anatomy::AlphaAngleOptions::Frame{s.head_centre, s.head_radius, s.alpha_frame.axis};
  const auto a = anatomy::measure_alpha_angle(cam.femur, s.head_centre, s.alpha_frame.up, s.alpha_frame.front, ao, 1.5);
  const double rb = 8.0, penetration = 3.0;
  std::vector<Eigen::Vector3d> on_surface, balls;
  for (const double theta_deg : {a.clocks.at(0).alpha_deg - 2.0, 45.0}) {
    const double theta = theta_deg * M_PI / 180.0;
    const Eigen::Vector3d dir = std::cos(theta) * s.alpha_frame.axis + std::sin(theta) * s.alpha_frame.hand(clock_deg);
    on_surface.push_back(s.head_centre + first_root(cam.femur_field, s.head_centre, dir, 3 * s.head_radius) * dir);
    Eigen::Vector3d normal;
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d e = 1e-3 * Eigen::Vector3d::Unit(k);
      normal[k] = cam.femur_field(on_surface.back() + e) - cam.femur_field(on_surface.back() - e);
    }
    balls.push_back(on_surface.back() + (rb - penetration) * normal.normalized());
  }
  const mesh::TriangleMesh after = carve_ball(carve_ball(cam.femur, balls[0], rb), balls[1], rb);
  auto in_a_ball = [&](const Eigen::Vector3d& p, double margin) {
    return (p - balls[0]).norm() < rb + margin || (p - balls[1]).norm() < rb + margin;
  };

  const auto t0 = std::chrono::steady_clock::now();
  const ResectionMetrics m = measure_resection({&cam.femur, &after, s.frames, on_surface, "cam"});
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  std::cerr << "balls at " << balls[0].transpose() << " and " << balls[1].transpose() << ", measured in " << ms << " ms\n";
  for (const auto& c : m.clocks)
    std::cerr << "  " << c.clock_h << " h: alpha " << c.alpha_deg.before << " -> " << c.alpha_deg.after << ", offset ratio "
              << c.offset_ratio.before << " -> " << c.offset_ratio.after << (c.alpha_unchanged ? " (alpha unchanged)" : "")
              << "\n";
  for (const auto& u : m.unchanged_by_construction) std::cerr << "  unchanged: " << u << "\n";

  // Alpha: lower at 1:30 (the ball takes the lesion's start away), exactly the same a clock
  // hour or more away, and wherever it is said unchanged.
  const ClockMetrics& at = m.clocks[3];
  ASSERT_EQ(at.clock_h, 1.5);
  EXPECT_LT(at.alpha_deg.after, at.alpha_deg.before - 3.0);
  EXPECT_FALSE(at.alpha_unchanged);
  for (const auto& c : m.clocks) {
    if (metrics_clock_gap_h(c.clock_h, 1.5) >= 1.0) {
      EXPECT_TRUE(c.alpha_unchanged) << c.clock_h;
      EXPECT_EQ(c.alpha_deg.before, c.alpha_deg.after) << c.clock_h;
    }
    if (c.alpha_unchanged) { EXPECT_NEAR(c.alpha_deg.before, c.alpha_deg.after, 1e-9) << c.clock_h; }
    if (c.offset_unchanged) { EXPECT_NEAR(c.offset_mm.before, c.offset_mm.after, 1e-4) << c.clock_h; }
    EXPECT_LE(c.alpha_deg.after, c.alpha_deg.before + 1e-9) << c.clock_h;  // removing bone cannot raise alpha
  }

  // The depth map: its maximum is the deepest the ball reaches below the original surface
  // (sampled on the ball's own surface inside the bone, against the phantom's implicit femur).
  const double depth_truth = [&] {
    double best = 0;
    for (const auto& ball : balls)
      for (int i = 0; i <= 60; ++i)
        for (int k = 0; k < 120; ++k) {
          const double th = M_PI * i / 60, ph = 2 * M_PI * k / 120;
          const Eigen::Vector3d p = ball + rb * Eigen::Vector3d(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th));
          if (cam.femur_field(p) >= 0 || in_a_ball(p, -1e-9)) continue;  // in air, or removed by the other ball
          // Distance to the implicit surface: the smallest first root over directions about p.
          double d = 1e9;
          for (int u = 0; u <= 10; ++u)
            for (int w = 0; w < 20; ++w) {
              const double a1 = M_PI * u / 10, a2 = 2 * M_PI * w / 20;
              const Eigen::Vector3d e(std::sin(a1) * std::cos(a2), std::sin(a1) * std::sin(a2), std::cos(a1));
              const double r = first_root(cam.femur_field, p, e, penetration + 2.0, 0.1);
              if (std::isfinite(r)) d = std::min(d, r);
            }
          best = std::max(best, d);
        }
    return best;
  }();
  std::cerr << "depth: map max " << m.max_depth_mm << " mm, implicit truth " << depth_truth << " mm; "
            << m.changed_vertices_after << " vertices changed\n";
  EXPECT_NEAR(m.max_depth_mm, depth_truth, 0.25);  // 0.25: the mesh's faceting (voxel ≈ 0.9 mm) against the implicit
  EXPECT_TRUE(in_a_ball(m.max_depth_at_mm, 0.05));
  EXPECT_NEAR(depth_truth, penetration, 0.5);  // a nearly flat surface under the ball
  for (std::size_t v = 0; v < after.vertices.size(); ++v)
    if (!in_a_ball(after.vertices[v], 0.01)) { ASSERT_EQ(m.depth_mm[v], 0.0f) << v; }

  // Sections through the ball: before and after as on the implicit solids, so the loss is the
  // ball's share of each plane.
  const anatomy::ClockFrame sec = anatomy::ClockFrame::make(s.neck.axis, s.alpha_frame.up, s.alpha_frame.front);
  auto f_after = [&](const Eigen::Vector3d& p) {
    return std::max({cam.femur_field(p), rb - (p - balls[0]).norm(), rb - (p - balls[1]).norm()});
  };
  auto axial = [&](const Eigen::Vector3d& p) { return (p - s.neck.head_centre).dot(s.neck.axis); };
  ASSERT_EQ(m.at_regions.size(), 2u);
  EXPECT_NEAR(m.at_regions[0].distance_mm, axial(on_surface[0]), 1e-9);
  EXPECT_NEAR(m.at_regions[1].distance_mm, axial(on_surface[1]), 1e-9);
  EXPECT_LT(axial(on_surface[0]), 0.5 * s.head_radius);   // point A lies before the scan…
  EXPECT_GT(axial(on_surface[1]), 0.55 * s.head_radius);  // …the second ball within it
  std::vector<SectionPlane> checked = m.at_regions;
  for (const auto& p : m.sections)
    if (std::abs(p.distance_mm - axial(on_surface[1])) < 2.5) checked.push_back(p);
  ASSERT_GE(checked.size(), 5u);
  for (const auto& p : checked) {
    const Eigen::Vector3d o = s.neck.head_centre + p.distance_mm * s.neck.axis;
    const double before_truth = implicit_section_area(cam.femur_field, o, sec.up, sec.front, 3 * s.head_radius);
    const double after_truth = implicit_section_area(f_after, o, sec.up, sec.front, 3 * s.head_radius);
    const double loss = p.area_mm2.before - p.area_mm2.after, loss_truth = before_truth - after_truth;
    std::cerr << "section at " << p.distance_mm << " mm: " << p.area_mm2.before << " -> " << p.area_mm2.after << " mm2 (truth "
              << before_truth << " -> " << after_truth << ")\n";
    EXPECT_NEAR(p.area_mm2.before, before_truth, 0.01 * before_truth);
    EXPECT_GT(loss_truth, 5.0);
    EXPECT_NEAR(loss, loss_truth, 0.1 * loss_truth + 2.0);
    EXPECT_FALSE(p.unchanged);
  }
  // Planes the ball does not reach are said unchanged, and are.
  for (const auto& p : m.sections) {
    if (std::abs(axial(balls[0]) - p.distance_mm) > rb + 1.0 && std::abs(axial(balls[1]) - p.distance_mm) > rb + 1.0) { EXPECT_TRUE(p.unchanged) << p.distance_mm; }
    if (p.unchanged) { EXPECT_NEAR(p.area_mm2.before, p.area_mm2.after, 1e-6) << p.distance_mm; }
  }
}

TEST(ResectionMetrics, DepthPlyRoundTripsAndRejectsOtherFiles) {
  const mesh::TriangleMesh sphere = mesh::make_icosphere(Eigen::Vector3d(1, 2, 3), 10.0, 2);
  std::vector<float> depth(sphere.vertices.size());
  for (std::size_t v = 0; v < depth.size(); ++v) depth[v] = static_cast<float>(v % 7) * 0.25f;
  const auto dir = std::filesystem::temp_directory_path() / ("orthosim-depth-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  write_depth_ply(dir / "d.ply", sphere, depth);
  const DepthMesh back = read_depth_ply(dir / "d.ply");
  ASSERT_EQ(back.mesh.vertices.size(), sphere.vertices.size());
  EXPECT_EQ(back.mesh.triangles, sphere.triangles);
  EXPECT_EQ(back.depth_mm, depth);
  for (std::size_t v = 0; v < depth.size(); ++v) EXPECT_LT((back.mesh.vertices[v] - sphere.vertices[v]).norm(), 1e-5);
  // The general mesh reader opens it too (viewers see a plain PLY with extra properties).
  EXPECT_EQ(mesh::read_mesh(dir / "d.ply").triangles.size(), sphere.triangles.size());
  mesh::write_mesh(dir / "plain.ply", sphere);
  EXPECT_THROW(read_depth_ply(dir / "plain.ply"), InputError);
  EXPECT_THROW(write_depth_ply(dir / "bad.ply", sphere, {1.0f}), InputError);
  std::filesystem::remove_all(dir);
}

// ---- a real femur against itself (../shared/data/real; skipped when absent) -----------------
TEST(ResectionMetricsReal, ARealFemurAgainstItselfChangesNothing) {
  const auto dir = std::filesystem::path(ORTHOSIM_SOURCE_DIR) / ".." / "shared" / "data" / "real" / "libhip_m1_l";
  if (!std::filesystem::exists(dir)) GTEST_SKIP() << "no " << dir;
  const mesh::TriangleMesh femur = mesh::read_mesh(dir / "femur.stl");
  const mesh::TriangleMesh pelvis = mesh::read_mesh(dir / "pelvis.stl");
  anatomy::HipFrameOptions fo;
  fo.pelvic.left_axis = Eigen::Vector3d::UnitX();  // LibHip: LPS (case.json)
  const anatomy::HipFrames frames = anatomy::build_hip_frames(anatomy::read_landmarks(dir / "landmarks.csv"), fo, &pelvis, &femur);
  const auto t0 = std::chrono::steady_clock::now();
  const ResectionMetrics m = measure_resection({&femur, &femur, frames, {}, "libhip_m1_l"});
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  std::cerr << "libhip_m1_l (" << femur.triangle_count() << " facets): " << ms << " ms; alpha max " << m.alpha_max_deg.before
            << " at " << m.alpha_max_clock_h.before << " h; anterior offset " << m.anterior.offset_mm.before << " mm, ratio "
            << m.anterior.offset_ratio.before << "; junction " << m.junction_mm << " mm, section there "
            << m.at_junction.area_mm2.before << " mm2, minimum beyond " << m.min_before.area_mm2.before << " mm2 at "
            << m.min_before.distance_mm << " mm\n";
  EXPECT_EQ(m.max_depth_mm, 0.0);
  for (const auto& c : m.clocks) EXPECT_EQ(c.alpha_deg.before, c.alpha_deg.after);
  EXPECT_GT(m.anterior.offset_ratio.before, 0.0);
  EXPECT_LT(m.anterior.offset_ratio.before, 0.4);
  ASSERT_EQ(m.unchanged_by_construction.size(), 1u);
}

}  // namespace
}  // namespace orthosim::resection
