#pragma once
// The parametric hip phantom: a synthetic "sawbone" hemipelvis and proximal femur with known
// truth (issue 3; dissertation §2.2 for the FAI morphologies, §5.2 for the models and frames).
//
// Frame: the dissertation's pelvic frame of a LEFT hip (Fig. 5-10): origin at the hip centre,
// X lateral, Y posterior, Z superior; the femur is in its neutral pose (femoral frame = pelvic
// frame, FHC = HC). A right hip is the exact mirror image through the sagittal plane x = 0
// (x → −x, triangle winding restored, landmarks mirrored and ASIS/PT sides swapped).
//
// Geometry: implicit shapes (smooth unions/differences of primitives, implicit_shapes.hpp)
// sampled into OpenVDB level sets and meshed into one closed, manifold, outward surface per bone
// (mesh/level_set.hpp). The voxel size is chosen from the requested facet counts.
//
// Variants (§2.2, Fig. 2-5): healthy; cam (an asphericity at the head–neck junction, sized so
// that the alpha angle measured on the mesh equals the request); pincer (over-coverage of the
// anterosuperior rim, sized so that the lateral centre-edge angle equals the request); mixed.
#include <array>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "orthosim/anatomy/landmarks.hpp"
#include "orthosim/anatomy/side.hpp"
#include "orthosim/mesh/triangle_mesh.hpp"

namespace orthosim::phantom {

enum class HipVariant { kHealthy, kCam, kPincer, kMixed };

const char* to_string(HipVariant variant);
/// "healthy"/"cam"/"pincer"/"mixed"; InputError(source, …) otherwise.
HipVariant parse_hip_variant(const std::string& text, const std::string& source = "--variant");
/// Clock text "1:30", "3", "10:45" → hours in [0, 12); InputError(source, …) otherwise.
double parse_clock(const std::string& text, const std::string& source);
/// Hours → "h:mm" (12 for 0).
std::string format_clock(double hours);

struct HipPhantomParameters {
  anatomy::Side side = anatomy::Side::left;  ///< right = the exact mirror of left
  HipVariant variant = HipVariant::kHealthy;

  // Femur.
  double head_radius_mm = 24.0;
  double neck_shaft_angle_deg = 130.0;
  double femoral_anteversion_deg = 12.0;
  /// Cam only: requested maximum alpha angle (Nötzli, Fig. 2-8); default 70°.
  std::optional<double> alpha_deg;
  /// Cam only: centre of the lesion on the neck clock (12 superior, 3 anterior); default 2:30 (see docs/phantom.md).
  double cam_clock_h = 2.5;
  /// Cam only: arc of the lesion around the neck (degrees of clock angle, full width at which it
  /// fades out; flat top over its middle half).
  double cam_arc_deg = 120.0;
  /// Cam only: prominence of the lesion at the junction (mm); default grows with alpha.
  std::optional<double> cam_height_mm;

  // Pelvis.
  double joint_space_mm = 3.0;
  double acetabular_inclination_deg = 45.0;
  double acetabular_anteversion_deg = 18.0;
  /// Lateral centre-edge angle (Wiberg); default 30° (healthy, cam), 40° (pincer, mixed).
  std::optional<double> ce_angle_deg;
  /// Pincer only: centre of the over-coverage on the acetabular clock; default 1:30.
  double pincer_clock_h = 1.5;

  // Resolution.
  std::size_t femur_facets = 65000;
  std::size_t pelvis_facets = 80000;

  /// Alpha-angle threshold: the contour "exceeds the radius" when it is farther than
  /// radius + tolerance from the head centre (anatomy/alpha_angle.hpp). The cam is calibrated and
  /// measured at it. 0.5 mm is also what `anatomy alpha` derives for this head by default (the
  /// floor: an exact sphere's surface tolerance is its chord error, ~0.01 mm), so that the
  /// phantom's "alpha 70°" is the default measurement's.
  double alpha_tolerance_mm = 0.5;
  /// Recorded in phantom.json. The generator has no random element: the seed is kept so that
  /// every built-in data set carries one (DESIGN.md, Conventions: Randomness).
  std::uint64_t seed = 0;

  /// InputError("phantom hip", …) naming the offending parameter.
  void validate() const;
  /// Effective defaults filled in (alpha for cam/mixed, CE angle, cam height).
  double effective_alpha_deg() const;
  double effective_ce_deg() const;
  bool has_cam() const { return variant == HipVariant::kCam || variant == HipVariant::kMixed; }
  bool has_pincer() const {
    return variant == HipVariant::kPincer || variant == HipVariant::kMixed;
  }
};

/// One step of a parameter calibration (the cam height or the rim coverage), for phantom.json.
struct CalibrationStep {
  std::string stage;  ///< "implicit" (measured on the implicit shape) or "mesh"
  double parameter = 0.0;
  double measured_deg = 0.0;
};

struct HipPhantomTruth {
  Eigen::Vector3d head_centre_mm = Eigen::Vector3d::Zero();
  double head_radius_mm = 0.0;
  Eigen::Vector3d acetabulum_centre_mm = Eigen::Vector3d::Zero();
  double acetabulum_radius_mm = 0.0;
  /// Unit neck axis from the head centre towards the neck.
  Eigen::Vector3d neck_axis = Eigen::Vector3d::UnitX();
  /// Unit acetabular axis, pointing out of the cup.
  Eigen::Vector3d acetabular_axis = Eigen::Vector3d::UnitX();

