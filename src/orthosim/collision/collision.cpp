// Impingement detection (§5.2): broad phase over two bounding-sphere hierarchies, narrow phase
// by the dissertation's vertex–triangle Voronoi test (seed) or triangle–triangle distance and
// intersection (exact); minimum distance by branch and bound; penetration depth by flood fill.
#include "orthosim/collision/collision.hpp"

#include <algorithm>
#include <cmath>
#include <exception>
#include <optional>
#include <string>
#include <unordered_set>

#include <tbb/parallel_invoke.h>

#include "orthosim/core/error.hpp"
#include "orthosim/geometry/closest_point_triangle.hpp"
#include "orthosim/geometry/triangle_triangle.hpp"

namespace orthosim::collision {

using spatial::SphereNode;
constexpr double kInf = std::numeric_limits<double>::infinity();

Body::Body(const mesh::TriangleMesh& mesh, const BodyOptions& options)
    : mesh_(mesh), options_(options) {
  spatial::SphereTreeOptions t;
  t.d0_mm = options.d0_mm;
  t.max_children = options.max_children;
  t.radial_centre = options.rotation_centre;
  const auto& flags = options_.articular_triangles;
  if (!flags.empty() && flags.size() != mesh_.triangle_count())
    throw InputError("collision body", "articular_triangles has " + std::to_string(flags.size()) +
                                           " flags for " + std::to_string(mesh_.triangle_count()) + " triangles");
  const bool mixed = !flags.empty() && std::any_of(flags.begin(), flags.end(), [](std::uint8_t x) { return x != 0; }) &&
                     std::any_of(flags.begin(), flags.end(), [](std::uint8_t x) { return x == 0; });
  if (!mixed) {
    tree_ = spatial::SphereTree::build(mesh_, t);
  } else if (!options_.keep_ungrouped_tree) {
    spatial::SphereTreeOptions g = t;
    g.groups = flags;
    tree_ = spatial::SphereTree::build(mesh_, g);
  } else {
    // The ordinary hierarchy (queries that keep articular pairs: answers bit-identical to an
    // unflagged body's) and the grouped one (queries that exclude them: in a hierarchy built
    // without the flags, nodes merge a thin wall's articular and outer surfaces a few
    // millimetres apart, so that hardly an inner node is entirely articular). Built at once;
    // errors are caught per task so that the one reported does not depend on scheduling.
    spatial::SphereTreeOptions g = t;
    g.groups = flags;
    std::exception_ptr plain_error, grouped_error;
    tbb::parallel_invoke(
        [&] {
          try {
            tree_ = spatial::SphereTree::build(mesh_, t);
          } catch (...) {
            plain_error = std::current_exception();
          }
        },
        [&] {
          try {
            grouped_tree_ = spatial::SphereTree::build(mesh_, g);
          } catch (...) {
            grouped_error = std::current_exception();
          }
        });
    if (plain_error) std::rethrow_exception(plain_error);
    if (grouped_error) std::rethrow_exception(grouped_error);
  }
  if (flags.empty()) return;
  // "Entirely articular" per node, bottom-up: children come after their parents in the flat
  // array, so a reverse pass sees every child before its parent.
  const auto& nodes = articular_tree().nodes();
  articular_nodes_.assign(nodes.size(), 0);
  for (std::size_t i = nodes.size(); i-- > 0;) {
    const SphereNode& nd = nodes[i];
    if (nd.is_leaf()) {
      articular_nodes_[i] = flags[nd.first] != 0 ? 1 : 0;
      continue;
    }
    std::uint8_t all = 1;
    for (std::uint32_t c = nd.first; c < nd.first + nd.count; ++c) all &= articular_nodes_[c];
    articular_nodes_[i] = all;
  }
}

std::shared_ptr<const Body> make_body(const mesh::TriangleMesh& mesh, const BodyOptions& options) {
  return std::make_shared<const Body>(mesh, options);
}

BodyPair make_bodies(const mesh::TriangleMesh& pelvis, const BodyOptions& pelvis_options,
                     const mesh::TriangleMesh& femur, const BodyOptions& femur_options) {
  BodyPair out;
  // Errors are caught per task, so which one is reported does not depend on scheduling.
  std::exception_ptr pelvis_error, femur_error;
  tbb::parallel_invoke(
      [&] {
        try {
          out.pelvis = make_body(pelvis, pelvis_options);
        } catch (...) {
          pelvis_error = std::current_exception();
        }
      },
      [&] {
        try {
          out.femur = make_body(femur, femur_options);
        } catch (...) {
          femur_error = std::current_exception();
        }
      });
  if (pelvis_error) std::rethrow_exception(pelvis_error);
  if (femur_error) std::rethrow_exception(femur_error);
  return out;
}

const Body::Topology& Body::topology() const {
  std::call_once(topology_once_, [this] {
    auto topo = std::make_unique<Topology>();
    const std::size_t nv = mesh_.vertex_count();
    const std::size_t nt = mesh_.triangle_count();
    topo->face_normals.resize(nt);
    topo->vertex_normals.assign(nv, Eigen::Vector3d::Zero());
    // Coincident vertices (an STL triangle soup) are one vertex for the topology.
    topo->canonical.resize(nv);
    {
      std::vector<std::uint32_t> order(nv);
      for (std::uint32_t v = 0; v < nv; ++v) order[v] = v;
      const auto& X = mesh_.vertices;
      auto less = [&](std::uint32_t a, std::uint32_t b) {
        if (X[a].x() != X[b].x()) return X[a].x() < X[b].x();
        if (X[a].y() != X[b].y()) return X[a].y() < X[b].y();
        if (X[a].z() != X[b].z()) return X[a].z() < X[b].z();
        return a < b;
      };
      std::sort(order.begin(), order.end(), less);
      for (std::size_t i = 0; i < nv; ++i)
        topo->canonical[order[i]] = (i > 0 && X[order[i]] == X[order[i - 1]]) ? topo->canonical[order[i - 1]] : order[i];
    }
    auto canon = [&](std::int32_t v) { return topo->canonical[static_cast<std::size_t>(v)]; };
    for (std::size_t t = 0; t < nt; ++t) {
      Eigen::Vector3d n = mesh_.scaled_normal(t);
      const double len = n.norm();
      topo->face_normals[t] = len > 0 ? Eigen::Vector3d(n / len) : Eigen::Vector3d::Zero();
      for (int k = 0; k < 3; ++k) {
        // Angle-weighted pseudo-normal (Bærentzen & Aanæs): sign-correct at vertices.
        const Eigen::Vector3d e1 = mesh_.corner(t, (k + 1) % 3) - mesh_.corner(t, k);
        const Eigen::Vector3d e2 = mesh_.corner(t, (k + 2) % 3) - mesh_.corner(t, k);
        const double l1 = e1.norm(), l2 = e2.norm();
        if (l1 > 0 && l2 > 0) {
          const double angle = std::acos(std::clamp(e1.dot(e2) / (l1 * l2), -1.0, 1.0));
          topo->vertex_normals[canon(mesh_.triangles[t][k])] += angle * topo->face_normals[t];
        }
      }
    }
    for (auto& n : topo->vertex_normals) {
      const double len = n.norm();
      if (len > 0) n /= len;
    }
    // Half-edges sorted by (min, max) vertex pair → neighbour across each edge.
    struct HalfEdge {
      std::uint64_t key;
      std::uint32_t tri;
      std::uint8_t edge;
    };
    std::vector<HalfEdge> he;
    he.reserve(3 * nt);
    for (std::size_t t = 0; t < nt; ++t)
      for (int k = 0; k < 3; ++k) {
        const auto a = canon(mesh_.triangles[t][k]);
        const auto b = canon(mesh_.triangles[t][(k + 1) % 3]);
        he.push_back({(std::uint64_t(std::min(a, b)) << 32) | std::max(a, b), static_cast<std::uint32_t>(t),
                      static_cast<std::uint8_t>(k)});
      }
    std::sort(he.begin(), he.end(), [](const HalfEdge& x, const HalfEdge& y) {
      return x.key < y.key || (x.key == y.key && x.tri < y.tri);
    });
    topo->edge_neighbour.assign(nt, {-1, -1, -1});
    std::vector<std::uint32_t> degree(nv, 0);
    for (std::size_t i = 0; i < he.size();) {
      std::size_t j = i;
      while (j < he.size() && he[j].key == he[i].key) ++j;
      if (j - i == 2) {  // manifold edge: link the two triangles
        topo->edge_neighbour[he[i].tri][he[i].edge] = static_cast<std::int32_t>(he[i + 1].tri);
        topo->edge_neighbour[he[i + 1].tri][he[i + 1].edge] = static_cast<std::int32_t>(he[i].tri);
      }
      ++degree[he[i].key >> 32];
      ++degree[he[i].key & 0xFFFFFFFFu];
      i = j;
    }
    topo->vertex_offsets.assign(nv + 1, 0);
    for (std::size_t v = 0; v < nv; ++v) topo->vertex_offsets[v + 1] = topo->vertex_offsets[v] + degree[v];
    topo->vertex_neighbours.resize(topo->vertex_offsets[nv]);
    std::vector<std::uint32_t> fill(topo->vertex_offsets.begin(), topo->vertex_offsets.end() - 1);
    for (std::size_t i = 0; i < he.size();) {
      std::size_t j = i;
      while (j < he.size() && he[j].key == he[i].key) ++j;
      const auto a = static_cast<std::uint32_t>(he[i].key >> 32);
      const auto b = static_cast<std::uint32_t>(he[i].key & 0xFFFFFFFFu);
      topo->vertex_neighbours[fill[a]++] = b;
      topo->vertex_neighbours[fill[b]++] = a;
      i = j;
    }
    if (!articular_nodes_.empty()) {
      // A canonical vertex is articular when every triangle around it is (all its coincident
      // copies included): a vertex on the border of an articular surface is not.
      topo->vertex_articular.assign(nv, 1);
      for (std::size_t t = 0; t < nt; ++t)
        if (options_.articular_triangles[t] == 0)
          for (int k = 0; k < 3; ++k) topo->vertex_articular[canon(mesh_.triangles[t][k])] = 0;
    }
    topology_ = std::move(topo);
  });
  return *topology_;
}

Body::SignedDistance Body::signed_distance(const Eigen::Vector3d& p, double max_distance) const {
  SignedDistance out;
  const auto nearest = spatial::nearest_triangle(tree_, mesh_, p, max_distance);
  if (nearest.triangle < 0) return out;
  const Topology& topo = topology();
  const auto t = static_cast<std::size_t>(nearest.triangle);
  using geometry::TriangleFeature;
  Eigen::Vector3d n;
  auto vertex_normal = [&](int k) {
    return topo.vertex_normals[topo.canonical[static_cast<std::size_t>(mesh_.triangles[t][k])]];
  };
  auto edge_normal = [&](int k) {  // edge k joins corners k and k+1
    Eigen::Vector3d e = topo.face_normals[t];
    const std::int32_t other = topo.edge_neighbour[t][k];
    if (other >= 0) e += topo.face_normals[static_cast<std::size_t>(other)];
    return e;
  };
  switch (nearest.closest.feature) {
    case TriangleFeature::V1: n = vertex_normal(0); break;
    case TriangleFeature::V2: n = vertex_normal(1); break;
    case TriangleFeature::V3: n = vertex_normal(2); break;
    case TriangleFeature::E12: n = edge_normal(0); break;
    case TriangleFeature::E23: n = edge_normal(1); break;
    case TriangleFeature::E13: n = edge_normal(2); break;
    default: n = topo.face_normals[t]; break;
  }
  out.triangle = nearest.triangle;
  out.closest = nearest.closest.point;
  out.distance = (p - out.closest).dot(n) < 0 ? -nearest.distance : nearest.distance;
  return out;
}

namespace {

struct Pose {
  Eigen::Matrix3d R;
  Eigen::Vector3d t;
  // Inline and flattened: the descent transforms a sphere centre per node pair, and GCC would
  // otherwise call Eigen's assignment loop out of line (see PairTest).
  __attribute__((always_inline, flatten)) Eigen::Vector3d apply(const Eigen::Vector3d& p) const { return R * p + t; }
};

/// The radial slack |pelvis_from_femur·c_f − c_p| (see collision.hpp), or −1 when radial
/// pruning does not apply.
double radial_slack(const Body& pelvis, const Body& femur, const Eigen::Isometry3d& pose, bool wanted) {
  if (!wanted || !pelvis.rotation_centre() || !femur.rotation_centre()) return -1;
  return (pose * *femur.rotation_centre() - *pelvis.rotation_centre()).norm();
}

/// The per-node "entirely articular" bits of both bodies when pairs of articular triangles are
/// to be ignored (the switch is on and both bodies carry flags); otherwise inactive, and the
/// queries take exactly the path they take without flags. A leaf's bit is its triangle's flag,
/// so pruning every node pair whose two bits are set removes exactly the articular triangle
/// pairs, and removes them without descending.
struct ArticularMask {
  const std::uint8_t* pelvis = nullptr;
  const std::uint8_t* femur = nullptr;
  bool active() const { return pelvis != nullptr; }
  bool both(std::uint32_t p, std::uint32_t f) const { return (pelvis[p] & femur[f]) != 0; }
};

ArticularMask articular_mask(const Body& pelvis, const Body& femur, bool wanted) {
  if (!wanted || !pelvis.has_articular_flags() || !femur.has_articular_flags()) return {};
  return {pelvis.articular_nodes().data(), femur.articular_nodes().data()};
}

/// Broad-phase pair test: may the subtrees come within `margin`? (sphere, then radial).
struct PairTest {
  const std::vector<SphereNode>& pn;
  const std::vector<SphereNode>& fn;
  const Pose& pose;
  double slack;  // < 0: no radial prune
  CollisionStats& stats;

