#include "orthosim/anatomy/acetabulum.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <random>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>
#include <tbb/global_control.h>

#include "orthosim/anatomy/landmarks.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/mesh/checks.hpp"
#include "orthosim/mesh/io.hpp"
#include "orthosim/mesh/primitives.hpp"
#include "orthosim/phantom/hip_phantom.hpp"

namespace orthosim::anatomy {
// A named namespace: the module's tests are compiled as one unity file.
namespace acetabulum_test {

using Eigen::Vector3d;
constexpr double kCupDeg = std::numbers::pi / 180.0;

double cup_smoothstep(double x) {
  x = std::clamp(x, 0.0, 1.0);
  return x * x * (3 - 2 * x);
}
/// 1 within `half` degrees, falling smoothly to 0 over `fall` more.
double cup_window(double x_deg, double half, double fall) {
  return 1.0 - cup_smoothstep((std::abs(x_deg) - half) / fall);
}
double cup_wrap(double deg) {
  double x = std::fmod(deg + 180.0, 360.0);
  if (x < 0) x += 360.0;
  return x - 180.0;
}

/// A thick-walled spherical cup in its own frame: centre at the origin, the deep pole along +z,
/// the opening towards −z. The inner (articular) surface lies on the sphere of radius `radius`
/// except for a fossa pit and an osteophyte bump; the outer surface is the sphere of radius
/// radius + wall; a radial strip closes the two at the rim, at polar angle coverage(φ) from +z.
struct CupSpec {
  double radius = 25.0;
  double wall = 6.0;
  double coverage_deg = 85.0;
  double notch_depth_deg = 0.0;  ///< coverage removed at the notch
  double notch_half_deg = 14.0;
  double notch_azimuth_deg = 180.0;
  double fossa_depth_mm = 0.0;   ///< the inner surface lies this much deeper in the fossa
  double fossa_polar_deg = 15.0; ///< fossa centre: this far from the pole towards the notch
  double fossa_half_deg = 25.0;
  double bump_mm = 0.0;          ///< osteophyte: the inner surface reaches this far into the sphere
  double bump_polar_deg = 50.0, bump_azimuth_deg = 60.0, bump_sigma_deg = 4.0;
  int rings = 90;
  int segments = 360;
  int strip = 8;  ///< subdivisions of the rim strip