  /// Alpha angle measured on the femur mesh (anatomy::measure_alpha_angle), per clock 12:00,
  /// 1:00, …, 11:00, and the maximum over a fine clock sweep.
  std::array<double, 12> alpha_by_clock_deg{};
  double alpha_max_deg = 0.0;
  double alpha_max_clock_h = 0.0;
  /// Lateral centre-edge angle measured on the pelvis mesh.
  double ce_angle_deg = 0.0;

  /// Cam lesion: angle from the neck axis where the lesion starts rising (the calibrated
  /// parameter) and its prominence.
  double cam_top_deg = 0.0;
  double cam_height_mm = 0.0;
  /// Rim coverage angle from the cup pole at the base, and the pincer over-coverage added.
  double rim_coverage_deg = 0.0;
  double pincer_extra_coverage_deg = 0.0;
  std::vector<CalibrationStep> cam_calibration;
  std::vector<CalibrationStep> rim_calibration;

  double femur_voxel_mm = 0.0;
  double pelvis_voxel_mm = 0.0;
};

struct HipPhantom {
  HipPhantomParameters parameters;
  mesh::TriangleMesh pelvis;
  mesh::TriangleMesh femur;
  /// Region of each triangle: an index into the *_region_names lists.
  std::vector<std::uint8_t> pelvis_regions;
  std::vector<std::uint8_t> femur_regions;
  anatomy::Landmarks landmarks;
  HipPhantomTruth truth;
  /// The implicit shapes the meshes were made from (negative inside, ≈ signed distance in mm),
  /// in the output frame (mirrored for a right hip): ground truth for tests and resection.
  std::function<double(const Eigen::Vector3d&)> pelvis_field;
  std::function<double(const Eigen::Vector3d&)> femur_field;
};

/// Region names, in index order (docs/phantom.md).
const std::vector<std::string>& pelvis_region_names();
const std::vector<std::string>& femur_region_names();

/// Which bones make_hip_phantom builds.
enum class PhantomBones {
  kBoth,
  /// The femur alone (registration studies need nothing else): the same femur, regions,
  /// landmarks and femoral truth, bit for bit, in about half the time. The pelvis mesh, its
  /// regions and field are empty, and its calibrated truth (CE angle, rim coverage) is 0.
  kFemurOnly,
};

/// Builds the phantom (validates the parameters first). Deterministic: the same parameters give
/// the same meshes, bit for bit, for any thread count.
HipPhantom make_hip_phantom(const HipPhantomParameters& parameters, PhantomBones bones = PhantomBones::kBoth);

/// Lateral centre-edge angle (Wiberg) measured on a pelvis mesh: in the coronal plane through
/// the hip centre (spanned by `superior` and `lateral`), the largest angle from superior towards
/// lateral whose ray from the centre still meets bone within 8 mm beyond the cup radius (the
/// lateral edge of the acetabular roof). Degrees.
double measure_ce_angle(const mesh::TriangleMesh& pelvis, const Eigen::Vector3d& hip_centre,
                        const Eigen::Vector3d& superior, const Eigen::Vector3d& lateral,
                        double cup_radius_mm);

/// Cheap low-resolution parameters for tests (both bones ≈ `facets` triangles).
HipPhantomParameters low_resolution(HipPhantomParameters parameters, std::size_t facets = 12000);

/// Mirror of a mesh through the plane x = 0, with the winding reversed so it stays outward.
mesh::TriangleMesh mirror_x(const mesh::TriangleMesh& mesh);

/// The "parameters" and "truth" of phantom.json (docs/phantom.md).
nlohmann::json describe_parameters(const HipPhantomParameters& parameters);
nlohmann::json describe_truth(const HipPhantom& phantom);

/// Writes the phantom into the existing directory `dir`, each file atomically: pelvis.stl,
/// femur.stl (binary STL), landmarks.mrk.json, landmarks.csv, pelvis_regions.csv,
/// femur_regions.csv (`triangle,region`, one row per triangle in STL order) and phantom.json
/// (schema orthosim.phantom.hip/1: parameters, truth, files). No timings or dates, so the same
/// parameters give byte-identical files.
void write_hip_phantom(const HipPhantom& phantom, const std::filesystem::path& dir);

}  // namespace orthosim::phantom
