#pragma once
// Paired-point rigid registration: the rotation and translation that best map source points
// onto their paired target points in the least-squares sense (Arun et al. 1987; Umeyama 1991,
// with the reflection fix). Step 3 of the ICP loop (Fig. 4-1) and the paired-point initial
// registration of §4.2.
#include <span>
#include <string_view>

#include <Eigen/Geometry>

namespace orthosim::geometry {

struct RigidFitResult {
  Eigen::Isometry3d target_from_source = Eigen::Isometry3d::Identity();
  /// Fiducial registration error: sqrt(Σ wᵢ |T sᵢ − tᵢ|² / Σ wᵢ) (mm; RMS when unweighted).
  double fre_rms = 0;
};

/// Minimises Σ wᵢ |R sᵢ + t − tᵢ|² over rotations R (det +1: a reflection is never returned,
/// even for planar or noisy input) and translations t.
/// `weights` is empty (all 1) or one finite, non-negative weight per pair.
/// Throws InputError naming `source_name` when the sizes differ, a weight is negative or not
/// finite, fewer than 3 pairs have positive weight, or the points are coincident or collinear
/// (the rotation would be undetermined). Does not allocate.
RigidFitResult fit_rigid(std::span<const Eigen::Vector3d> source,
                         std::span<const Eigen::Vector3d> target,
                         std::span<const double> weights = {},
                         std::string_view source_name = "rigid fit");

}  // namespace orthosim::geometry