  /// Lower bound of the distance between the subtrees (−inf-ish when they overlap).
  double lower_bound(std::uint32_t p, std::uint32_t f) const {
    const SphereNode& a = pn[p];
    const SphereNode& b = fn[f];
    const Eigen::Vector3d cf = pose.apply(b.centre_d());
    const double d = (a.centre_d() - cf).norm() - a.radius - b.radius;
    if (slack < 0) return d;
    const double radial = std::max(double(a.r_min) - double(b.r_max), double(b.r_min) - double(a.r_max)) - slack;
    return std::max(d, radial);
  }

  /// The radial-interval prune: the nodes' distance intervals from the rotation centres are
  /// farther apart than `margin` plus the slack (counted in radial_prunes).
  bool radially_apart(const SphereNode& a, const SphereNode& b, double margin) const {
    if (slack < 0) return false;
    const double limit = margin + slack;
    if (double(a.r_min) - double(b.r_max) > limit || double(b.r_min) - double(a.r_max) > limit) {
      ++stats.radial_prunes;
      return true;
    }
    return false;
  }

  bool may_touch(std::uint32_t p, std::uint32_t f, double margin) const {
    ++stats.node_pairs_tested;
    const SphereNode& a = pn[p];
    const SphereNode& b = fn[f];
    if (radially_apart(a, b, margin)) return false;
    const Eigen::Vector3d cf = pose.apply(b.centre_d());
    const double rs = double(a.radius) + double(b.radius) + margin;
    return (a.centre_d() - cf).squaredNorm() <= rs * rs;
  }
};

/// One side of a broad-phase pair in the pelvis frame: the node's centre, radius and slab
/// (spatial::NodeCoin; a ball when its normal is 0).
struct SlabSide {
  Eigen::Vector3d centre;
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();  ///< |normal| < 1; 0 for a ball
  double radius = 0;
  double thickness = 0;
  bool ball = true;
};

SlabSide slab_side(const spatial::SphereTree& tree, std::uint32_t i, const Eigen::Vector3d& centre,
                   const Eigen::Matrix3d* rotation) {
  const SphereNode& nd = tree.nodes()[i];
  SlabSide s;
  s.centre = centre;
  s.radius = nd.radius;
  s.thickness = nd.radius;
  const spatial::NodeCoin& c = tree.coin(i);
  if (c.normal[0] == 0 && c.normal[1] == 0 && c.normal[2] == 0) return s;
  const Eigen::Vector3d n = spatial::SphereTree::coin_normal(c);
  s.normal = rotation ? Eigen::Vector3d(*rotation * n) : n;
  s.thickness = spatial::SphereTree::coin_thickness(c, nd);
  s.ball = false;
  return s;
}

/// True when the slabs of two nodes whose spheres overlap still keep their patches more than
/// `margin` apart. Along A's normal n (|n| ≤ 1, so |n·(x − y)| ≤ |x − y|), patch A lies within
/// t_a of its centre and patch B within t_b·|n·m| + r_b·|n × m| of its own (m = B's normal,
/// |m| ≥ 1 − 3e-4: the factor 1.001 covers dividing by it); so the patches are farther apart
/// than `margin` when the centres' separation along n exceeds t_a plus that. The same along
/// m. A ball has n = 0: it spans its radius along the other's normal. cos and sin come from
/// products, not from sqrt(1 − cos²), whose rounding would grow as a square root near cos = 1;
/// the sine enters squared, so no square root is taken at all.
bool slabs_apart(const SlabSide& a, const SlabSide& b, double margin) {
  const Eigen::Vector3d gap = b.centre - a.centre;
  const double cosine = std::abs(a.normal.dot(b.normal));
  const double sine2 = a.ball || b.ball ? 1.0 : a.normal.cross(b.normal).squaredNorm();
  const double limit = margin + 1e-9 * (a.radius + b.radius + margin);
  // along n: |n·gap| − t_a − 1.001·t_b·cos − limit > 1.001·r_b·sin
  auto beyond = [&](const SlabSide& own, const SlabSide& other) {
    if (own.ball) return false;
    const double room = std::abs(own.normal.dot(gap)) - own.thickness - 1.001 * other.thickness * cosine - limit;
    const double reach = 1.001 * other.radius;
    return room > 0 && room * room > reach * reach * sine2;
  };
  return beyond(a, b) || beyond(b, a);
}

/// True when the plane of one triangle separates it from the other by at least `margin`: then
/// their distance is ≥ margin (the far triangle lies wholly beyond a parallel plane). Six dot
/// products that spare most leaf pairs the full triangle–triangle distance.
__attribute__((always_inline)) inline bool separated_by_a_plane(const Eigen::Vector3d& a0, const Eigen::Vector3d& a1, const Eigen::Vector3d& a2,
                          const Eigen::Vector3d& b0, const Eigen::Vector3d& b1, const Eigen::Vector3d& b2,
                          double margin) {
  auto beyond = [margin](const Eigen::Vector3d& p0, const Eigen::Vector3d& p1, const Eigen::Vector3d& p2,
                         const Eigen::Vector3d& q0, const Eigen::Vector3d& q1,
                         const Eigen::Vector3d& q2) __attribute__((always_inline)) {
    const Eigen::Vector3d n = (p1 - p0).cross(p2 - p0);
    const double m = margin * n.norm();
    if (!(m > 0) && margin > 0) return false;  // degenerate triangle: no plane
    const double s0 = n.dot(q0 - p0), s1 = n.dot(q1 - p0), s2 = n.dot(q2 - p0);
    return (s0 >= m && s1 >= m && s2 >= m) || (s0 <= -m && s1 <= -m && s2 <= -m);
  };
  return beyond(a0, a1, a2, b0, b1, b2) || beyond(b0, b1, b2, a0, a1, a2);
}

bool descend_pelvis(const SphereNode& a, const SphereNode& b, DescentOrder order) {
  if (a.is_leaf()) return false;
  if (b.is_leaf()) return true;
  return order == DescentOrder::pelvis_first || a.radius >= b.radius;
}

struct CrossingPair {
  std::int32_t pelvis_triangle;
  std::int32_t femur_triangle;
};

/// `pairs` must hold no articular pair when `exclude_articular` is on (collide() never records
/// one; penetration_depth() filters them).
Penetration flood_penetration(const Body& pelvis, const Body& femur, const Eigen::Isometry3d& pelvis_from_femur,
                              const std::vector<CrossingPair>& pairs, bool exclude_articular) {
  Penetration best;
  if (pairs.empty()) return best;
  const Eigen::Isometry3d femur_from_pelvis = pelvis_from_femur.inverse();
  const bool articular = exclude_articular && pelvis.has_articular_flags() && femur.has_articular_flags();
  // One side at a time: vertices of `own` inside `other`, reached from the crossing triangles.
  auto side = [&](const Body& own, const Body& other, bool own_is_pelvis) {
    const auto& topo = own.topology();
    std::vector<char> seen(own.mesh().vertex_count(), 0);
    std::vector<std::uint32_t> queue;
    for (const auto& pr : pairs) {
      const auto t = static_cast<std::size_t>(own_is_pelvis ? pr.pelvis_triangle : pr.femur_triangle);
      for (int k = 0; k < 3; ++k) {
        const auto v = topo.canonical[static_cast<std::size_t>(own.mesh().triangles[t][k])];
        if (!seen[v]) seen[v] = 1, queue.push_back(v);
      }
    }
    for (std::size_t q = 0; q < queue.size(); ++q) {
      const std::uint32_t v = queue[q];
      const Eigen::Vector3d& x = own.mesh().vertices[v];
      // x in the other body's frame.
      const Eigen::Vector3d y = own_is_pelvis ? Eigen::Vector3d(femur_from_pelvis * x) : Eigen::Vector3d(pelvis_from_femur * x);
      const auto sd = other.signed_distance(y);
      if (!(sd.distance < 0)) continue;
      // An articular vertex whose depth is measured to an articular triangle: its
      // vertex–triangle pair is articular (the head's overlap with the socket). Neither
      // reported nor flooded through, so the fill stays in the impingement.
      if (articular && topo.vertex_articular[v] != 0 && other.articular_triangle(static_cast<std::size_t>(sd.triangle)))
        continue;
      if (-sd.distance > best.depth_mm) {
        best.depth_mm = -sd.distance;
        best.vertex_of_pelvis = own_is_pelvis;
        best.vertex = static_cast<std::int32_t>(v);
        best.point = own_is_pelvis ? x : Eigen::Vector3d(pelvis_from_femur * x);
        best.surface_point = own_is_pelvis ? Eigen::Vector3d(pelvis_from_femur * sd.closest) : sd.closest;
      }
      for (std::uint32_t i = topo.vertex_offsets[v]; i < topo.vertex_offsets[v + 1]; ++i) {
        const std::uint32_t w = topo.vertex_neighbours[i];
        if (!seen[w]) seen[w] = 1, queue.push_back(w);
      }
    }
  };
  side(pelvis, femur, true);
  side(femur, pelvis, false);
  return best;
}

/// A pelvis vertex's reading against one femur triangle (seed mode, Fig. 5-8), kept until the
/// descent ends: the vertex's verdict comes from its closest femur triangle.
struct SeedRecord {
  std::int32_t vertex, pelvis_triangle, femur_triangle;
  double distance;
  bool behind, face;
  Eigen::Vector3d on_femur;
};

/// One collide() query, compiled twice: kExcluding = false is the query of unflagged bodies, with
/// not an instruction more in its descent; kExcluding = true descends the grouped hierarchies and
/// prunes pairs of entirely articular subtrees. Stages: descend() (broad phase, Fig. 5-6) calls
/// narrow() per leaf pair; seed mode then decides per vertex (seed_verdicts()); finish() adds the
/// penetration depth and the distance when asked.
template <bool kExcluding>
class CollideQuery {
 public:
  CollideQuery(const Body& pelvis, const Body& femur, const Eigen::Isometry3d& pelvis_from_femur,
               const CollisionRequest& request, const ArticularMask& art)
      : pelvis_(pelvis),
        femur_(femur),
        pelvis_from_femur_(pelvis_from_femur),
        request_(request),
        art_(art),
        thr_(request.touching_threshold_mm),
        pose_{pelvis_from_femur.linear(), pelvis_from_femur.translation()},
        ptree_(kExcluding ? pelvis.articular_tree() : pelvis.tree()),
        ftree_(kExcluding ? femur.articular_tree() : femur.tree()),
        pn_(ptree_.nodes()),
        fn_(ftree_.nodes()),
        test_{pn_, fn_, pose_, radial_slack(pelvis, femur, pelvis_from_femur, request.use_radial_pruning), result_.stats},
        exact_(request.mode == NarrowPhase::exact),
        // Seed mode keeps the dissertation's sphere-only broad phase: its per-vertex verdicts
        // come from the leaf pairs the spheres let through, so pruning more would change its
        // answers. Exact mode only loses pairs farther apart than the threshold, which its narrow
        // phase rejects anyway (separated_by_a_plane): the same contacts, fewer pairs.
        slabs_(exact_ && request.use_slab_pruning),
        need_crossings_(exact_ && (request.want_penetration_depth || request.want_distance)) {
    result_.min_signed_distance_mm = kInf;
  }

