#pragma once
// Impingement detection between two posed meshes (§5.2). CONTRACT shared by the collision
// engine and its users (rom, resection): the engine may add fields and functions, but keeps
// these names and meanings. Queries follow FCL's shape: a request says what to compute, a result
// is filled, callers never pay for what they did not ask.
#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include <Eigen/Geometry>

#include "orthosim/mesh/triangle_mesh.hpp"

namespace orthosim::collision {

/// seed: the dissertation's narrow phase (pelvis vertices against femur triangles, Fig. 5-8).
/// exact: symmetric vertex tests plus triangle–triangle intersection (default).
enum class NarrowPhase { seed, exact };

struct CollisionRequest {
  NarrowPhase mode = NarrowPhase::exact;
  double touching_threshold_mm = 0.1;  ///< "touching" below this distance (§5.2)
  bool want_contacts = false;
  std::size_t max_contacts = 10000;
  bool want_distance = false;          ///< fill min_signed_distance_mm exactly
  bool stop_at_first = false;          ///< return at the first touching/penetrating pair
};

struct Contact {
  Eigen::Vector3d point_on_pelvis;  ///< in pelvis coordinates
  Eigen::Vector3d point_on_femur;   ///< in pelvis coordinates
  double signed_distance_mm = 0;    ///< negative: penetrating
  std::int32_t pelvis_triangle = -1;
  std::int32_t femur_triangle = -1;
};

struct CollisionStats {
  std::uint64_t node_pairs_tested = 0;
  std::uint64_t leaf_pairs = 0;
};

struct CollisionResult {
  bool impinging = false;    ///< touching || penetrating
  bool touching = false;
  bool penetrating = false;
  /// Minimum signed distance between the surfaces (mm) when want_distance; otherwise an upper
  /// bound good only up to the threshold (+inf when nothing is within it).
  double min_signed_distance_mm = 0;
  std::vector<Contact> contacts;
  CollisionStats stats;
};

/// One bone prepared for repeated queries: the mesh and its bounding-sphere hierarchy.
/// `rotation_centre` (in the body's own coordinates, e.g. the hip centre) lets the engine prune
/// with radial intervals when the relative motion is a rotation about that point.
class Body;

struct BodyOptions {
  double d0_mm = 10.0;                              ///< eq. 5-1 merging distance at level 0
  std::optional<Eigen::Vector3d> rotation_centre;  ///< enables radial-interval pruning
};

/// Builds a body; the mesh is copied so the body owns everything it needs.
std::shared_ptr<const Body> make_body(const mesh::TriangleMesh& mesh, const BodyOptions& options = {});

/// Collision query between the pelvis and the femur posed by `pelvis_from_femur`.
CollisionResult collide(const Body& pelvis, const Body& femur,
                        const Eigen::Isometry3d& pelvis_from_femur, const CollisionRequest& request);

}  // namespace orthosim::collision
