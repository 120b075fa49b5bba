#pragma once
// A ball-and-socket hip with a cylindrical neck whose range of motion is known in closed form:
// cup = hemispherical shell (plus an out-of-reach plate) (inner radius Ri, outer 32 mm) around the origin opening laterally
// (+x, a left hip in LPS), femur = head sphere (24 mm) + neck cylinder (radius rn) along +x +
// shaft going down from the neck's end. Frames coincide with the world axes, so neutral is the
// identity. Any rotation about an axis perpendicular to x turns the neck towards the rim circle
// (radius Ri in the plane x = 0): the neck touches it (distance = threshold) at
//   φ = acos((rn + threshold) / Ri).
// Abduction, adduction, er90 and ir90 are such rotations; flexion/extension (about x) never
// impinge.
#include <cmath>
#include <filesystem>
#include <numbers>

#include "orthosim/anatomy/landmarks.hpp"
#include "orthosim/mesh/io.hpp"
#include "orthosim/mesh/primitives.hpp"
#include "orthosim/mesh/remesh.hpp"

namespace orthosim::test {

struct SyntheticHip {
  mesh::TriangleMesh pelvis, femur;
  anatomy::Landmarks landmarks;
  double cup_inner = 26, neck_radius = 15;
  double expected_deg(double threshold = 0.1) const {
    return std::acos((neck_radius + threshold) / cup_inner) * 180.0 / std::numbers::pi;
  }
};

inline void append(mesh::TriangleMesh& to, const mesh::TriangleMesh& from) {
  const auto base = static_cast<std::int32_t>(to.vertices.size());
  to.vertices.insert(to.vertices.end(), from.vertices.begin(), from.vertices.end());
  for (auto t : from.triangles) to.triangles.push_back({t[0] + base, t[1] + base, t[2] + base});
}

inline SyntheticHip make_synthetic_hip(double cup_inner = 26, int resolution = 128) {
  SyntheticHip h;
  h.cup_inner = cup_inner;
  // Shell opening towards −z, turned so that it opens towards +x (Ry(−90°): z → −x).
  mesh::TriangleMesh cup = mesh::make_spherical_shell(Eigen::Vector3d::Zero(), cup_inner, 32.0, resolution, 90.0);
  const Eigen::Matrix3d r = Eigen::AngleAxisd(-std::numbers::pi / 2, Eigen::Vector3d::UnitY()).toRotationMatrix();
  for (auto& v : cup.vertices) v = r * v;
  h.pelvis = cup;
  // An "iliac plate" above the cup, towards the ASIS: out of the neck's reach at every pose
  // (its points are ≥ 40 mm from the centre and medial, x ≤ −10), it makes the pelvis look like
  // one for the swapped-file check.
  mesh::TriangleMesh plate = mesh::make_box(Eigen::Vector3d(-60, -10, 40), Eigen::Vector3d(-10, 10, 130));
  mesh::remesh_max_edge(plate, 4.0);
  append(h.pelvis, plate);
  append(h.femur, mesh::make_icosphere(Eigen::Vector3d::Zero(), 24.0, 5));
  // Cylinders are long thin triangles; split them to ≤ 2 mm edges as §5.2 prepares every model
  // (< 4 mm), so that bounding spheres stay small.
  mesh::TriangleMesh neck = mesh::make_cylinder(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX(), h.neck_radius, 50.0, resolution);
  mesh::TriangleMesh shaft = mesh::make_cylinder(Eigen::Vector3d(50, 0, 20), -Eigen::Vector3d::UnitZ(), 15.0, 250.0, 48);
  mesh::remesh_max_edge(neck, 2.0);
  mesh::remesh_max_edge(shaft, 4.0);
  append(h.femur, neck);
  append(h.femur, shaft);
  auto& l = h.landmarks;
  l.add("ASIS_L", {35, -20, 120});
  l.add("ASIS_R", {-205, -20, 120});
  l.add("PT_L", {-60, -20, -40});
  l.add("PT_R", {-110, -20, -40});
  l.add("HC", {0, 0, 0});
  l.add("FHC", {0, 0, 0});
  l.add("FE_MED", {-40, 0, -400});
  l.add("FE_LAT", {40, 0, -400});
  return h;
}

/// x → −x for meshes (winding restored) and landmarks (L/R names swapped): the right hip.
inline SyntheticHip mirror(const SyntheticHip& in) {
  SyntheticHip out = in;
  for (auto* m : {&out.pelvis, &out.femur}) {
    for (auto& v : m->vertices) v.x() = -v.x();
    for (auto& t : m->triangles) std::swap(t[1], t[2]);
  }
  out.landmarks = anatomy::Landmarks();
  for (const auto& lm : in.landmarks.all()) {
    std::string name = lm.name;
    if (name.ends_with("_L")) name.back() = 'R';
    else if (name.ends_with("_R")) name.back() = 'L';
    out.landmarks.add(name, {-lm.position_mm.x(), lm.position_mm.y(), lm.position_mm.z()});
  }
  return out;
}

/// The same rigid motion applied to everything.
inline SyntheticHip moved(const SyntheticHip& in, const Eigen::Isometry3d& t) {
  SyntheticHip out = in;
  for (auto* m : {&out.pelvis, &out.femur})
    for (auto& v : m->vertices) v = t * v;
  out.landmarks = anatomy::Landmarks();
  for (const auto& lm : in.landmarks.all()) out.landmarks.add(lm.name, t * lm.position_mm);
  return out;
}

inline void write_hip(const SyntheticHip& h, const std::filesystem::path& dir) {
  mesh::write_mesh(dir / "pelvis.stl", h.pelvis);
  mesh::write_mesh(dir / "femur.stl", h.femur);
  anatomy::write_landmarks_csv(dir / "landmarks.csv", h.landmarks);
}

}  // namespace orthosim::test