  double coverage(double phi_deg) const {
    return coverage_deg - notch_depth_deg * cup_window(cup_wrap(phi_deg - notch_azimuth_deg), notch_half_deg, 4.0);
  }
  static Vector3d dir(double theta_deg, double phi_deg) {
    const double t = theta_deg * kCupDeg, p = phi_deg * kCupDeg;
    return {std::sin(t) * std::cos(p), std::sin(t) * std::sin(p), std::cos(t)};
  }
  double angle_to(const Vector3d& u, double theta_deg, double phi_deg) const {
    return std::acos(std::clamp(u.dot(dir(theta_deg, phi_deg)), -1.0, 1.0)) / kCupDeg;
  }
  double fossa(const Vector3d& u) const {
    return fossa_depth_mm * cup_window(angle_to(u, fossa_polar_deg, notch_azimuth_deg), fossa_half_deg, 4.0);
  }
  double bump(const Vector3d& u) const {
    const double a = angle_to(u, bump_polar_deg, bump_azimuth_deg) / bump_sigma_deg;
    return bump_mm * std::exp(-0.5 * a * a);
  }
  double inner_radius(const Vector3d& u) const { return radius + fossa(u) - bump(u); }
};

struct Cup {
  mesh::TriangleMesh mesh;
  std::vector<int> kind;  ///< per triangle: 0 inner surface, 1 outer surface, 2 rim strip
};

Cup make_cup(const CupSpec& c) {
  Cup cup;
  auto& v = cup.mesh.vertices;
  auto& f = cup.mesh.triangles;
  const int n = c.segments, rings = c.rings;
  auto phi = [&](int j) { return 360.0 * j / n; };
  auto ring_vertex = [&](double theta, double ph, bool inner) {
    const Vector3d u = CupSpec::dir(theta, ph);
    v.push_back((inner ? c.inner_radius(u) : c.radius + c.wall) * u);
    return static_cast<std::int32_t>(v.size() - 1);
  };
  // Vertex ids: [surface][ring][segment], ring 0 the pole.
  std::vector<std::vector<std::vector<std::int32_t>>> id(2, std::vector<std::vector<std::int32_t>>(rings + 1));
  for (int s = 0; s < 2; ++s) {
    const std::int32_t pole = ring_vertex(0.0, 0.0, s == 0);
    id[s][0].assign(n, pole);
    for (int i = 1; i <= rings; ++i) {
      for (int j = 0; j < n; ++j) id[s][i].push_back(ring_vertex(c.coverage(phi(j)) * i / rings, phi(j), s == 0));
    }
  }
  auto tri = [&](std::int32_t a, std::int32_t b, std::int32_t d, int k) {
    f.push_back({a, b, d});
    cup.kind.push_back(k);
  };
  for (int s = 0; s < 2; ++s) {
    for (int i = 0; i < rings; ++i) {
      for (int j = 0; j < n; ++j) {
        const int jn = (j + 1) % n;
        const std::int32_t a = id[s][i][j], b = id[s][i + 1][j], cc = id[s][i + 1][jn], d = id[s][i][jn];
        // Outer: (θ, φ) order is outward; the inner surface faces the centre (reversed).
        if (i == 0) {
          if (s == 1) tri(a, b, cc, 1);
          else tri(a, cc, b, 0);
          continue;
        }
        if (s == 1) {
          tri(a, b, cc, 1);
          tri(a, cc, d, 1);
        } else {
          tri(a, cc, b, 0);
          tri(a, d, cc, 0);
        }
      }
    }
  }
  // Rim strip from the inner edge to the outer edge, facing the opening (+e_θ).
  std::vector<std::vector<std::int32_t>> strip(c.strip + 1);
  strip[0] = id[0][rings];
  strip[c.strip] = id[1][rings];
  for (int s = 1; s < c.strip; ++s) {
    for (int j = 0; j < n; ++j) {
      const Vector3d u = CupSpec::dir(c.coverage(phi(j)), phi(j));
      v.push_back((c.inner_radius(u) + (c.radius + c.wall - c.inner_radius(u)) * s / c.strip) * u);
      strip[s].push_back(static_cast<std::int32_t>(v.size() - 1));
    }
  }
  for (int s = 0; s < c.strip; ++s) {
    for (int j = 0; j < n; ++j) {
      const int jn = (j + 1) % n;
      tri(strip[s][j], strip[s][jn], strip[s + 1][jn], 2);
      tri(strip[s][j], strip[s + 1][jn], strip[s + 1][j], 2);
    }
  }
  return cup;
}

CupSpec featured_cup() {
  CupSpec c;
  c.notch_depth_deg = 20.0;
  c.fossa_depth_mm = 3.0;
  c.bump_mm = 2.0;
  return c;
}

/// The true rim line (the inner edge at coverage(φ)) sampled every 0.01°.
std::vector<Vector3d> true_rim_line(const CupSpec& c) {
  std::vector<Vector3d> line;
  for (int j = 0; j < 36000; ++j) {
    const double ph = 0.01 * j;
    const Vector3d u = CupSpec::dir(c.coverage(ph), ph);
    line.push_back(c.inner_radius(u) * u);
  }
  return line;
}

/// Distance from p (cup frame) to the true rim line: the nearest of every 100th sample, then
/// the samples within 1.5° of it (chord error < 0.001 mm).
double true_rim_distance(const std::vector<Vector3d>& line, const Vector3d& p) {
  const int n = static_cast<int>(line.size());
  double best = 1e300;
  int at = 0;
  for (int j = 0; j < n; j += 100) {
    const double d = (p - line[static_cast<std::size_t>(j)]).norm();
    if (d < best) {
      best = d;
      at = j;
    }
  }
  for (int j = at - 150; j <= at + 150; ++j) best = std::min(best, (p - line[static_cast<std::size_t>((j + n) % n)]).norm());
  return best;
}

Vector3d centroid(const mesh::TriangleMesh& m, std::size_t t) {
  return (m.corner(t, 0) + m.corner(t, 1) + m.corner(t, 2)) / 3.0;
}

mesh::TriangleMesh moved(const mesh::TriangleMesh& m, const Eigen::Isometry3d& x) {
  mesh::TriangleMesh out = m;
  for (auto& p : out.vertices) p = x * p;
  return out;
}

Eigen::Isometry3d random_motion(std::mt19937_64& rng, double max_shift) {
  std::normal_distribution<double> n(0, 1);
  std::uniform_real_distribution<double> u(-1, 1);
  Eigen::Isometry3d x = Eigen::Isometry3d::Identity();
  x.linear() = Eigen::AngleAxisd(std::numbers::pi * u(rng), Vector3d(n(rng), n(rng), n(rng)).normalized()).toRotationMatrix();
  x.translation() = max_shift * Vector3d(u(rng), u(rng), u(rng));
  return x;
}

double angle_deg(const Vector3d& a, const Vector3d& b) {
  return std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0)) / kCupDeg;
}

/// A head of the socket's size, its centre displaced by `offset` mm towards each of ~40 covered
/// directions: the triangles it reaches into (a corner inside the ball). Every one must be
/// articular, or a rim-band triangle beyond the rim (the lip the head rolls onto when it moves
/// out of the socket). Returns the share that is articular.
double displaced_head_articular_share(const mesh::TriangleMesh& pelvis, const Acetabulum& a, double offset) {
  std::size_t touched = 0, articular = 0;
  for (int i = 0; i < a.grid.polar_cells; i += 9) {
    for (int k = 0; k < a.grid.azimuth_cells; k += 36) {
      const Vector3d u = a.grid.direction(i, k);
      if (!a.covers(u)) continue;
      const Vector3d c = a.centre + offset * u;
      for (std::size_t t = 0; t < pelvis.triangle_count(); ++t) {
        bool inside = false;
        for (int q = 0; q < 3; ++q) inside = inside || (pelvis.corner(t, q) - c).norm() < a.radius_mm;
        if (!inside) continue;
        ++touched;
        if (a.articular_triangles[t]) {
          ++articular;
          continue;
        }
        const Vector3d cen = (pelvis.corner(t, 0) + pelvis.corner(t, 1) + pelvis.corner(t, 2)) / 3.0;
        EXPECT_TRUE(a.triangle_parts[t] == PelvisPart::rim && !a.covers(cen - a.centre))
            << "triangle " << t << " offset " << offset << " part " << to_string(a.triangle_parts[t]);
      }
    }
  }
  EXPECT_GT(touched, 1000u);
  return touched ? static_cast<double>(articular) / static_cast<double>(touched) : 0.0;
}