  CollisionResult run() {
    const bool stopped = descend();
    if (!exact_) seed_verdicts();
    result_.impinging = result_.touching || result_.penetrating;
    finish(stopped);
    return std::move(result_);
  }

 private:
  // The stages of the descent are forced inline: as lambdas of one function they were, and the
  // query runs at the speed of its inner loops (bench_collision).
  __attribute__((always_inline)) void add_contact(const Eigen::Vector3d& on_p, const Eigen::Vector3d& on_f, double sd, std::int32_t pt,
                   std::int32_t ft) {
    ++result_.contact_count;
    if (request_.want_contacts && result_.contacts.size() < request_.max_contacts)
      result_.contacts.push_back({on_p, on_f, sd, pt, ft});
  }

  /// The narrow phase of one leaf pair; true when the query may stop.
  __attribute__((always_inline)) bool narrow(std::uint32_t pt_u, std::uint32_t ft_u) {
    ++result_.stats.leaf_pairs;
    const auto pt = static_cast<std::size_t>(pt_u);
    const auto ft = static_cast<std::size_t>(ft_u);
    const auto& pm = pelvis_.mesh();
    const auto& fm = femur_.mesh();
    const Eigen::Vector3d& a0 = pm.corner(pt, 0);
    const Eigen::Vector3d& a1 = pm.corner(pt, 1);
    const Eigen::Vector3d& a2 = pm.corner(pt, 2);
    const Eigen::Vector3d b0 = pose_.apply(fm.corner(ft, 0));
    const Eigen::Vector3d b1 = pose_.apply(fm.corner(ft, 1));
    const Eigen::Vector3d b2 = pose_.apply(fm.corner(ft, 2));
    const bool hit = exact_ ? narrow_exact(pt, ft, a0, a1, a2, b0, b1, b2) : narrow_seed(pt, ft, a0, a1, a2, b0, b1, b2);
    return hit && request_.stop_at_first;
  }

