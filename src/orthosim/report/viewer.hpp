#pragma once
// An interactive 3-D view (rotate: drag, zoom: wheel) for the self-contained HTML report: a
// small WebGL viewer of our own, data inlined as base64 typed arrays, no network needed.
#include <array>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "orthosim/mesh/triangle_mesh.hpp"

namespace orthosim::report {

struct ViewerMesh {
  std::string name;
  const mesh::TriangleMesh* mesh = nullptr;
  Eigen::Isometry3d scene_from_mesh = Eigen::Isometry3d::Identity();
  std::array<float, 4> rgba{0.9f, 0.85f, 0.75f, 1.0f};
  /// Per-vertex colours (e.g. a depth map), one per vertex of `mesh`; empty: `rgba` everywhere.
  /// The alpha of `rgba` and its swatch in the legend still apply.
  std::vector<std::array<float, 3>> vertex_rgb;
};

struct ViewerPoints {
  std::string name;
  std::vector<Eigen::Vector3d> points;  ///< scene coordinates
  std::array<float, 4> rgba{0.85f, 0.1f, 0.1f, 1.0f};
  float size_px = 6.0f;
};

/// Where the camera looks and how far it takes in: the joint, not the middle of a 445-mm femur.
struct ViewerFocus {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();  ///< scene coordinates
  double radius_mm = 80.0;
};

/// The viewer's shared JavaScript (include once per page, inside a <script> element).
const std::string& viewer_script();

/// A <figure> with a canvas `id` and the script call that draws the scene into it. After the
/// first frame the canvas gets data-status="drawn" and data-nonbg-pixels=<count of pixels that
/// differ from the background>, which the browser test reads.
/// `focus` (optional): the orbit centre and the initial view radius; by default the scene's
/// bounding box.
std::string viewer_figure(const std::string& id, const std::string& caption,
                          const std::vector<ViewerMesh>& meshes, const std::vector<ViewerPoints>& points,
                          const std::optional<ViewerFocus>& focus = std::nullopt);

/// Standard base64 of raw bytes.
std::string base64(const void* data, std::size_t size);

}  // namespace orthosim::report
