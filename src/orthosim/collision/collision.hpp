#pragma once
// Impingement detection between two posed meshes (§5.2). CONTRACT shared by the collision
// engine and its users (rom, resection): the engine may add fields and functions, but keeps
// these names and meanings. Queries follow FCL's shape: a request says what to compute, a result
// is filled, callers never pay for what they did not ask.
//
// Frames: every point in a result is in PELVIS coordinates; the femur is placed by
// `pelvis_from_femur` (mm). Signed distances are negative when the surfaces interpenetrate.
//
// Broad phase: simultaneous depth-first descent of both bounding-sphere hierarchies
// (spatial/sphere_tree.hpp, eq. 5-1), transforming only femur sphere centres (§5.4: the reason
// for spheres). Two prunes: sphere separation by more than the threshold, and — when both
// bodies were made with a `rotation_centre` — radial intervals about that centre farther apart
// than the threshold plus the pose's "slack" |pelvis_from_femur·c_femur − c_pelvis| (zero for a
// pure rotation about the joint centre; the prune stays exact for any pose, it just weakens as
// the slack grows). See docs/collision.md.
//
// Typical use: make each Body once (rotation_centre = HC in the pelvis, FHC in the femur); the
// ROM step search asks collide() with stop_at_first (≈ 10 µs near contact on 150k facets); the
// sub-degree refinement asks distance() with upper_bound_mm (a pose farther than the bound
// costs a few µs). want_distance without a bound is the expensive question on concentric joint
// surfaces (every head triangle is a near-tie), ≈ 50 ms there.
//
// Articular surfaces: a body may flag its triangles that belong to an articular surface
// (BodyOptions::articular_triangles: the femoral head on its sphere, the socket's articular
// surface inside the rim). When both bodies carry flags, every query ignores a triangle pair
// whose two triangles are both articular (CollisionRequest / DistanceRequest
// ::exclude_articular_pairs, on by default): segmentations without joint space, where head and
// socket overlap at every pose, then report only impingement. A pair of one articular and one
// non-articular triangle is kept (a cam entering the socket, the head against the rim's outer
// edge). A flagged body keeps a second hierarchy in which no node below the root mixes
// articular and non-articular triangles (Body::articular_tree()), and node pairs whose subtrees
// are both entirely articular are pruned without descending: a joint without joint space costs
// about what one with joint space costs. Without flags on either body, or with the switch off,
// queries use the ordinary hierarchy and every answer is the one of the unflagged bodies, bit
// for bit. See docs/collision.md.
#include <array>
#include <cstdint>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <vector>

#include <Eigen/Geometry>

#include "orthosim/mesh/triangle_mesh.hpp"
#include "orthosim/spatial/sphere_tree.hpp"