  /// Triangle–triangle distance and intersection; true on a contact.
  __attribute__((always_inline)) bool narrow_exact(std::size_t pt, std::size_t ft, const Eigen::Vector3d& a0, const Eigen::Vector3d& a1,
                    const Eigen::Vector3d& a2, const Eigen::Vector3d& b0, const Eigen::Vector3d& b1,
                    const Eigen::Vector3d& b2) {
    if (thr_ > 0 && separated_by_a_plane(a0, a1, a2, b0, b1, b2, thr_)) return false;
    const auto td = geometry::triangle_distance(a0, a1, a2, b0, b1, b2);
    const auto p = static_cast<std::int32_t>(pt), f = static_cast<std::int32_t>(ft);
    if (td.intersecting) {
      result_.penetrating = result_.touching = true;
      if (need_crossings_) crossings_.push_back({p, f});
      add_contact(td.on_first, td.on_second, 0.0, p, f);
      result_.min_signed_distance_mm = std::min(result_.min_signed_distance_mm, 0.0);
      return true;
    }
    if (td.distance < thr_) {
      result_.touching = true;
      add_contact(td.on_first, td.on_second, td.distance, p, f);
      result_.min_signed_distance_mm = std::min(result_.min_signed_distance_mm, td.distance);
      return true;
    }
    return false;
  }