std::size_t count_part(const Acetabulum& a, PelvisPart p) {
  return static_cast<std::size_t>(std::count(a.triangle_parts.begin(), a.triangle_parts.end(), p));
}

TEST(Acetabulum, SyntheticCupIsAClosedOutwardSolid) {
  const Cup cup = make_cup(featured_cup());
  const mesh::MeshCheck check = mesh::check_mesh(cup.mesh);
  EXPECT_TRUE(check.valid_solid());
  EXPECT_EQ(cup.kind.size(), cup.mesh.triangle_count());
}

TEST(Acetabulum, PlainCupSphereRimAndCoverageAreExact) {
  CupSpec spec;
  const Cup cup = make_cup(spec);
  const Acetabulum a = analyse_acetabulum(cup.mesh, Vector3d(1.5, -1.0, 0.8));
  EXPECT_LT(a.centre.norm(), 1e-6);
  EXPECT_NEAR(a.radius_mm, spec.radius, 1e-6);
  EXPECT_LT(a.rms_mm, 1e-6);
  EXPECT_NEAR(a.surface_tolerance_mm, 0.1, 1e-12);  // the floor: an exact sphere
  EXPECT_NEAR(a.rejected_fraction, 0.0, 1e-9);
  EXPECT_LT(a.fossa_fraction, 1e-9);
  // The rim at the coverage angle (to one grid cell), the opening axis out of the cup.
  ASSERT_EQ(a.rim_polylines.size(), 1u);
  for (const auto& p : a.rim_polylines[0]) {
    EXPECT_NEAR(angle_deg(p, Vector3d::UnitZ()), spec.coverage_deg, a.grid.cell_deg);
    EXPECT_NEAR(p.norm(), spec.radius, 0.5);
  }
  EXPECT_LT(angle_deg(a.opening_axis, -Vector3d::UnitZ()), 0.1);
  const double covered = 1.0 - std::cos(spec.coverage_deg * kCupDeg);  // of a hemisphere
  EXPECT_NEAR(a.covered_fraction, covered, std::sin(spec.coverage_deg * kCupDeg) * a.grid.cell_deg * kCupDeg);
  EXPECT_NEAR(a.hemisphere_coverage(Vector3d::UnitZ()), a.covered_fraction, 1e-12);  // all of it above 90°
  EXPECT_NEAR(a.hemisphere_coverage(Vector3d::UnitX()), 0.5 * a.covered_fraction, 0.01);
  EXPECT_NEAR(a.centre_edge_angle_deg(Vector3d::UnitZ(), Vector3d::UnitX()), spec.coverage_deg, 0.5 * a.grid.cell_deg);
  EXPECT_NEAR(a.centre_edge_angle_deg(Vector3d::UnitZ(), -Vector3d::UnitY()), spec.coverage_deg, 0.5 * a.grid.cell_deg);
  // Opening angles for a frame in which the axis is known: inclination 40°, anteversion 15°.
  const Vector3d axis = a.opening_axis;
  const Eigen::Matrix3d r = (Eigen::AngleAxisd(-15 * kCupDeg, Vector3d::UnitX()) *
                             Eigen::AngleAxisd(40 * kCupDeg, Vector3d::UnitY())).toRotationMatrix();
  // Axes lateral, anterior, superior; `want` has inclination 40° and anteversion 15° in them
  // (Murray 1993), and `align` turns it onto the measured axis.
  const Vector3d lat = r * Vector3d::UnitX(), ant = r * Vector3d::UnitY(), sup = r * Vector3d::UnitZ();
  const Vector3d want = std::sin(40 * kCupDeg) * std::cos(15 * kCupDeg) * lat + std::sin(15 * kCupDeg) * ant -
                        std::cos(40 * kCupDeg) * std::cos(15 * kCupDeg) * sup;
  const Eigen::Matrix3d align = Eigen::Quaterniond::FromTwoVectors(want, axis).toRotationMatrix();
  const OpeningAngles o = a.opening_angles(align * sup, align * ant, align * lat);
  EXPECT_NEAR(o.inclination_deg, 40.0, 1e-6);
  EXPECT_NEAR(o.anteversion_deg, 15.0, 1e-6);
}

TEST(Acetabulum, AFinerGridFindsTheRimMoreClosely) {
  CupSpec spec;
  spec.coverage_deg = 97.0;  // deeper than a hemisphere
  const Cup cup = make_cup(spec);
  AcetabulumOptions o;
  o.direction_grid_deg = 0.5;
  const Acetabulum a = analyse_acetabulum(cup.mesh, Vector3d(0.5, 0.5, -0.5), o);
  EXPECT_EQ(a.grid.polar_cells, 360);
  for (const auto& line : a.rim_polylines) {
    for (const auto& p : line) EXPECT_NEAR(angle_deg(p, Vector3d::UnitZ()), spec.coverage_deg, a.grid.cell_deg);
  }
  EXPECT_NEAR(a.covered_fraction, 1.0 - std::cos(spec.coverage_deg * kCupDeg), 0.01);
  EXPECT_NEAR(a.centre_edge_angle_deg(Vector3d::UnitZ(), Vector3d::UnitY()), spec.coverage_deg, 0.5 * a.grid.cell_deg);
}

