#pragma once
// Narrow-band signed-distance level sets: our small wrapper around OpenVDB 10 (DESIGN.md,
// Dependencies). OpenVDB headers stay inside level_set.cpp — this interface takes and returns
// plain types (TriangleMesh, Eigen vectors, std::function), so that a translation unit using
// level sets does not pay OpenVDB's compile time.
//
// Sign convention: negative inside, positive outside, values in millimetres. A level set stores
// exact-ish distances only in a narrow band of `half_width_voxels` voxels around the surface;
// further away `sample()` returns ±half_width_voxels·voxel_size_mm (clamped).
//
// Used by the hip phantom (implicit shapes → watertight meshes) and by resection (mesh → SDF,
// CSG of bones, volume, connected regions, watertight meshes of the result).
#include <cstddef>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "orthosim/mesh/triangle_mesh.hpp"

namespace orthosim::mesh {

/// An implicit shape: f(p) < 0 inside, > 0 outside, approximately the signed distance in mm near
/// the surface. Must be safe to call concurrently from several threads.
using ImplicitFunction = std::function<double(const Eigen::Vector3d&)>;

/// Axis-aligned box in mm.
struct Box3 {
  Eigen::Vector3d min = Eigen::Vector3d::Zero();
  Eigen::Vector3d max = Eigen::Vector3d::Zero();
};

struct LevelSetOptions {
  /// Edge length of a voxel (mm). Every level set combined in a CSG operation must share it.
  double voxel_size_mm = 0.5;
  /// Half width of the narrow band in voxels (OpenVDB's default is 3).
  double half_width_voxels = 3.0;
};

/// A narrow-band level set (an OpenVDB FloatGrid underneath). Cheap to move, deep-copied on copy.
/// Voxel (i,j,k) has its centre at (i,j,k)·voxel_size_mm, so two level sets of the same voxel
/// size are always aligned.
class LevelSet {
 public:
  LevelSet();
  ~LevelSet();
  LevelSet(const LevelSet& other);
  LevelSet& operator=(const LevelSet& other);
  LevelSet(LevelSet&& other) noexcept;
  LevelSet& operator=(LevelSet&& other) noexcept;

  double voxel_size_mm() const;
  double half_width_voxels() const;
  /// True when no voxel is active (an empty shape, or a default-constructed level set).
  bool empty() const;
  std::size_t active_voxel_count() const;

  /// Trilinear sample of the signed distance at `p` (mm), clamped to the band.
  double sample(const Eigen::Vector3d& p) const;
  /// Enclosed volume (mm³) of the zero level set; 0 for an empty level set.
  double volume_mm3() const;
  /// Bounding box of the active voxels (mm); a zero box when empty.
  Box3 bounding_box() const;

  struct Impl;
  /// For level_set.cpp only.
  Impl& impl() { return *impl_; }
  const Impl& impl() const { return *impl_; }

 private:
  std::unique_ptr<Impl> impl_;
};

/// Samples `f` on the voxel lattice covering `bounds` (mm) into a narrow-band level set.
/// Blocks of 8³ voxels whose centre value proves them farther than the band from the surface
/// are skipped; `lipschitz` is the bound on |∇f| that proof uses (1 for an exact SDF; smooth
/// unions of SDFs keep 1; use more for approximate distances). The shape must lie inside
/// `bounds` (ComputationError otherwise: a surface touching the box would be cut open).
/// Deterministic for any thread count.
LevelSet level_set_from_implicit(const ImplicitFunction& f, const Box3& bounds,
                                 const LevelSetOptions& options, double lipschitz = 1.5);

/// Signed distance level set of a closed, consistently oriented triangle mesh (mm).
/// InputError(source, …) when the mesh is empty or has out-of-range indices.
LevelSet level_set_from_mesh(const TriangleMesh& mesh, const LevelSetOptions& options,
                             const std::string& source = "mesh");

/// CSG on level sets of the same voxel size (ComputationError otherwise). Exact min/max of the
/// distances, i.e. sharp edges where the surfaces cross.
LevelSet level_set_union(const LevelSet& a, const LevelSet& b);
/// a minus b.
LevelSet level_set_difference(const LevelSet& a, const LevelSet& b);
LevelSet level_set_intersection(const LevelSet& a, const LevelSet& b);

/// Moves the surface outward by `distance_mm` (negative: inward), rebuilding the narrow band.
LevelSet level_set_offset(const LevelSet& a, double distance_mm);

/// The connected pieces of the shape (separate solids), largest volume first (ties broken by
/// bounding-box minimum, so the order is deterministic).
std::vector<LevelSet> level_set_components(const LevelSet& a);

/// Meshes the zero level set (OpenVDB volumeToMesh, no adaptivity) into a closed triangle mesh:
/// quads are split along their shorter diagonal, faces are oriented outward (counter-clockwise
/// seen from outside), and vertices/triangles are put in a canonical sorted order so that the
/// result is byte-identical whatever the thread count. Empty level set → empty mesh.
TriangleMesh level_set_to_mesh(const LevelSet& a);

}  // namespace orthosim::mesh