  /// Fig. 5-8: each pelvis vertex against the femur triangle by Voronoi regions. The verdict per
  /// vertex is taken after the descent, from its closest femur triangle among all it was tested
  /// against ("continuously updating the closest distance", §5.2). True when touching is certain.
  __attribute__((always_inline)) bool narrow_seed(std::size_t pt, std::size_t ft, const Eigen::Vector3d& a0, const Eigen::Vector3d& a1,
                   const Eigen::Vector3d& a2, const Eigen::Vector3d& b0, const Eigen::Vector3d& b1,
                   const Eigen::Vector3d& b2) {
    const Eigen::Vector3d n = (b1 - b0).cross(b2 - b0);
    const std::array<const Eigen::Vector3d*, 3> pv{&a0, &a1, &a2};
    bool hit = false;
    for (int k = 0; k < 3; ++k) {
      const auto cp = geometry::closest_point_on_triangle(*pv[k], b0, b1, b2);
      const double d = std::sqrt(cp.squared_distance);
      seed_records_.push_back({pelvis_.mesh().triangles[pt][k], static_cast<std::int32_t>(pt),
                               static_cast<std::int32_t>(ft), d, (*pv[k] - cp.point).dot(n) < 0,
                               cp.feature == geometry::TriangleFeature::F, cp.point});
      if (d < thr_) hit = true;  // the vertex's closest distance is at most d: touching is certain
    }
    return hit;
  }