TEST(Acetabulum, ResultsDoNotDependOnTheThreadCountOrTheGuess) {
  const Cup cup = make_cup(featured_cup());
  const Acetabulum ref = analyse_acetabulum(cup.mesh, Vector3d(-2.0, 1.0, 1.5));
  {
    tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
    const Acetabulum a = analyse_acetabulum(cup.mesh, Vector3d(-2.0, 1.0, 1.5));
    EXPECT_EQ(a.centre, ref.centre);
    EXPECT_EQ(a.radius_mm, ref.radius_mm);
    EXPECT_EQ(a.opening_axis, ref.opening_axis);
    EXPECT_TRUE(a.triangle_parts == ref.triangle_parts);
    EXPECT_TRUE(a.articular_triangles == ref.articular_triangles);
  }
  // Guesses up to 5 mm off the centre find the same socket.
  for (const Vector3d& guess : {Vector3d(5, 0, 0), Vector3d(0, -3, 4), Vector3d(-2, -2, -2)}) {
    const Acetabulum a = analyse_acetabulum(cup.mesh, guess);
    EXPECT_LT((a.centre - ref.centre).norm(), 1e-5);
    EXPECT_NEAR(a.radius_mm, ref.radius_mm, 1e-5);
    EXPECT_TRUE(a.triangle_parts == ref.triangle_parts);
    EXPECT_TRUE(a.articular_triangles == ref.articular_triangles);
  }
}

TEST(Acetabulum, FossaNotchAndOsteophyteAreFoundWhereTheyAre) {
  const CupSpec spec = featured_cup();
  const Cup cup = make_cup(spec);
  const Acetabulum a = analyse_acetabulum(cup.mesh, Vector3d(-2.0, 1.0, 1.5));
  // The fossa (deeper) and the bump (inside) are rejected: the sphere is the lunate surface's
  // (to 1 µm: the smooth edges of pit and bump leave a few residuals inside the cut).
  EXPECT_LT(a.centre.norm(), 1e-3);
  EXPECT_NEAR(a.radius_mm, spec.radius, 1e-3);
  EXPECT_GT(a.rejected_fraction, 0.1);
  EXPECT_GT(a.fossa_fraction, 0.1);
  // Opening axis: the notch leaves the rim plane, and does not tilt it.
  EXPECT_LT(angle_deg(a.opening_axis, -Vector3d::UnitZ()), 0.2);
  // Rim points at the true coverage: along the rim within a grid cell; in the notch at its floor.
  ASSERT_EQ(a.rim_polylines.size(), 1u);
  std::size_t notch_points = 0;
  for (const auto& p : a.rim_polylines[0]) {
    const double phi = std::atan2(p.y(), p.x()) / kCupDeg;
    const double from_notch = std::abs(cup_wrap(phi - spec.notch_azimuth_deg));
    const double theta = angle_deg(p, Vector3d::UnitZ());
    if (from_notch > spec.notch_half_deg + 4.0 + 3.0) {
      EXPECT_NEAR(theta, spec.coverage_deg, a.grid.cell_deg) << "phi " << phi;
    } else if (from_notch < spec.notch_half_deg - 3.0 && theta < spec.coverage_deg - 5.0) {
      EXPECT_NEAR(theta, spec.coverage_deg - spec.notch_depth_deg, a.grid.cell_deg) << "phi " << phi;
      ++notch_points;
    }
  }
  EXPECT_GT(notch_points, 10u);
  double covered = 0.0;  // ∫ (1 − cos coverage(φ)) dφ / 2π
  for (int j = 0; j < 36000; ++j) covered += (1.0 - std::cos(spec.coverage(0.01 * j) * kCupDeg)) / 36000.0;
  EXPECT_NEAR(a.covered_fraction, covered, 0.01);

  // Parts and the articular flag per triangle, where the truth is clear of the thresholds.
  const double margin = 1.0;  // grid cell (0.44 mm at 25 mm) plus the rim line's smoothing
  std::size_t checked_socket = 0, checked_bump = 0, checked_fossa = 0, checked_rim = 0;
  const std::vector<Vector3d> rim_line = true_rim_line(spec);
  for (std::size_t t = 0; t < cup.mesh.triangle_count(); ++t) {
    const Vector3d c = centroid(cup.mesh, t);
    const double to_rim = true_rim_distance(rim_line, c);
    const PelvisPart part = a.triangle_parts[t];
    // part_of(point) is the triangle's part, except that a point has no normal: an outside
    // triangle facing away from the centre may lie where a point counts as socket.
    if (part != PelvisPart::outside) EXPECT_EQ(a.part_of(c), part) << t;
    else EXPECT_NE(a.part_of(c), PelvisPart::rim) << t;
    if (to_rim < a.rim_band_mm - margin) {
      EXPECT_EQ(part, PelvisPart::rim) << t;
      ++checked_rim;
      continue;
    }
    if (to_rim < a.rim_band_mm + margin) continue;
    if (cup.kind[t] != 0) {
      EXPECT_EQ(part, PelvisPart::outside) << t;  // the back of the wall, the far rim strip
      EXPECT_EQ(a.articular_triangles[t], 0) << t;
      continue;
    }
    EXPECT_EQ(part, PelvisPart::socket) << t;
    const Vector3d u = c.normalized();
    const double inside = spec.bump(u);  // how far the inner surface reaches into the sphere here
    if (inside > a.surface_tolerance_mm + 0.2) {
      EXPECT_EQ(a.articular_triangles[t], 0) << t;
      ++checked_bump;
    } else if (inside < a.surface_tolerance_mm - 0.05) {
      EXPECT_EQ(a.articular_triangles[t], 1) << t;
      ++checked_socket;
      if (spec.fossa(u) > 1.0) ++checked_fossa;
    }
  }
  EXPECT_GT(checked_socket, 10000u);
  EXPECT_GT(checked_bump, 20u);
  EXPECT_GT(checked_fossa, 1000u);
  EXPECT_GT(checked_rim, 1000u);
  // A head of the socket's size rests on the lunate surface and in the fossa's directions, not
  // beyond the rim; the back of the wall is not articular.
  EXPECT_TRUE(a.is_articular(spec.radius * CupSpec::dir(30, 0)));
  EXPECT_TRUE(a.is_articular(spec.radius * CupSpec::dir(15, 180)));
  EXPECT_FALSE(a.is_articular(spec.radius * CupSpec::dir(95, 0)));
  EXPECT_FALSE(a.is_articular((spec.radius + spec.wall) * CupSpec::dir(30, 0)));
  EXPECT_EQ(a.part_of(spec.radius * CupSpec::dir(30, 0)), PelvisPart::socket);
  EXPECT_EQ(a.part_of(spec.radius * CupSpec::dir(spec.coverage_deg, 0)), PelvisPart::rim);
  EXPECT_EQ(a.part_of((spec.radius + spec.wall) * CupSpec::dir(30, 0)), PelvisPart::outside);
  EXPECT_EQ(a.part_of(40.0 * CupSpec::dir(150, 0)), PelvisPart::outside);
  EXPECT_TRUE(a.covers(CupSpec::dir(10, 180)));  // the fossa
  EXPECT_FALSE(a.covers(CupSpec::dir(spec.coverage_deg - 10, 180)));  // the notch
}

