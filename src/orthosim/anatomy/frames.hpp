#pragma once
// Anatomical coordinate systems of the hip (§5.2, Fig. 5-10) and the side-aware joint angles
// that every range-of-motion, playback and resection result is expressed in.
//
// Pelvic frame (origin HC): X parallel to the ASIS–ASIS line, pointing laterally (towards the
// hip's own side); Z in the anterior pelvic plane (ASIS_L, ASIS_R, midpoint of PT_L/PT_R),
// perpendicular to X, pointing superiorly; Y = Z × X.
// Femoral frame (origin FHC): z from the epicondyle midpoint to FHC (superior); y perpendicular
// to the plane (FHC, FE_MED, FE_LAT): y = z × (FE_LAT − FE_MED); x = y × z (lateral).
//
// For a left hip this is exactly the dissertation's frame (X lateral, Y posterior, Z superior),
// and it is right-handed. For a right hip X still points laterally and Z superiorly, so the
// right-handed frame has Y pointing ANTERIORLY: it is the mirror image of the left frame with Y
// flipped. The same formulas give both sides; only "which ASIS is lateral" depends on the side.
// Joint angles (flexion, abduction, internal rotation; positive values) then mean the same
// clinical motion on both sides, see hip_rotation(). docs/rom.md "Frames and sides" explains it.
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "orthosim/anatomy/landmarks.hpp"
#include "orthosim/mesh/triangle_mesh.hpp"