  /// Depth-first descent of both hierarchies (Fig. 5-6); true when a contact stopped it.
  bool descend() {
    stack_.reserve(256);
    if (kExcluding && art_.both(0, 0)) {
      ++result_.stats.node_pairs_tested;
      ++result_.stats.articular_prunes;
    } else if (test_.may_touch(0, 0, thr_)) {
      stack_.emplace_back(0u, 0u);
    }
    while (!stack_.empty()) {
      const auto [p, f] = stack_.back();
      stack_.pop_back();
      const SphereNode& a = pn_[p];
      const SphereNode& b = fn_[f];
      if (a.is_leaf() && b.is_leaf()) {
        if (narrow(a.first, b.first)) return true;
        continue;
      }
      if (descend_pelvis(a, b, request_.descent)) push_pelvis_children(p, f);
      else push_femur_children(p, f);
    }
    return false;
  }

  // Children pushed in reverse so that they are visited in order (depth first, Fig. 5-6). The
  // node that stays is transformed once for all the other's children; the slabs are read only
  // for children whose spheres already overlap it.
  __attribute__((always_inline)) void push_pelvis_children(std::uint32_t p, std::uint32_t f) {
    const double thr = thr_;  // in a register across the pushes (which may allocate)
    const SphereNode& a = pn_[p];
    const SphereNode& b = fn_[f];
    const Eigen::Vector3d cf = pose_.apply(b.centre_d());
    std::optional<SlabSide> femur_side;
    // Only a node that is itself entirely articular can be pruned against articular children.
    [[maybe_unused]] const bool stays_articular = kExcluding && art_.femur[f] != 0;
    for (std::uint32_t c = a.first + a.count; c-- > a.first;) {
      ++result_.stats.node_pairs_tested;
      if constexpr (kExcluding) {
        if (stays_articular && art_.pelvis[c] != 0) {
          ++result_.stats.articular_prunes;
          continue;
        }
      }
      const SphereNode& ac = pn_[c];
      if (test_.radially_apart(ac, b, thr)) continue;
      const double rs = double(ac.radius) + double(b.radius) + thr;
      if ((ac.centre_d() - cf).squaredNorm() > rs * rs) continue;
      if (slabs_ && !(ac.is_leaf() && b.is_leaf())) {
        if (!femur_side) femur_side = slab_side(ftree_, f, cf, &pose_.R);
        if (slabs_apart(slab_side(ptree_, c, ac.centre_d(), nullptr), *femur_side, thr)) {
          ++result_.stats.slab_prunes;
          continue;
        }
      }
      stack_.emplace_back(c, f);
    }
  }