TEST(Acetabulum, AHoleInTheFossaFloorIsCoveredAndSaidSo) {
  const CupSpec spec = featured_cup();
  Cup cup = make_cup(spec);
  // Punch through the floor: drop the inner and outer triangles within 8° of the fossa centre.
  const Vector3d hole = CupSpec::dir(spec.fossa_polar_deg, spec.notch_azimuth_deg);
  mesh::TriangleMesh holed;
  holed.vertices = cup.mesh.vertices;
  for (std::size_t t = 0; t < cup.mesh.triangle_count(); ++t) {
    if (cup.kind[t] != 2 && angle_deg(centroid(cup.mesh, t), hole) < 8.0) continue;
    holed.triangles.push_back(cup.mesh.triangles[t]);
  }
  const Acetabulum a = analyse_acetabulum(holed, Vector3d::Zero());
  EXPECT_TRUE(a.covers(hole));
  ASSERT_EQ(a.rim_polylines.size(), 1u);  // the hole has no rim
  ASSERT_FALSE(a.warnings.empty());
  EXPECT_NE(a.warnings[0].find("a hole in the acetabular floor?"), std::string::npos) << a.warnings[0];
  EXPECT_NEAR(a.radius_mm, spec.radius, 1e-3);
}

TEST(Acetabulum, AHeadDisplacedInItsSocketTouchesArticularSurface) {
  CupSpec spec = featured_cup();
  spec.bump_mm = 0.0;  // the osteophyte is not articular by design
  const Cup cup = make_cup(spec);
  const Acetabulum a = analyse_acetabulum(cup.mesh, Vector3d(-2.0, 1.0, 1.5));
  EXPECT_GT(displaced_head_articular_share(cup.mesh, a, 0.5), 0.99);
}

TEST(Acetabulum, RigidMotionsMoveTheResultsAndChangeNoPart) {
  const Cup cup = make_cup(featured_cup());
  const Vector3d guess(-2.0, 1.0, 1.5);
  const Acetabulum ref = analyse_acetabulum(cup.mesh, guess);
  std::mt19937_64 rng(21);
  for (int trial = 0; trial < 3; ++trial) {
    const Eigen::Isometry3d x = random_motion(rng, 1000.0);
    const Acetabulum a = analyse_acetabulum(moved(cup.mesh, x), x * guess);
    EXPECT_LT((a.centre - x * ref.centre).norm(), 1e-6);
    EXPECT_NEAR(a.radius_mm, ref.radius_mm, 1e-9);
    EXPECT_LT(angle_deg(a.opening_axis, x.linear() * ref.opening_axis), 1e-6);
    EXPECT_NEAR(a.covered_fraction, ref.covered_fraction, 1e-12);
    EXPECT_TRUE(a.triangle_parts == ref.triangle_parts);
    EXPECT_TRUE(a.articular_triangles == ref.articular_triangles);
    ASSERT_EQ(a.rim_polylines.size(), ref.rim_polylines.size());
    ASSERT_EQ(a.rim_polylines[0].size(), ref.rim_polylines[0].size());
    for (std::size_t j = 0; j < a.rim_polylines[0].size(); ++j) {
      EXPECT_LT((a.rim_polylines[0][j] - x * ref.rim_polylines[0][j]).norm(), 1e-6);
    }
  }
}

