#pragma once
// The production resection volume (issue 6, `--method volume`): the part of the femur that the
// pelvis occupies at any pose of the motion between the pathologic angle θp and the angle to
// restore θt (§5.2 end; the dissertation approximates the same set by a point cloud, Fig. 5-14),
// grown by a safety margin:
//
//     R = { p in femur coordinates : F(p) < 0  and  min_k P(pelvis_from_femur_k · p) < margin }
//
// F and P are the exact signed distances to the femur and pelvis surfaces (negative inside;
// collision::Body::signed_distance, angle-weighted pseudo-normals), the poses k are the angular
// steps of the sweep (≤ 0.25° by default). R is sampled as the narrow-band level set
// S(p) = max(F(p), U(p)), U(p) = min_k P(pose_k · p) − margin, on a sparse lattice of 8³-voxel
// blocks (voxel (i,j,k) centred at (i,j,k)·voxel): only blocks that can hold a value inside the
// band are visited (tested at their centres with the 1-Lipschitz bound of a distance field), and
// along the sweep a pose is skipped when the point cannot have moved close enough to the pelvis
// since the last exact evaluation (conservative advancement: a point at radius r from the joint
// centre moves at most r·φ per step of rotation angle φ). The field is exact at the samples;
// nothing is rasterised at a coarser resolution first.
#include <array>
#include <cmath>
#include <cstdint>
#include <functional>
#include <utility>
#include <memory>
#include <unordered_map>
#include <vector>

#include <Eigen/Geometry>

#include "orthosim/collision/collision.hpp"
#include "orthosim/mesh/triangle_mesh.hpp"

namespace orthosim::resection {

struct SweptVolumeOptions {
  double voxel_mm = 0.25;     ///< lattice spacing (issue 6: ≤ 0.25 mm by default)
  double margin_mm = 0.5;     ///< safety margin added around the pelvis
  double band_voxels = 3.0;   ///< half width of the stored narrow band
};

/// The union field U(p) = min_k P(pose_k · p) − margin for points in femur coordinates.
class SweptPelvis {
 public:
  /// `sweeps`: one or more sweeps (one per target motion), each a list of poses
  /// pelvis_from_femur in order, adjacent poses close together, the first pose of each sweep
  /// free of contact (the pathologic angle is the last free angle). `femur_centre`: the rotation
  /// centre in femur coordinates (FHC): the advancement bound uses distances from it.
  SweptPelvis(const collision::Body& pelvis, std::vector<std::vector<Eigen::Isometry3d>> sweeps,
              const Eigen::Vector3d& femur_centre, double margin_mm);

  /// U(p) clamped to [lower, upper]: the sweep stops once the value is below `lower` (deep
  /// inside the union) and skips poses that cannot bring it below `upper`. Exact in between.
  /// `pose_of_min` receives the pose index attaining the minimum (−1 when above `upper`).
  double value(const Eigen::Vector3d& p_femur, double lower, double upper, int* pose_of_min = nullptr) const;

  /// Exact U(p) (no clamping) and its gradient (femur coordinates, unit); NaN gradient when the
  /// sweep is empty.
  double exact(const Eigen::Vector3d& p_femur, Eigen::Vector3d* gradient = nullptr) const;

  std::size_t pose_count() const;
  double margin_mm() const { return margin_; }
  const Eigen::Vector3d& centre() const { return centre_; }

 private:
  const collision::Body& pelvis_;
  std::vector<std::vector<Eigen::Isometry3d>> sweeps_;
  Eigen::Vector3d centre_;
  double margin_;
  double step_angle_rad_ = 0;    ///< largest rotation between adjacent poses
  double step_offset_mm_ = 0;    ///< largest motion of the centre between adjacent poses
};

/// The sampled resection field on a sparse block lattice.
struct SweptField {
  static constexpr int kBlock = 8;
  static constexpr int kBlockVoxels = kBlock * kBlock * kBlock;
  double voxel_mm = 0.25;
  double band_mm = 0.75;     ///< values are clamped to [−band, band]; absent voxels read +band
  double margin_mm = 0.5;
  struct Block {
    std::array<std::int32_t, 3> origin{};  ///< voxel index of the block's first voxel
    std::array<float, kBlockVoxels> s{};   ///< max(F, U), clamped to the band
    std::array<float, kBlockVoxels> f{};   ///< F, exact (mm), NaN where not needed
  };
  std::vector<Block> blocks;  ///< sorted by origin (deterministic)
  std::unordered_map<std::uint64_t, std::uint32_t> index;  ///< block key → position in blocks