  __attribute__((always_inline)) void push_femur_children(std::uint32_t p, std::uint32_t f) {
    const double thr = thr_;  // in a register across the pushes (which may allocate)
    const SphereNode& a = pn_[p];
    const SphereNode& b = fn_[f];
    const Eigen::Vector3d ca = a.centre_d();
    std::optional<SlabSide> pelvis_side;
    [[maybe_unused]] const bool stays_articular = kExcluding && art_.pelvis[p] != 0;
    for (std::uint32_t c = b.first + b.count; c-- > b.first;) {
      ++result_.stats.node_pairs_tested;
      if constexpr (kExcluding) {
        if (stays_articular && art_.femur[c] != 0) {
          ++result_.stats.articular_prunes;
          continue;
        }
      }
      const SphereNode& bc = fn_[c];
      if (test_.radially_apart(a, bc, thr)) continue;
      const Eigen::Vector3d cf = pose_.apply(bc.centre_d());
      const double rs = double(a.radius) + double(bc.radius) + thr;
      if ((ca - cf).squaredNorm() > rs * rs) continue;
      if (slabs_ && !(a.is_leaf() && bc.is_leaf())) {
        if (!pelvis_side) pelvis_side = slab_side(ptree_, p, ca, nullptr);
        if (slabs_apart(*pelvis_side, slab_side(ftree_, c, cf, &pose_.R), thr)) {
          ++result_.stats.slab_prunes;
          continue;
        }
      }
      stack_.emplace_back(p, c);
    }
  }

  /// Seed mode: per pelvis vertex, its closest tested femur triangle decides (ties: lower
  /// triangle id).
  void seed_verdicts() {
    const auto& pm = pelvis_.mesh();
    std::sort(seed_records_.begin(), seed_records_.end(), [](const SeedRecord& x, const SeedRecord& y) {
      if (x.vertex != y.vertex) return x.vertex < y.vertex;
      if (x.distance != y.distance) return x.distance < y.distance;
      return x.femur_triangle < y.femur_triangle;
    });
    for (std::size_t i = 0; i < seed_records_.size(); ++i) {
      if (i > 0 && seed_records_[i].vertex == seed_records_[i - 1].vertex) continue;
      const SeedRecord& r = seed_records_[i];
      const bool touching = r.distance < thr_;
      // Fig. 5-8B: behind the femur triangle → penetrating. Beyond the threshold only when the
      // vertex projects onto the face itself (a reading behind an edge or corner far from the
      // surface is the artefact of a neighbouring triangle's plane).
      const bool penetrating = r.behind && (touching || r.face);
      if (!touching && !penetrating) continue;
      const double sd = r.behind ? -r.distance : r.distance;
      result_.touching |= touching;
      if (penetrating) {
        result_.penetrating = true;
        if (r.distance > result_.penetration.depth_mm) {
          result_.penetration.depth_mm = r.distance;
          result_.penetration.point = pm.vertices[static_cast<std::size_t>(r.vertex)];
          result_.penetration.surface_point = r.on_femur;
          result_.penetration.vertex_of_pelvis = true;
          result_.penetration.vertex = r.vertex;
        }
      }
      add_contact(pm.vertices[static_cast<std::size_t>(r.vertex)], r.on_femur, sd, r.pelvis_triangle, r.femur_triangle);
      result_.min_signed_distance_mm = std::min(result_.min_signed_distance_mm, sd);
    }
  }

  /// The penetration depth (flood fill from the crossing pairs) and the distance, when asked.
  void finish(bool stopped) {
    CollisionResult& result = result_;
    if (exact_ && result.penetrating && (request_.want_penetration_depth || request_.want_distance) && !stopped) {
      result.penetration =
          flood_penetration(pelvis_, femur_, pelvis_from_femur_, crossings_, request_.exclude_articular_pairs);
      result.min_signed_distance_mm = -result.penetration.depth_mm;
    } else if (!exact_ && result.penetrating) {
      result.min_signed_distance_mm = -result.penetration.depth_mm;
    }
    if (!request_.want_distance || result.penetrating) return;
    DistanceRequest dr;
    dr.use_radial_pruning = request_.use_radial_pruning;
    dr.exclude_articular_pairs = request_.exclude_articular_pairs;
    const auto d = distance(pelvis_, femur_, pelvis_from_femur_, dr);
    result.min_signed_distance_mm = d.distance_mm;
    result.stats.node_pairs_tested += d.stats.node_pairs_tested;
    result.stats.leaf_pairs += d.stats.leaf_pairs;
    result.stats.radial_prunes += d.stats.radial_prunes;
    result.stats.slab_prunes += d.stats.slab_prunes;
    result.stats.articular_prunes += d.stats.articular_prunes;
  }