namespace orthosim::collision {

/// seed: the dissertation's narrow phase (pelvis vertices against femur triangles, Fig. 5-8).
/// exact: symmetric vertex tests plus triangle–triangle intersection (default); in practice the
/// full triangle–triangle distance (vertex–face and edge–edge), so that an edge crossing
/// between vertices is never missed.
enum class NarrowPhase { seed, exact };

/// Which hierarchy the broad phase descends when both nodes are internal.
/// pelvis_first: the dissertation's order (Fig. 5-6: the pelvic hierarchy is fully descended
/// before the femur's). larger_first (default): the node with the larger sphere, which visits
/// far fewer node pairs; both find the same leaf pairs.
enum class DescentOrder { larger_first, pelvis_first };

struct CollisionRequest {
  NarrowPhase mode = NarrowPhase::exact;
  double touching_threshold_mm = 0.1;  ///< "touching" below this distance (§5.2)
  bool want_contacts = false;
  std::size_t max_contacts = 10000;
  bool want_distance = false;          ///< fill min_signed_distance_mm exactly
  bool stop_at_first = false;          ///< return at the first touching/penetrating pair
  /// Fill `penetration` (depth and location of the deepest vertex inside the other bone).
  /// Implied by want_distance when the bones penetrate.
  bool want_penetration_depth = false;
  DescentOrder descent = DescentOrder::larger_first;
  bool use_radial_pruning = true;      ///< only effective when both bodies have a rotation_centre
  /// Exact mode: also prune node pairs whose spheres overlap but whose slabs
  /// (spatial::NodeCoin) keep the patches farther apart than the threshold. The answers are
  /// the same either way (such pairs hold no contact); off only to measure what it saves.
  bool use_slab_pruning = true;
  /// Ignore triangle pairs whose two triangles are both articular (see the top of this file):
  /// touching, penetrating, contacts, contact_count, min_signed_distance_mm and the penetration
  /// depth (penetration_depth()) see only the other pairs. Effective only when both bodies
  /// carry articular flags.
  bool exclude_articular_pairs = true;
};

struct Contact {
  Eigen::Vector3d point_on_pelvis;  ///< in pelvis coordinates
  Eigen::Vector3d point_on_femur;   ///< in pelvis coordinates
  /// Negative: penetrating. exact mode: the triangle pair's distance, 0 for crossing triangles
  /// (both points are then a common point). seed mode: the pelvis vertex's distance to the
  /// femur triangle, signed by the femur triangle's normal (Fig. 5-8B).
  double signed_distance_mm = 0;
  std::int32_t pelvis_triangle = -1;
  std::int32_t femur_triangle = -1;
};

struct CollisionStats {
  std::uint64_t node_pairs_tested = 0;
  std::uint64_t leaf_pairs = 0;
  std::uint64_t radial_prunes = 0;   ///< pairs rejected by the radial intervals
  std::uint64_t slab_prunes = 0;     ///< pairs whose spheres overlap but slabs do not (exact mode)
  std::uint64_t articular_prunes = 0;  ///< pairs whose subtrees are both entirely articular
};

/// The deepest vertex of one bone inside the other (signed distance to the other surface,
/// sign from angle-weighted pseudo-normals).
struct Penetration {
  double depth_mm = 0;               ///< ≥ 0; 0 when nothing penetrates
  Eigen::Vector3d point = Eigen::Vector3d::Zero();           ///< the deepest vertex (pelvis coords)
  Eigen::Vector3d surface_point = Eigen::Vector3d::Zero();   ///< its closest point on the other bone
  bool vertex_of_pelvis = true;      ///< whose vertex it is
  std::int32_t vertex = -1;          ///< its index in that bone's mesh
};

struct CollisionResult {
  bool impinging = false;    ///< touching || penetrating
  bool touching = false;     ///< closest distance below the threshold (also true when crossing)
  bool penetrating = false;  ///< exact: some triangles cross; seed: a pelvis vertex behind a femur triangle
  /// Minimum signed distance between the surfaces (mm) when want_distance; otherwise an upper
  /// bound good only up to the threshold (+inf when nothing is within it).
  /// When penetrating and depth is known: −penetration.depth_mm.
  double min_signed_distance_mm = 0;
  std::vector<Contact> contacts;     ///< at most max_contacts (when want_contacts)
  std::size_t contact_count = 0;     ///< all contacts found, also beyond max_contacts
  Penetration penetration;           ///< when want_penetration_depth (or want_distance)
  CollisionStats stats;
};

struct BodyOptions {
  double d0_mm = 10.0;                              ///< eq. 5-1 merging distance at level 0
  std::optional<Eigen::Vector3d> rotation_centre;  ///< enables radial-interval pruning
  std::size_t max_children = 8;                     ///< see SphereTreeOptions
  /// One flag per triangle of the mesh, nonzero where the triangle belongs to an articular
  /// surface; empty: none (the body then never excludes a pair). Any other size is an
  /// InputError. With flags (some set, some not) the body also builds a hierarchy whose root
  /// separates the articular triangles from the others (about twice the build time and tree
  /// memory of an unflagged body; the two are built in parallel), and stores per node of it
  /// whether every triangle below is articular (Body::articular_nodes()).
  std::vector<std::uint8_t> articular_triangles;
  /// With flags: also build the ordinary hierarchy, which queries keeping articular pairs
  /// descend, so that their answers are bit-identical to an unflagged body's. false: only the
  /// grouped one (half the build time and tree memory); such queries then descend it too and
  /// find the same contacts, distances and depths, but list contacts in another order, count
  /// other statistics and may resolve ties (which pair is "the closest") otherwise.
  bool keep_ungrouped_tree = true;
};

/// One bone prepared for repeated queries: the mesh and its bounding-sphere hierarchy.
/// `rotation_centre` (in the body's own coordinates, e.g. the hip centre) lets the engine prune
/// with radial intervals when the relative motion is a rotation about that point.
/// Thread-safe for concurrent queries.
class Body {
 public:
  Body(const mesh::TriangleMesh& mesh, const BodyOptions& options);
  const mesh::TriangleMesh& mesh() const { return mesh_; }
  const spatial::SphereTree& tree() const { return tree_; }
  const std::optional<Eigen::Vector3d>& rotation_centre() const { return options_.rotation_centre; }
  const BodyOptions& options() const { return options_; }