  static std::uint64_t key(std::int32_t bx, std::int32_t by, std::int32_t bz);
  /// S at voxel (i, j, k); +band when the block is absent.
  float s_at(std::int32_t i, std::int32_t j, std::int32_t k) const;
  float f_at(std::int32_t i, std::int32_t j, std::int32_t k) const;
  /// F at the voxel nearest to p (femur coordinates); NaN where the field holds none.
  float f_at_point(const Eigen::Vector3d& p) const {
    const Eigen::Vector3d q = p / voxel_mm;
    return f_at(static_cast<std::int32_t>(std::lround(q.x())), static_cast<std::int32_t>(std::lround(q.y())),
                static_cast<std::int32_t>(std::lround(q.z())));
  }
  Eigen::Vector3d centre_of(std::int32_t i, std::int32_t j, std::int32_t k) const {
    return Eigen::Vector3d(i, j, k) * voxel_mm;
  }
  std::size_t inside_voxel_count() const;  ///< voxels with S < 0
  double evaluations_femur = 0, evaluations_pelvis = 0;  ///< exact distance queries made
};

/// The blocks (block coordinates: voxel index / kBlock) of the lattice of `voxel_mm` whose voxel
/// centres cover `box`.
std::vector<std::array<std::int32_t, 3>> blocks_covering(const Eigen::AlignedBox3d& box, double voxel_mm);

/// A field sampled over the given blocks: `sample(p)` returns {S, F} at the voxel centre p
/// (femur coordinates); S is clamped to the band. Blocks are sorted and filled in parallel, so
/// the result is the same for any thread count. The seed method's closure, the sphericity goal
/// and the test fixtures fill their fields through here.
using FieldSample = std::function<std::pair<double, double>(const Eigen::Vector3d& p)>;
SweptField sample_field(std::vector<std::array<std::int32_t, 3>> blocks, double voxel_mm, double band_mm,
                        const FieldSample& sample);

/// The union of two resection fields on the same lattice (same voxel and band): S = min(Sa, Sb)
/// voxel by voxel, F from whichever field holds the voxel. InputError when the lattices differ.
SweptField unite_fields(const SweptField& a, const SweptField& b);

/// Samples S over every block that can hold a value inside the band. Deterministic for any
/// thread count (blocks are independent; their order is sorted).
SweptField compute_swept_field(const collision::Body& femur, const SweptPelvis& union_field,
                               const Eigen::Vector3d& femur_centre, const SweptVolumeOptions& options);

/// One connected piece of R (26-connected voxels with S < 0): the dissertation's "fused point
/// cloud" problem (§5.4) solved by labelling.
struct VoxelRegion {
  std::vector<std::array<std::int32_t, 3>> voxels;  ///< voxel indices with S < 0
  double max_depth_mm = 0;   ///< largest distance below the original femur surface (−F)
  Eigen::Vector3d deepest_point = Eigen::Vector3d::Zero();  ///< femur coordinates
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();       ///< femur coordinates
  Eigen::AlignedBox3d bbox;                                  ///< of the voxel centres ± voxel/2
};

/// Regions, largest first (ties: smallest first voxel), deterministic.
std::vector<VoxelRegion> label_regions(const SweptField& field);

/// A closed, outward, watertight mesh of the zero level of S (OpenVDB volumeToMesh; quads split
/// along the shorter diagonal). With `only`, voxels with S < 0 not in that region read +band so
/// that only its surface is meshed.
mesh::TriangleMesh mesh_field(const SweptField& field, const VoxelRegion* only = nullptr);

}  // namespace orthosim::resection