  const Body& pelvis_;
  const Body& femur_;
  const Eigen::Isometry3d& pelvis_from_femur_;
  const CollisionRequest& request_;
  const ArticularMask& art_;
  const double thr_;
  const Pose pose_;
  const spatial::SphereTree& ptree_;
  const spatial::SphereTree& ftree_;
  const std::vector<SphereNode>& pn_;
  const std::vector<SphereNode>& fn_;
  CollisionResult result_;  // before test_, which holds a reference to its stats
  PairTest test_;
  const bool exact_;
  const bool slabs_;
  const bool need_crossings_;
  std::vector<CrossingPair> crossings_;
  std::vector<SeedRecord> seed_records_;
  std::vector<std::pair<std::uint32_t, std::uint32_t>> stack_;
};

}  // namespace

CollisionResult collide(const Body& pelvis, const Body& femur, const Eigen::Isometry3d& pelvis_from_femur,
                        const CollisionRequest& request) {
  const ArticularMask art = articular_mask(pelvis, femur, request.exclude_articular_pairs);
  return art.active() ? CollideQuery<true>(pelvis, femur, pelvis_from_femur, request, art).run()
                      : CollideQuery<false>(pelvis, femur, pelvis_from_femur, request, art).run();
}

namespace {

/// distance(), compiled twice like CollideQuery.
template <bool kExcluding>
__attribute__((flatten)) DistanceResult distance_impl(const Body& pelvis, const Body& femur, const Eigen::Isometry3d& pelvis_from_femur,
                             const DistanceRequest& request, const ArticularMask& art) {
  DistanceResult out;
  const Pose pose{pelvis_from_femur.linear(), pelvis_from_femur.translation()};
  const auto& pn = (kExcluding ? pelvis.articular_tree() : pelvis.tree()).nodes();
  const auto& fn = (kExcluding ? femur.articular_tree() : femur.tree()).nodes();
  const double slack = radial_slack(pelvis, femur, pelvis_from_femur, request.use_radial_pruning);
  PairTest test{pn, fn, pose, slack, out.stats};
  const auto& pm = pelvis.mesh();
  const auto& fm = femur.mesh();
  const double tol = std::max(0.0, request.absolute_tolerance_mm);
  double best = request.upper_bound_mm;

  struct Item {
    std::uint32_t p, f;
    double lb;
    bool operator<(const Item& o) const { return lb > o.lb; }  // min-heap on the bound
  };
  // Best first: the pair with the smallest lower bound is expanded next, so the search ends
  // as soon as no pending pair can beat the best distance found (within the tolerance).
  std::vector<Item> heap;
  heap.reserve(1024);
  ++out.stats.node_pairs_tested;
  if (kExcluding && art.both(0, 0)) {
    ++out.stats.articular_prunes;
    return out;
  }
  heap.push_back({0, 0, test.lower_bound(0, 0)});
  auto push = [&](std::uint32_t p, std::uint32_t f) {
    ++out.stats.node_pairs_tested;
    if constexpr (kExcluding) {
      if (art.both(p, f)) {
        ++out.stats.articular_prunes;
        return;
      }
    }
    const double lb = test.lower_bound(p, f);
    if (lb < best - tol) {
      heap.push_back({p, f, lb});
      std::push_heap(heap.begin(), heap.end());
    }
  };
  while (!heap.empty()) {
    std::pop_heap(heap.begin(), heap.end());
    const Item it = heap.back();
    heap.pop_back();
    if (it.lb >= best - tol) break;
    const SphereNode& a = pn[it.p];
    const SphereNode& b = fn[it.f];
    if (a.is_leaf() && b.is_leaf()) {
      ++out.stats.leaf_pairs;
      const auto pt = static_cast<std::size_t>(a.first);
      const auto ft = static_cast<std::size_t>(b.first);
      const Eigen::Vector3d b0 = pose.apply(fm.corner(ft, 0)), b1 = pose.apply(fm.corner(ft, 1)),
                            b2 = pose.apply(fm.corner(ft, 2));
      if (std::isfinite(best) &&
          separated_by_a_plane(pm.corner(pt, 0), pm.corner(pt, 1), pm.corner(pt, 2), b0, b1, b2, best - tol))
        continue;
      const auto td = geometry::triangle_distance(pm.corner(pt, 0), pm.corner(pt, 1), pm.corner(pt, 2), b0, b1, b2);
      if (td.distance < best) {
        best = td.distance;
        out.distance_mm = td.distance;
        out.intersecting = td.intersecting;
        out.point_on_pelvis = td.on_first;
        out.point_on_femur = td.on_second;
        out.pelvis_triangle = static_cast<std::int32_t>(pt);
        out.femur_triangle = static_cast<std::int32_t>(ft);
        if (td.intersecting) break;  // nothing is closer than crossing
      }
      continue;
    }
    if (descend_pelvis(a, b, DescentOrder::larger_first)) {
      for (std::uint32_t c = a.first; c < a.first + a.count; ++c) push(c, it.f);
    } else {
      for (std::uint32_t c = b.first; c < b.first + b.count; ++c) push(it.p, c);
    }
  }
  return out;
}

}  // namespace

DistanceResult distance(const Body& pelvis, const Body& femur, const Eigen::Isometry3d& pelvis_from_femur,
                        const DistanceRequest& request) {
  const ArticularMask art = articular_mask(pelvis, femur, request.exclude_articular_pairs);
  return art.active() ? distance_impl<true>(pelvis, femur, pelvis_from_femur, request, art)
                      : distance_impl<false>(pelvis, femur, pelvis_from_femur, request, art);
}

Penetration penetration_depth(const Body& pelvis, const Body& femur, const Eigen::Isometry3d& pelvis_from_femur,
                              const std::vector<Contact>& crossing_contacts, bool exclude_articular_pairs) {
  const bool articular = exclude_articular_pairs && pelvis.has_articular_flags() && femur.has_articular_flags();
  std::vector<CrossingPair> pairs;
  for (const auto& c : crossing_contacts) {
    if (!(c.signed_distance_mm <= 0 && c.pelvis_triangle >= 0 && c.femur_triangle >= 0)) continue;
    // The contacts may come from a query that kept the articular pairs.
    if (articular && pelvis.articular_triangle(static_cast<std::size_t>(c.pelvis_triangle)) &&
        femur.articular_triangle(static_cast<std::size_t>(c.femur_triangle)))
      continue;
    pairs.push_back({c.pelvis_triangle, c.femur_triangle});
  }
  return flood_penetration(pelvis, femur, pelvis_from_femur, pairs, exclude_articular_pairs);
}

}  // namespace orthosim::collision