TEST(Acetabulum, AMirroredMeshGivesTheMirroredResults) {
  const Cup cup = make_cup(featured_cup());
  std::mt19937_64 rng(7);
  const Eigen::Isometry3d x = random_motion(rng, 300.0);
  const mesh::TriangleMesh left = moved(cup.mesh, x);
  const Vector3d guess = x * Vector3d(-2.0, 1.0, 1.5);
  const Acetabulum a = analyse_acetabulum(left, guess);
  const Acetabulum b = analyse_acetabulum(phantom::mirror_x(left), Vector3d(-guess.x(), guess.y(), guess.z()));
  const Eigen::Vector3d flip(-1, 1, 1);
  EXPECT_LT((b.centre - a.centre.cwiseProduct(flip)).norm(), 1e-6);
  EXPECT_NEAR(b.radius_mm, a.radius_mm, 1e-9);
  EXPECT_LT(angle_deg(b.opening_axis, a.opening_axis.cwiseProduct(flip)), 1e-6);
  EXPECT_NEAR(b.covered_fraction, a.covered_fraction, 1e-12);
  EXPECT_TRUE(b.triangle_parts == a.triangle_parts);
  EXPECT_TRUE(b.articular_triangles == a.articular_triangles);
  // The rim line is the same set of points, mirrored (traced from another start).
  ASSERT_EQ(b.rim_polylines.size(), 1u);
  for (const auto& p : b.rim_polylines[0]) {
    double best = 1e300;
    for (const auto& q : a.rim_polylines[0]) best = std::min(best, (p - q.cwiseProduct(flip)).norm());
    EXPECT_LT(best, 1e-6);
  }
}