namespace orthosim::anatomy {

enum class Side { left, right };

std::string to_string(Side side);
/// Parses "left"/"right" ("l"/"r" too); InputError(source, ...) otherwise.
Side parse_side(const std::string& text, const std::string& source = "--side");
/// +1 for a left hip, −1 for a right hip: the sign that turns the left-hip formulas into the
/// right-hip ones (the mirror with Y flipped).
inline double side_sign(Side side) { return side == Side::left ? 1.0 : -1.0; }

/// Clinical hip joint angles in degrees: positive flexion, abduction and internal rotation on
/// both sides. Composition (hip_rotation) is intrinsic flexion → abduction → rotation, i.e. the
/// ISB joint coordinate system of Wu et al. (2002): flexion about the pelvic mediolateral axis,
/// ab/adduction about the floating axis, rotation about the femoral long axis.
struct JointAngles {
  double flexion_deg = 0;
  double abduction_deg = 0;
  double rotation_deg = 0;  ///< internal rotation positive, external negative
};

/// pelvic_frame_from_femoral_frame rotation for the given angles on `side`.
/// Left hip (X lateral, Y posterior, Z superior): flexion moves the knee anteriorly (−Y), which is
/// a rotation of −flexion about X; abduction moves it laterally (+X): −abduction about Y;
/// internal rotation turns the anterior surface medially: −rotation about z. For the right hip
/// (Y anterior) the mirror flips the signs of the rotations about X and Z, not about Y.
Eigen::Matrix3d hip_rotation(const JointAngles& angles, Side side);

/// Inverse of hip_rotation (angles in (−180, 180], abduction in [−90, 90]).
JointAngles hip_angles(const Eigen::Matrix3d& pelvic_frame_from_femoral_frame, Side side);

/// ISB (Wu et al. 2002) hip angles: flexion, adduction (positive), internal rotation (positive).
struct IsbAngles {
  double flexion_deg = 0;
  double adduction_deg = 0;
  double internal_rotation_deg = 0;
};
IsbAngles isb_angles(const JointAngles& angles);

/// Which side the landmarks describe: the hip centre (HC, else FHC) relative to the ASIS
/// midpoint along ASIS_L − ASIS_R. nullopt when neither centre is available.
std::optional<Side> side_from_landmarks(const Landmarks& landmarks,
                                        const std::optional<Eigen::Vector3d>& hip_centre = {});

/// pelvis_from_pelvic_frame (Fig. 5-10) with origin `hip_centre` (pelvis coordinates).
/// InputError naming the landmarks when ASIS/PT are missing, coincident or collinear.
Eigen::Isometry3d pelvic_frame(const Landmarks& landmarks, Side side,
                               const Eigen::Vector3d& hip_centre);

/// femur_from_femoral_frame (Fig. 5-10) with origin `head_centre` (femur coordinates).
/// InputError naming the landmarks when FE_MED/FE_LAT are missing, coincident or collinear with
/// the head centre.
Eigen::Isometry3d femoral_frame(const Landmarks& landmarks, const Eigen::Vector3d& head_centre);

/// Sphere estimate of a joint surface around a seed point.
struct SphereEstimate {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double radius_mm = 0;
  double rms_mm = 0;
  std::size_t points = 0;
};

/// Fits the femoral head (convex: outward normals point away from the centre) near `seed`.
/// Iterates: vertices within 45 mm of the current centre whose normal is radial and whose distance
/// is within ±1.5 mm of the current radius (after the first pass), then a least-squares sphere.
SphereEstimate fit_femoral_head(const mesh::TriangleMesh& femur, const Eigen::Vector3d& seed);
/// Fits the acetabulum (concave: the bone's outward normals point towards the centre).
SphereEstimate fit_acetabulum(const mesh::TriangleMesh& pelvis, const Eigen::Vector3d& seed);

struct HipFrameOptions {
  std::optional<Side> side;          ///< nullopt: inferred from the landmarks
  double centre_warning_mm = 2.0;    ///< warn when |FHC − HC| exceeds it
};

/// Everything the ROM simulation needs to pose the femur against the pelvis.
struct HipFrames {
  Side side = Side::left;
  bool side_inferred = false;
  Eigen::Isometry3d pelvis_from_pelvic_frame = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d femur_from_femoral_frame = Eigen::Isometry3d::Identity();
  Eigen::Vector3d hip_centre_mm = Eigen::Vector3d::Zero();          ///< HC, pelvis coordinates
  Eigen::Vector3d head_centre_mm = Eigen::Vector3d::Zero();         ///< FHC, femur coordinates
  bool hip_centre_estimated = false;   ///< HC came from a sphere fit of the acetabulum
  bool head_centre_estimated = false;  ///< FHC came from a sphere fit of the femoral head
  std::optional<SphereEstimate> acetabulum_fit;
  std::optional<SphereEstimate> head_fit;
  double centre_offset_mm = 0;  ///< |FHC − HC| as the bones lie (before alignment)
  std::vector<std::string> warnings;

  /// Femur posed at `angles`: pelvis_from_femur = P · R(angles) · F⁻¹ (FHC on HC; neutral when
  /// all angles are zero).
  Eigen::Isometry3d pelvis_from_femur(const JointAngles& angles) const;
  /// Rotation part in the anatomical frames of a given pelvis_from_femur.
  JointAngles angles_of(const Eigen::Isometry3d& pelvis_from_femur) const;
  /// FHC − HC in pelvic-frame coordinates for a given pelvis_from_femur (mm).
  Eigen::Vector3d centre_translation(const Eigen::Isometry3d& pelvis_from_femur) const;
};

/// Builds both frames from the landmarks. HC / FHC come from the landmarks; a missing one is
/// estimated by a sphere fit of the acetabulum / femoral head seeded with the other (or, when
/// both are missing, seeded with the femur vertex farthest from the epicondyles), which needs the
/// meshes (nullptr: the missing landmark is an InputError). Checks: side consistent with the
/// landmarks, femoral lateral axis pointing laterally (FE_MED/FE_LAT not swapped).
HipFrames build_hip_frames(const Landmarks& landmarks, const HipFrameOptions& options,
                           const mesh::TriangleMesh* pelvis = nullptr,
                           const mesh::TriangleMesh* femur = nullptr);

}  // namespace orthosim::anatomy
