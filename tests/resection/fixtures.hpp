#pragma once
// Analytic hip-like fixtures for the resection tests: a femur made of a spherical head, a shaft
// and optional cam-like bumps (smooth union of signed distance functions, meshed watertight by
// the resection module's own level-set mesher), and a pelvis block that the bump meets during
// flexion. Both bones live in the pelvic frame of a left hip with HC = FHC = origin, so the
// HipFrames are identities and the motions are pure rotations about the origin.
#include <algorithm>
#include <cmath>
#include <functional>
#include <vector>

#include <Eigen/Core>
#include <tbb/parallel_for.h>

#include "orthosim/anatomy/frames.hpp"
#include "orthosim/mesh/primitives.hpp"
#include "orthosim/mesh/remesh.hpp"
#include "orthosim/resection/swept_volume.hpp"

namespace orthosim::resection::testing {

inline double sd_sphere(const Eigen::Vector3d& p, const Eigen::Vector3d& c, double r) { return (p - c).norm() - r; }
inline double sd_capsule(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b, double r) {
  const Eigen::Vector3d pa = p - a, ba = b - a;
  const double h = std::clamp(pa.dot(ba) / ba.squaredNorm(), 0.0, 1.0);
  return (pa - h * ba).norm() - r;
}
inline double smooth_min(double a, double b, double k) {
  const double h = std::clamp(0.5 + 0.5 * (b - a) / k, 0.0, 1.0);
  return b * (1 - h) + a * h - k * h * (1 - h);
}

/// Meshes f (negative inside) on the lattice of `voxel` over `box` (the shape must lie inside).
inline mesh::TriangleMesh mesh_implicit(const std::function<double(const Eigen::Vector3d&)>& f,
                                        const Eigen::AlignedBox3d& box, double voxel) {
  SweptField sf;
  sf.voxel_mm = voxel;
  sf.band_mm = 3 * voxel;
  constexpr int B = SweptField::kBlock;
  const Eigen::Vector3i lo = (box.min() / (B * voxel)).array().floor().cast<int>();
  const Eigen::Vector3i hi = (box.max() / (B * voxel)).array().floor().cast<int>();
  std::vector<std::array<std::int32_t, 3>> blocks;
  for (int x = lo.x(); x <= hi.x(); ++x)
    for (int y = lo.y(); y <= hi.y(); ++y)
      for (int z = lo.z(); z <= hi.z(); ++z) blocks.push_back({x, y, z});
  sf.blocks.resize(blocks.size());
  tbb::parallel_for(std::size_t{0}, blocks.size(), [&](std::size_t n) {
    auto& blk = sf.blocks[n];
    blk.origin = {blocks[n][0] * B, blocks[n][1] * B, blocks[n][2] * B};
    for (int a = 0; a < B; ++a)
      for (int b = 0; b < B; ++b)
        for (int c = 0; c < B; ++c) {
          const Eigen::Vector3d p = Eigen::Vector3d(blk.origin[0] + a, blk.origin[1] + b, blk.origin[2] + c) * voxel;
          blk.s[static_cast<std::size_t>((a * B + b) * B + c)] =
              static_cast<float>(std::clamp(f(p), -sf.band_mm, sf.band_mm));
        }
  });
  for (std::size_t n = 0; n < blocks.size(); ++n)
    sf.index.emplace(SweptField::key(blocks[n][0], blocks[n][1], blocks[n][2]), static_cast<std::uint32_t>(n));
  return mesh_field(sf);
}

struct Bump {
  Eigen::Vector3d centre;
  double radius;
};

/// Head (r 20 at the origin), shaft (capsule r 11 from the origin to 55 mm distal), bumps.
inline mesh::TriangleMesh make_femur(const std::vector<Bump>& bumps, double voxel = 0.7) {
  auto f = [&](const Eigen::Vector3d& p) {
    double d = smooth_min(sd_sphere(p, Eigen::Vector3d::Zero(), 20.0),
                          sd_capsule(p, Eigen::Vector3d::Zero(), Eigen::Vector3d(0, 0, -55), 11.0), 2.0);
    for (const auto& b : bumps) d = smooth_min(d, sd_sphere(p, b.centre, b.radius), 1.5);
    return d;
  };
  return mesh_implicit(f, Eigen::AlignedBox3d(Eigen::Vector3d(-32, -32, -70), Eigen::Vector3d(32, 32, 32)), voxel);
}

/// The bump of the "cam" femur: anterior-superior on the head (left hip: −Y anterior), centre at
/// 22 mm from the head centre, radius 6 — it rises ≈ 8 mm above the head.
inline Bump cam_bump() { return {Eigen::Vector3d(0, -22 / std::sqrt(2.0), 22 / std::sqrt(2.0)), 6.0}; }
/// Two lesions for the separation test: bumps 18 mm apart along X (each 22 mm from the centre,
/// radius 6), each meeting its own block at ≈ 13° of flexion.
inline std::vector<Bump> two_bumps() {
  const double a = std::sqrt((22.0 * 22.0 - 81.0) / 2.0);
  return {{Eigen::Vector3d(-9, -a, a), 6.0}, {Eigen::Vector3d(9, -a, a), 6.0}};
}

inline void append(mesh::TriangleMesh& m, const mesh::TriangleMesh& b) {
  const auto off = static_cast<std::int32_t>(m.vertices.size());
  m.vertices.insert(m.vertices.end(), b.vertices.begin(), b.vertices.end());
  for (auto t : b.triangles) m.triangles.push_back({t[0] + off, t[1] + off, t[2] + off});
}

/// The pelvis: a block superior-anterior that the cam bump meets at ≈ 5.5° of flexion (the head
/// itself stays ≥ 3.5 mm away at every angle); with `two_blocks`, two narrower blocks at x < 0
/// and x > 0, one per bump of two_bumps().
/// Facets are refined to ≤ 1 mm edges: the seed narrow phase tests pelvis VERTICES (Fig. 5-8),
/// so a box of 8 vertices would never be seen penetrating.
inline mesh::TriangleMesh make_pelvis(bool two_blocks = false) {
  mesh::TriangleMesh m;
  if (!two_blocks) {
    m = mesh::make_box(Eigen::Vector3d(-10, -20, 23), Eigen::Vector3d(10, -5, 40));
  } else {
    m = mesh::make_box(Eigen::Vector3d(-14, -20, 23), Eigen::Vector3d(-4, -5, 40));
    append(m, mesh::make_box(Eigen::Vector3d(4, -20, 23), Eigen::Vector3d(14, -5, 40)));
  }
  mesh::remesh_max_edge(m, 1.0);
  return m;
}

inline anatomy::HipFrames identity_frames() {
  anatomy::HipFrames f;
  f.side = anatomy::Side::left;
  return f;
}

}  // namespace orthosim::resection::testing