  /// True when the body was built with articular flags (BodyOptions::articular_triangles).
  bool has_articular_flags() const { return !articular_nodes_.empty(); }
  /// Whether triangle t is articular (false for every triangle of a body without flags).
  bool articular_triangle(std::size_t t) const {
    return has_articular_flags() && options_.articular_triangles[t] != 0;
  }
  /// The hierarchy that queries excluding articular pairs descend: its root joins a subtree of
  /// the articular triangles and one of the others, each built as the hierarchy of those
  /// triangles alone (spatial::SphereTreeOptions::groups). tree() itself when the body has no
  /// flags, when all its flags are equal (one group), or when only the grouped hierarchy was
  /// kept (BodyOptions::keep_ungrouped_tree = false; tree() is then the grouped one).
  const spatial::SphereTree& articular_tree() const { return grouped_tree_ ? *grouped_tree_ : tree_; }
  /// Per node of articular_tree(), same index: 1 when every triangle of the node's subtree is
  /// articular (a leaf: its triangle's flag), else 0. Empty without flags.
  const std::vector<std::uint8_t>& articular_nodes() const { return articular_nodes_; }

  /// Signed distance from `p` (body coordinates) to the surface, negative inside (angle-
  /// weighted pseudo-normals; meaningful for closed, outward-oriented meshes). Searches only
  /// within `max_distance`; returns +inf (and no point) beyond it.
  struct SignedDistance {
    double distance = std::numeric_limits<double>::infinity();
    Eigen::Vector3d closest = Eigen::Vector3d::Zero();
    std::int32_t triangle = -1;
  };
  SignedDistance signed_distance(const Eigen::Vector3d& p,
                                 double max_distance = std::numeric_limits<double>::infinity()) const;

  /// Vertex adjacency (CSR) over canonical vertices (exactly coincident vertices, as in an
  /// STL soup, are one), built on first use: by the first penetration-depth query (or
  /// signed_distance()) unless called before. Calling it once during set-up makes every later
  /// query free of one-off work (it is the only structure a query builds lazily).
  struct Topology {
    std::vector<std::uint32_t> canonical;       ///< representative of each mesh vertex
    std::vector<std::uint32_t> vertex_offsets;  ///< neighbours of v: [offsets[v], offsets[v+1])
    std::vector<std::uint32_t> vertex_neighbours;
    std::vector<Eigen::Vector3d> vertex_normals;        ///< angle-weighted, unit
    std::vector<std::array<std::int32_t, 3>> edge_neighbour;  ///< triangle across edge k (ab, bc, ca), -1 if none
    std::vector<Eigen::Vector3d> face_normals;          ///< unit
    /// Per canonical vertex (indexed like vertex_offsets): 1 when every triangle incident to it
    /// is articular. Empty for a body without articular flags.
    std::vector<std::uint8_t> vertex_articular;
  };
  const Topology& topology() const;