TEST(Acetabulum, RefusesWhereThereIsNoSocket) {
  const Cup cup = make_cup(featured_cup());
  auto message = [](const mesh::TriangleMesh& m, const Vector3d& guess) {
    try {
      analyse_acetabulum(m, guess, {"cup.stl"});
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  // Far from the cup, and outside its back: nothing faces the guess as a socket does.
  EXPECT_NE(message(cup.mesh, Vector3d(200, 0, 0)).find("cup.stl: no acetabulum near"), std::string::npos);
  EXPECT_NE(message(cup.mesh, Vector3d(0, 0, 60)).find("no acetabulum"), std::string::npos);
  // A ball: its surface faces away from its own centre.
  EXPECT_NE(message(mesh::make_icosphere(Vector3d::Zero(), 25.0, 5), Vector3d::Zero()).find("no acetabulum"),
            std::string::npos);
  // The same cup in metres.
  mesh::TriangleMesh metres = cup.mesh;
  for (auto& p : metres.vertices) p *= 1e-3;
  EXPECT_NE(message(metres, Vector3d::Zero()).find("metres"), std::string::npos);
  // A socket of a few large facets.
  CupSpec coarse;
  coarse.rings = 4;
  coarse.segments = 10;
  coarse.strip = 1;
  EXPECT_NE(message(make_cup(coarse).mesh, Vector3d::Zero()).find("too coarsely meshed"), std::string::npos);
}

// ---- The hip phantom (known cup centre, radius, CE angle, rim regions). ----

struct PhantomCase {
  phantom::HipPhantom ph;
  Acetabulum a;
};

const PhantomCase& phantom_case(phantom::HipVariant variant, anatomy::Side side = anatomy::Side::left) {
  static std::map<std::pair<int, int>, PhantomCase> cache;
  const auto key = std::make_pair(static_cast<int>(variant), static_cast<int>(side));
  auto it = cache.find(key);
  if (it == cache.end()) {
    phantom::HipPhantomParameters p;
    p.variant = variant;
    p.side = side;
    PhantomCase c;
    c.ph = phantom::make_hip_phantom(p);
    c.a = analyse_acetabulum(c.ph.pelvis, c.ph.landmarks.at("HC") + Vector3d(0.4, -0.3, 0.5));
    it = cache.emplace(key, std::move(c)).first;
  }
  return it->second;
}

TEST(AcetabulumPhantom, SphereAndRimAgreeWithTheTruth) {
  for (const auto variant : {phantom::HipVariant::kHealthy, phantom::HipVariant::kPincer}) {
    const PhantomCase& c = phantom_case(variant);
    const Acetabulum& a = c.a;
    SCOPED_TRACE(phantom::to_string(variant));
    EXPECT_LT((a.centre - c.ph.truth.acetabulum_centre_mm).norm(), 0.02);
    EXPECT_NEAR(a.radius_mm, c.ph.truth.acetabulum_radius_mm, 0.02);
    // The lateral centre-edge angle measured on the same mesh, by the phantom's own rule.
    EXPECT_NEAR(a.centre_edge_angle_deg(Vector3d::UnitZ(), Vector3d::UnitX()), c.ph.truth.ce_angle_deg, a.grid.cell_deg);
    // Regions: the lunate surface is socket (or the rim band's inner lip) and articular; no
    // triangle of the ilium, AIIS, ischium or pubis is socket or rim; the phantom's rim (lip and
    // mouth) is rim or outside.
    const auto& names = phantom::pelvis_region_names();
    std::size_t rim_in_socket = 0, rim_total = 0;
    for (std::size_t t = 0; t < a.triangle_parts.size(); ++t) {
      const std::string& region = names[c.ph.pelvis_regions[t]];
      const PelvisPart part = a.triangle_parts[t];
      if (region == "acetabulum") {
        EXPECT_NE(part, PelvisPart::outside) << t;
        EXPECT_EQ(a.articular_triangles[t], 1) << t;
      } else if (region == "rim") {
        ++rim_total;
        if (part == PelvisPart::socket) ++rim_in_socket;
      } else {
        EXPECT_EQ(part, PelvisPart::outside) << t << " " << region;
        EXPECT_EQ(a.articular_triangles[t], 0) << t << " " << region;
      }
    }
    EXPECT_LT(static_cast<double>(rim_in_socket), 0.01 * static_cast<double>(rim_total));
    EXPECT_GT(count_part(a, PelvisPart::rim), 1000u);
    // A head of the cup's size 0.5 mm off centre rests on articular triangles.
    EXPECT_GT(displaced_head_articular_share(c.ph.pelvis, a, 0.5), 0.995);
  }
}

TEST(AcetabulumPhantom, PincerCoversMoreThanHealthy) {
  const Acetabulum& healthy = phantom_case(phantom::HipVariant::kHealthy).a;
  const Acetabulum& pincer = phantom_case(phantom::HipVariant::kPincer).a;
  EXPECT_GT(pincer.covered_fraction, healthy.covered_fraction + 0.1);
  EXPECT_GT(pincer.hemisphere_coverage(Vector3d::UnitZ()), healthy.hemisphere_coverage(Vector3d::UnitZ()));
  // The healthy opening axis: the phantom's cup axis (inclination 45°, anteversion 18°), tilted
  // a little by its anterior wall (+8°) and notch, which are not symmetric about it (measured
  // 1.9°: 46.2°, 16.5°).
  const auto& truth = phantom_case(phantom::HipVariant::kHealthy).ph.truth;
  EXPECT_LT(angle_deg(healthy.opening_axis, truth.acetabular_axis), 3.0);
  const Vector3d superior = Vector3d::UnitZ(), anterior = -Vector3d::UnitY(), lateral = Vector3d::UnitX();
  const OpeningAngles o = healthy.opening_angles(superior, anterior, lateral);
  EXPECT_NEAR(o.inclination_deg, 45.0, 2.5);
  EXPECT_NEAR(o.anteversion_deg, 18.0, 2.5);
  // The pincer's anterosuperior over-coverage lifts the anterior rim: the opening plane turns
  // towards retroversion (the crossover sign of focal over-coverage).
  const OpeningAngles op = pincer.opening_angles(superior, anterior, lateral);
  EXPECT_LT(op.anteversion_deg, o.anteversion_deg - 10.0);
}

TEST(AcetabulumPhantom, RightHipIsTheMirrorOfTheLeft) {
  const Acetabulum& left = phantom_case(phantom::HipVariant::kHealthy).a;
  const Acetabulum& right = phantom_case(phantom::HipVariant::kHealthy, anatomy::Side::right).a;
  const Vector3d flip(-1, 1, 1);
  EXPECT_LT((right.centre - left.centre.cwiseProduct(flip)).norm(), 1e-6);
  EXPECT_LT(angle_deg(right.opening_axis, left.opening_axis.cwiseProduct(flip)), 1e-6);
  EXPECT_TRUE(right.triangle_parts == left.triangle_parts);
  EXPECT_TRUE(right.articular_triangles == left.articular_triangles);
}

// ---- Real segmented hips (../shared/data/real), when present. ----

const std::filesystem::path kRealData = std::filesystem::path(ORTHOSIM_SOURCE_DIR) / ".." / "shared" / "data" / "real";

nlohmann::json read_case(const std::string& name) {
  std::ifstream in(kRealData / name / "case.json");
  return nlohmann::json::parse(in);
}

Vector3d json_vector(const nlohmann::json& j) { return {j[0].get<double>(), j[1].get<double>(), j[2].get<double>()}; }

TEST(AcetabulumReal, SphereCoverageAndOpeningArePlausible) {
  for (const std::string name : {"libhip_m1_l", "bmf_vhf_r"}) {
    SCOPED_TRACE(name);
    if (!std::filesystem::exists(kRealData / name / "pelvis.stl")) GTEST_SKIP() << "no " << name;
    const mesh::TriangleMesh pelvis = mesh::read_mesh(kRealData / name / "pelvis.stl");
    const Landmarks lm = read_landmarks(kRealData / name / "landmarks.csv");
    const nlohmann::json cj = read_case(name);
    const Acetabulum a = analyse_acetabulum(pelvis, lm.at("HC"), {name + "/pelvis.stl"});
    // The case's own robust fit (HC is its centre): radius within 0.5 mm, centre within 1 mm.
    const double ref_radius = name == "libhip_m1_l" ? cj["checks"]["acetabulum_sphere"]["radius"].get<double>()
                                                       : cj["landmarks"]["acetabulum_sphere_right"]["radius"].get<double>();
    EXPECT_NEAR(a.radius_mm, ref_radius, 0.5);
    EXPECT_LT((a.centre - lm.at("HC")).norm(), 1.0);
    EXPECT_LT(a.rms_mm, 0.6);
    EXPECT_GT(a.rejected_fraction, 0.15);  // the fossa, notch and rim are not the lunate surface
    EXPECT_GT(a.covered_fraction, 0.7);
    EXPECT_LT(a.covered_fraction, 1.2);
    EXPECT_GT(a.fossa_fraction, 0.1);
    EXPECT_LT(a.fossa_fraction, 0.6);
    ASSERT_GE(a.rim_polylines.size(), 1u);
    // Opening angles in the case's pelvic axes (APP normal, superior, and lateral from the side).
    const auto& axes = cj["landmarks"]["pelvic_axes_in_file_frame"];
    const Vector3d anterior = json_vector(axes["anterior_APP_normal"]);
    const Vector3d superior = json_vector(axes["superior"]);
    const Vector3d right = json_vector(axes["right"]);
    const Vector3d lateral = name.ends_with("_l") ? -right : right;
    const OpeningAngles o = a.opening_angles(superior, anterior, lateral);
    EXPECT_GT(o.inclination_deg, 35.0);
    EXPECT_LT(o.inclination_deg, 60.0);
    EXPECT_GT(o.anteversion_deg, 5.0);
    EXPECT_LT(o.anteversion_deg, 30.0);
    // A head of the socket's size 0.5 mm off its centre (a segmentation without joint space)
    // rests on articular triangles: measured 100% (libhip_m1_l), 99.95% (bmf_vhf_r; the rest
    // is the rim lip beyond the rim).
    EXPECT_GT(displaced_head_articular_share(pelvis, a, 0.5), 0.999);
    const double ce = a.centre_edge_angle_deg(superior, lateral);
    EXPECT_GT(ce, 20.0);
    EXPECT_LT(ce, 45.0);
    // The femoral head centre as the guess, or a point 8 mm off, finds the same socket.
    for (const Vector3d& guess : {lm.at("FHC"), Vector3d(lm.at("HC") + Vector3d(0, 8, 0))}) {
      const Acetabulum b = analyse_acetabulum(pelvis, guess, {name + "/pelvis.stl"});
      EXPECT_LT((b.centre - a.centre).norm(), 1e-5);
      EXPECT_TRUE(b.triangle_parts == a.triangle_parts);
      EXPECT_TRUE(b.articular_triangles == a.articular_triangles);
    }
  }
}

TEST(AcetabulumReal, ScannerFrameMotionChangesNoPart) {
  if (!std::filesystem::exists(kRealData / "libhip_m1_l" / "pelvis.stl")) GTEST_SKIP() << "no libhip_m1_l";
  const mesh::TriangleMesh pelvis = mesh::read_mesh(kRealData / "libhip_m1_l" / "pelvis.stl");
  const Vector3d hc = read_landmarks(kRealData / "libhip_m1_l" / "landmarks.csv").at("HC");
  const Acetabulum ref = analyse_acetabulum(pelvis, hc);
  std::mt19937_64 rng(1000);
  const Eigen::Isometry3d x = random_motion(rng, 1000.0);
  const Acetabulum a = analyse_acetabulum(moved(pelvis, x), x * hc);
  EXPECT_LT((a.centre - x * ref.centre).norm(), 1e-6);
  EXPECT_LT(angle_deg(a.opening_axis, x.linear() * ref.opening_axis), 1e-6);
  EXPECT_TRUE(a.triangle_parts == ref.triangle_parts);
  EXPECT_TRUE(a.articular_triangles == ref.articular_triangles);
  const Acetabulum m = analyse_acetabulum(phantom::mirror_x(pelvis), Vector3d(-hc.x(), hc.y(), hc.z()));
  EXPECT_TRUE(m.triangle_parts == ref.triangle_parts);
  EXPECT_TRUE(m.articular_triangles == ref.articular_triangles);
}

TEST(AcetabulumReal, ACoarseGenericModelIsRefusedWithTheReason) {
  if (!std::filesystem::exists(kRealData / "opensim_gait2392_r" / "pelvis.stl")) GTEST_SKIP() << "no opensim case";
  const mesh::TriangleMesh pelvis = mesh::read_mesh(kRealData / "opensim_gait2392_r" / "pelvis.stl");
  const Vector3d hc = read_landmarks(kRealData / "opensim_gait2392_r" / "landmarks.csv").at("HC");
  try {
    analyse_acetabulum(pelvis, hc, {"pelvis.stl"});
    FAIL() << "accepted a 242-facet pelvis";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("pelvis.stl: the acetabulum near"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("too coarsely meshed"), std::string::npos) << e.what();
  }
}

}  // namespace acetabulum_test
}  // namespace orthosim::anatomy