 private:
  mesh::TriangleMesh mesh_;
  BodyOptions options_;
  spatial::SphereTree tree_;
  std::optional<spatial::SphereTree> grouped_tree_;  // with flags of both kinds
  std::vector<std::uint8_t> articular_nodes_;
  mutable std::once_flag topology_once_;
  mutable std::unique_ptr<Topology> topology_;
};

/// Builds a body; the mesh is copied so the body owns everything it needs.
std::shared_ptr<const Body> make_body(const mesh::TriangleMesh& mesh, const BodyOptions& options = {});

struct BodyPair {
  std::shared_ptr<const Body> pelvis, femur;
};
/// Builds both bones at once, one per core (each build is itself deterministic, so the bodies
/// are the same as two make_body calls). An input error of either is rethrown, the pelvis's
/// first when both fail.
BodyPair make_bodies(const mesh::TriangleMesh& pelvis, const BodyOptions& pelvis_options,
                     const mesh::TriangleMesh& femur, const BodyOptions& femur_options);

/// Collision query between the pelvis and the femur posed by `pelvis_from_femur`.
CollisionResult collide(const Body& pelvis, const Body& femur,
                        const Eigen::Isometry3d& pelvis_from_femur, const CollisionRequest& request);

// ---- Minimum distance (for sub-degree refinement in ROM) ----

struct DistanceRequest {
  /// Only distances below this bound are searched (branch and bound starts with it): a pose
  /// known to be ≥ bound apart costs almost nothing. +inf: the true minimum.
  double upper_bound_mm = std::numeric_limits<double>::infinity();
  /// Pairs that cannot improve the best distance by more than this are skipped (0: exact).
  double absolute_tolerance_mm = 0;
  bool use_radial_pruning = true;
  /// Ignore triangle pairs whose two triangles are both articular (as in CollisionRequest);
  /// effective only when both bodies carry articular flags.
  bool exclude_articular_pairs = true;
};

struct DistanceResult {
  /// Minimum unsigned distance between the surfaces (0 when they cross); +inf when none is
  /// below upper_bound_mm.
  double distance_mm = std::numeric_limits<double>::infinity();
  bool intersecting = false;         ///< the surfaces cross (distance 0)
  Eigen::Vector3d point_on_pelvis = Eigen::Vector3d::Zero();  ///< pelvis coordinates
  Eigen::Vector3d point_on_femur = Eigen::Vector3d::Zero();   ///< pelvis coordinates
  std::int32_t pelvis_triangle = -1;
  std::int32_t femur_triangle = -1;
  CollisionStats stats;
};

/// Minimum distance between the surfaces, by simultaneous descent pruned with the best distance
/// so far (sphere and radial lower bounds). Exact up to absolute_tolerance_mm.
DistanceResult distance(const Body& pelvis, const Body& femur,
                        const Eigen::Isometry3d& pelvis_from_femur, const DistanceRequest& request = {});

/// Penetration depth of the posed bones: flood fill from the crossing triangles over the
/// vertices that lie inside the other bone; reports the deepest. `result` of a previous exact
/// collide() at the same pose supplies the crossing triangles (its contacts must have been
/// requested); without crossings the depth is 0.
///
/// With `exclude_articular_pairs` and flags on both bodies, the depth is the impingement's:
/// crossings of two articular triangles seed nothing, and a vertex inside the other bone is
/// neither reported nor flooded through when it is articular (every triangle around it is)
/// and its closest triangle on the other bone is articular too — the vertex–triangle pair
/// that measures its depth is then an articular pair. So the head's overlap with the socket
/// is not the depth, while the rim inside the neck, a cam inside the socket, or the head
/// inside the rim's non-articular edge are.
Penetration penetration_depth(const Body& pelvis, const Body& femur,
                              const Eigen::Isometry3d& pelvis_from_femur,
                              const std::vector<Contact>& crossing_contacts,
                              bool exclude_articular_pairs = true);

}  // namespace orthosim::collision
