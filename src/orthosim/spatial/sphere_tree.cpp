// Bottom-up bounding-sphere hierarchy of §5.2 (eq. 5-1) in one flat array.
#include "orthosim/spatial/sphere_tree.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "orthosim/core/error.hpp"
#include "orthosim/core/float_rounding.hpp"
#include "orthosim/geometry/bounding_sphere.hpp"

namespace orthosim::spatial {
namespace {

using geometry::Sphere;

/// A node while building; its children are pool[first, first + child_count).
/// Nodes travel by value — through the levels, the gathered groups and the pool — never as
/// indices into one node array: every pass of the build then reads memory in order, where
/// chasing indices into a 6 MB array cost more than the geometry.
/// 48 bytes: the radial interval is already rounded outwards to the float of SphereNode.
struct WorkNode {
  Sphere sphere;
  float r_min = 0;
  float r_max = 0;
  std::uint32_t first = 0;             ///< leaf: the triangle; otherwise: child_begin in the pool
  std::uint32_t child_count : 24 = 0;  ///< 0 for a leaf
  std::uint32_t level : 8 = 0;         ///< eq. 5-1 level; bit 7 set for intermediate nodes
};
static_assert(sizeof(WorkNode) == 48);
constexpr std::size_t kMaxChildren = (1u << 24) - 1;

class Builder {
 public:
  explicit Builder(std::size_t max_children) : max_children_(max_children) {}

  /// Every node except the root, as the concatenated child lists of their parents.
  std::vector<WorkNode> pool;
  std::size_t intermediate = 0;

  /// A parent enclosing `members` (≥ 2), split into a balanced subtree when larger than
  /// max_children. Reorders `members`.
  WorkNode make_parent(std::vector<WorkNode>& members, bool is_intermediate, std::uint8_t level) {
    return make_parent(members, 0, members.size(), is_intermediate, level);
  }

 private:
  /// The parent of members[begin, end), reordering that range in place.
  WorkNode make_parent(std::vector<WorkNode>& members, std::size_t begin, std::size_t end, bool is_intermediate,
                       std::uint8_t level) {
    const std::size_t m = end - begin;
    std::vector<WorkNode> children;
    if (max_children_ == 0 || m <= max_children_) {
      children.assign(members.begin() + static_cast<std::ptrdiff_t>(begin),
                      members.begin() + static_cast<std::ptrdiff_t>(end));
    } else {
      // Fewest groups that a subtree of max_children fan-out can hold: full nodes at the
      // bottom, no chains of half-empty intermediates.
      std::size_t capacity = max_children_;
      while (capacity * max_children_ < m) capacity *= max_children_;
      const std::size_t parts = std::max<std::size_t>(2, (m + capacity - 1) / capacity);
      std::vector<std::size_t> cuts{begin};
      split(members, begin, end, parts, cuts);
      children.reserve(cuts.size() - 1);
      for (std::size_t g = 0; g + 1 < cuts.size(); ++g) {
        if (cuts[g + 1] - cuts[g] == 1) {
          children.push_back(members[cuts[g]]);
        } else {
          children.push_back(make_parent(members, cuts[g], cuts[g + 1], true, level));
        }
      }
    }
    if (is_intermediate) ++intermediate;
    WorkNode node;
    if (children.size() > kMaxChildren)
      throw InputError("sphere tree", "a group of " + std::to_string(children.size()) +
                                          " nodes is too large; use a bounded fan-out (max_children > 0)");
    node.first = static_cast<std::uint32_t>(pool.size());
    node.child_count = static_cast<std::uint32_t>(children.size()) & kMaxChildren;
    spheres_.clear();
    node.r_min = std::numeric_limits<float>::infinity();
    node.r_max = 0;
    for (const WorkNode& c : children) {
      pool.push_back(c);
      spheres_.push_back(c.sphere);
      node.r_min = std::min(node.r_min, c.r_min);
      node.r_max = std::max(node.r_max, c.r_max);
    }
    node.sphere = geometry::enclosing_sphere(spheres_);
    node.level = is_intermediate ? (level | 0x80u) : level;
    return node;
  }

  /// Splits members[begin, end) into `parts` groups by median cuts along the longest axis of
  /// the centres' bounding box (balanced, spatially compact groups); appends each group's end
  /// to `cuts`.
  void split(std::vector<WorkNode>& members, std::size_t begin, std::size_t end, std::size_t parts,
             std::vector<std::size_t>& cuts) {
    const std::size_t n = end - begin;
    if (parts <= 1 || n <= 1) {
      cuts.push_back(end);
      return;
    }
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
    Eigen::Vector3d hi = -lo;
    for (std::size_t i = begin; i < end; ++i) {
      lo = lo.cwiseMin(members[i].sphere.centre);
      hi = hi.cwiseMax(members[i].sphere.centre);
    }
    int axis = 0;
    (hi - lo).maxCoeff(&axis);
    const std::size_t left_parts = parts / 2;
    const std::size_t mid = begin + std::max<std::size_t>(1, n * left_parts / parts);
    std::nth_element(members.begin() + static_cast<std::ptrdiff_t>(begin),
                     members.begin() + static_cast<std::ptrdiff_t>(mid),
                     members.begin() + static_cast<std::ptrdiff_t>(end),
                     [&](const WorkNode& a, const WorkNode& b) { return a.sphere.centre[axis] < b.sphere.centre[axis]; });
    split(members, begin, mid, left_parts, cuts);
    split(members, mid, end, parts - left_parts, cuts);
  }

  std::size_t max_children_;
  std::vector<Sphere> spheres_;
};

void check_build_input(const mesh::TriangleMesh& mesh, const SphereTreeOptions& options) {
  if (mesh.triangles.empty()) throw InputError("sphere tree", "mesh has no triangles");
  if (!(options.d0_mm > 0)) throw InputError("sphere tree", "d0 must be positive, got " + std::to_string(options.d0_mm));
  for (const auto& t : mesh.triangles)
    for (int k = 0; k < 3; ++k)
      if (t[k] < 0 || static_cast<std::size_t>(t[k]) >= mesh.vertex_count())
        throw InputError("sphere tree", "triangle references vertex " + std::to_string(t[k]) + " out of range");
}

/// Leaves (level 0): the smallest sphere of each triangle and its radial interval. Independent
/// per triangle, so computed in parallel; the result does not depend on the thread count.
std::vector<WorkNode> make_leaves(const mesh::TriangleMesh& mesh, const std::optional<Eigen::Vector3d>& radial_centre) {
  const std::size_t n = mesh.triangle_count();
  std::vector<WorkNode> leaves(n);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 2048), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t t = r.begin(); t < r.end(); ++t) {
      const Eigen::Vector3d& a = mesh.corner(t, 0);
      const Eigen::Vector3d& c1 = mesh.corner(t, 1);
      const Eigen::Vector3d& c2 = mesh.corner(t, 2);
      WorkNode& leaf = leaves[t];
      leaf.sphere = geometry::smallest_enclosing_sphere(a, c1, c2);
      leaf.first = static_cast<std::uint32_t>(t);
      if (radial_centre) {
        const Eigen::Vector3d& o = *radial_centre;
        leaf.r_max = float_above(std::max({(a - o).norm(), (c1 - o).norm(), (c2 - o).norm()}));
        leaf.r_min = std::max(0.0f, float_below(std::sqrt(geometry::closest_point_on_triangle(o, a, c1, c2).squared_distance)));
      } else {
        leaf.r_min = 0;
        leaf.r_max = std::numeric_limits<float>::infinity();
      }
    }
  });
  // The first bad triangle in index order, whatever the thread count.
  for (std::size_t t = 0; t < n; ++t) {
    const Sphere& leaf = leaves[t].sphere;
    if (!std::isfinite(leaf.radius) || !leaf.centre.allFinite())
      throw InputError("sphere tree", "triangle " + std::to_string(t) + " has a non-finite vertex");
  }
  return leaves;
}

/// The bounding box of the nodes' centres.
void centre_box(const std::vector<WorkNode>& nodes, Eigen::Vector3d& lo, Eigen::Vector3d& hi) {
  lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  hi = -lo;
  for (const WorkNode& k : nodes) {
    lo = lo.cwiseMin(k.sphere.centre);
    hi = hi.cwiseMax(k.sphere.centre);
  }
}

/// A level's nodes on a uniform grid of cells at least the gather distance d wide, so that a
/// gather (eq. 5-1) looks at the 27 cells around its seed only. The level is counting-sorted by
/// cell (x, then y, then z; level order within a cell) and its centres copied into that order,
/// so that a gather scans contiguous memory (chasing WorkNodes dominated the build). Reused from
/// level to level.
class LevelGrid {
 public:
  /// Sorts `level` (centres in [base, hi]) into cells for the gather distance `d`.
  void index(const std::vector<WorkNode>& level, const Eigen::Vector3d& base, const Eigen::Vector3d& hi, double d) {
    // Cells of at least d (the gather's reach), with empty layers on every side, so that the 27
    // neighbours of any occupied cell exist. A tiny d0 on a large mesh would ask for more cells
    // than nodes: the cells then grow, which keeps every gather exact (it tests distances) and
    // the grid no larger than the level.
    const Eigen::Vector3d extent = hi - base;
    cell_ = d;
    auto cells_along = [&](int k) { return std::floor(extent[k] / cell_) + 5; };
    const double budget = std::max(4.0 * static_cast<double>(level.size()), 4096.0);
    while (cells_along(0) * cells_along(1) * cells_along(2) > budget) cell_ *= 2;
    nx_ = static_cast<std::uint64_t>(cells_along(0));
    ny_ = static_cast<std::uint64_t>(cells_along(1));
    nz_ = static_cast<std::uint64_t>(cells_along(2));
    origin_ = base - Eigen::Vector3d::Constant(2 * cell_);
    const std::size_t m = level.size();
    cell_of_.resize(m);
    cell_start_.assign(nx_ * ny_ * nz_ + 1, 0);
    for (std::size_t k = 0; k < m; ++k) {
      const Eigen::Vector3d& c = level[k].sphere.centre;
      cell_of_[k] = linear(coord(c, 0), coord(c, 1), coord(c, 2));
      ++cell_start_[cell_of_[k] + 1];
    }
    for (std::size_t c = 1; c < cell_start_.size(); ++c) cell_start_[c] += cell_start_[c - 1];
    sorted_.resize(m);
    position_of_.resize(m);
    sorted_centres_.resize(m);
    fill_.assign(cell_start_.begin(), cell_start_.end() - 1);
    for (std::size_t k = 0; k < m; ++k) {
      const std::uint32_t q = fill_[cell_of_[k]]++;
      sorted_[q] = static_cast<std::uint32_t>(k);
      position_of_[k] = q;
      sorted_centres_[q] = level[k].sphere.centre;
    }
  }

  std::uint64_t coord(const Eigen::Vector3d& p, int k) const {
    return static_cast<std::uint64_t>(std::floor((p[k] - origin_[k]) / cell_));
  }
  std::uint32_t linear(std::uint64_t x, std::uint64_t y, std::uint64_t z) const {
    return static_cast<std::uint32_t>((x * ny_ + y) * nz_ + z);
  }
  /// First sorted position of a cell (one past the last of the previous cell).
  std::uint32_t cell_start(std::uint32_t cell) const { return cell_start_[cell]; }
  std::uint32_t sorted(std::uint32_t q) const { return sorted_[q]; }
  std::uint32_t position_of(std::size_t k) const { return position_of_[k]; }
  const Eigen::Vector3d& sorted_centre(std::uint32_t q) const { return sorted_centres_[q]; }

 private:
  double cell_ = 0;
  std::uint64_t nx_ = 0, ny_ = 0, nz_ = 0;
  Eigen::Vector3d origin_ = Eigen::Vector3d::Zero();
  std::vector<std::uint32_t> cell_of_;      // linear cell index of each node of the level
  std::vector<std::uint32_t> cell_start_;   // first sorted position of each cell; size cells + 1
  std::vector<std::uint32_t> sorted_;       // level positions in cell order
  std::vector<std::uint32_t> position_of_;  // level position → sorted position
  std::vector<Eigen::Vector3d> sorted_centres_;
  std::vector<std::uint32_t> fill_;
};

/// One level up by eq. 5-1: in level order, each node not yet taken seeds a group of every
/// untaken node whose centre is within d of its own (squared: d2), and the group's parent (or
/// a lone node, unchanged) joins the next level.
std::vector<WorkNode> gather_level(const std::vector<WorkNode>& level, const LevelGrid& grid, double d2,
                                   std::uint8_t parent_level, Builder& b, std::vector<char>& merged,
                                   std::vector<WorkNode>& group) {
  const std::size_t m = level.size();
  merged.assign(m, 0);  // indexed by sorted position
  std::vector<WorkNode> next;
  for (std::uint32_t s = 0; s < m; ++s) {
    if (merged[grid.position_of(s)]) continue;
    const Eigen::Vector3d& cs = grid.sorted_centre(grid.position_of(s));
    const std::uint64_t kx = grid.coord(cs, 0), ky = grid.coord(cs, 1), kz = grid.coord(cs, 2);
    group.clear();
    for (std::uint64_t x = kx - 1; x <= kx + 1; ++x)
      for (std::uint64_t y = ky - 1; y <= ky + 1; ++y) {
        // The three z-cells of a (x, y) column are adjacent in the sorted order.
        const std::uint32_t q_end = grid.cell_start(grid.linear(x, y, kz + 1) + 1);
        for (std::uint32_t q = grid.cell_start(grid.linear(x, y, kz - 1)); q < q_end; ++q) {
          if (merged[q]) continue;
          if ((grid.sorted_centre(q) - cs).squaredNorm() <= d2) {
            merged[q] = 1;
            group.push_back(level[grid.sorted(q)]);
          }
        }
      }
    // The seed is within 0 of itself, so it is always in its own group.
    if (group.size() == 1) {
      next.push_back(group.front());  // a lone node moves up unchanged
    } else {
      next.push_back(b.make_parent(group, false, parent_level));
    }
  }
  return next;
}

/// The levels of one group of leaves, up to its root (eq. 5-1: gather within d_i = d0·2^i);
/// `counts` receives the node count of each level above the leaves.
WorkNode build_levels(Builder& b, std::vector<WorkNode> level, double d0_mm, std::vector<std::size_t>& counts) {
  Eigen::Vector3d lo, hi;
  centre_box(level, lo, hi);
  const Eigen::Vector3d leaves_lo = lo;
  LevelGrid grid;
  std::vector<char> merged;
  std::vector<WorkNode> group;
  for (int i = 0; level.size() > 1; ++i) {
    const double d = d0_mm * std::ldexp(1.0, i);
    grid.index(level, lo.cwiseMin(leaves_lo), hi, d);
    std::vector<WorkNode> next =
        gather_level(level, grid, d * d, static_cast<std::uint8_t>(std::min(i + 1, 127)), b, merged, group);
    counts.push_back(next.size());
    level.swap(next);
    // The next level's centres lie inside this level's box grown by the children's radii; the
    // box only sizes the grid, so recompute it rather than bound it.
    centre_box(level, lo, hi);
  }
  return level.front();
}

/// Each group is built exactly as a mesh of its own triangles, and the root joins the two: no
/// node below the root mixes the groups. `nodes_per_level` (holding the leaf count) receives
/// both groups' nodes per level (a group whose root is made already counts its root) and the
/// root. nullopt when one group is empty: the tree is then built ungrouped.
std::optional<WorkNode> build_grouped(Builder& b, const std::vector<WorkNode>& leaves, std::span<const std::uint8_t> groups,
                                      double d0_mm, std::vector<std::size_t>& nodes_per_level) {
  if (groups.size() != leaves.size())
    throw InputError("sphere tree", "groups has " + std::to_string(groups.size()) + " entries for " +
                                        std::to_string(leaves.size()) + " triangles");
  std::vector<WorkNode> first, second;  // triangle order kept within each group
  for (std::size_t t = 0; t < leaves.size(); ++t) (groups[t] != 0 ? first : second).push_back(leaves[t]);
  if (first.empty() || second.empty()) return std::nullopt;
  std::vector<std::size_t> counts_first, counts_second;
  const WorkNode root_first = build_levels(b, std::move(first), d0_mm, counts_first);
  const WorkNode root_second = build_levels(b, std::move(second), d0_mm, counts_second);
  const std::size_t levels = std::max(counts_first.size(), counts_second.size());
  for (std::size_t i = 0; i < levels; ++i)
    nodes_per_level.push_back((i < counts_first.size() ? counts_first[i] : 1) +
                              (i < counts_second.size() ? counts_second[i] : 1));
  std::vector<WorkNode> pair{root_first, root_second};
  const auto top = static_cast<std::uint8_t>(std::min<std::size_t>(levels + 1, 127));
  const WorkNode root = b.make_parent(pair, false, top);
  nodes_per_level.push_back(1);
  return root;
}

/// Layout: root at 0, every node's children contiguous and after their parent. The child lists
/// in `pool` already hold every node but the root exactly once, each list contiguous, and a
/// parent's own entry is appended after its children's list (a parent is made after its
/// children). Placing the lists in reverse order of the pool (each list keeping its own order,
/// which the depth-first descent visits) therefore gives such a layout in one pass over the
/// pool instead of a pointer-chasing breadth-first walk (which took a fifth of the build).
void lay_out(const std::vector<WorkNode>& pool, const WorkNode& root, std::vector<SphereNode>& nodes,
             std::vector<std::uint8_t>& levels) {
  const std::size_t total = pool.size() + 1;
  const std::size_t last = pool.size();
  auto first_of = [&](const WorkNode& w) { return static_cast<std::uint32_t>(last - (w.first + w.child_count - 1)); };
  auto place = [&](const WorkNode& w, std::size_t index) {
    SphereNode& out = nodes[index];
    levels[index] = w.level;
    const Eigen::Vector3f cf = w.sphere.centre.cast<float>();
    const double err =
        (Eigen::Vector3d(stored_float(cf.x()), stored_float(cf.y()), stored_float(cf.z())) - w.sphere.centre).norm();
    out.centre[0] = cf.x(), out.centre[1] = cf.y(), out.centre[2] = cf.z();
    out.radius = float_above(w.sphere.radius + err);
    out.r_min = w.r_min;
    out.r_max = w.r_max;
    if (w.child_count == 0) {
      out.first = w.first;  // the triangle
      out.count = 0;
    } else {
      out.first = first_of(w);
      out.count = w.child_count;
    }
  };
  nodes.resize(total);
  levels.resize(total);
  auto place_children = [&](const WorkNode& w) {
    const std::uint32_t first = first_of(w);
    for (std::uint32_t k = 0; k < w.child_count; ++k) place(pool[w.first + k], first + k);
  };
  place(root, 0);
  if (root.child_count > 0) place_children(root);
  for (const WorkNode& w : pool)
    if (w.child_count > 0) place_children(w);
}

/// The number of levels of the laid-out tree: parents come before their children, so one
/// forward pass suffices.
std::size_t tree_depth(const std::vector<SphereNode>& nodes) {
  std::vector<std::uint8_t> depth_of(nodes.size(), 1);
  std::size_t depth = 1;
  for (std::size_t q = 0; q < nodes.size(); ++q) {
    const SphereNode& nd = nodes[q];
    if (nd.is_leaf()) continue;
    const auto child_depth = static_cast<std::uint8_t>(std::min(depth_of[q] + 1, 255));
    for (std::uint32_t c = nd.first; c < nd.first + nd.count; ++c) depth_of[c] = child_depth;
    depth = std::max<std::size_t>(depth, child_depth);
  }
  return depth;
}

}  // namespace

SphereTree SphereTree::build(const mesh::TriangleMesh& mesh, const SphereTreeOptions& options) {
  check_build_input(mesh, options);
  const std::size_t n = mesh.triangle_count();
  Builder b(options.max_children);
  b.pool.reserve(n + n / 4);
  std::vector<WorkNode> leaves = make_leaves(mesh, options.radial_centre);

  SphereTree tree;
  tree.leaf_count_ = n;
  tree.radial_centre_ = options.radial_centre;
  tree.nodes_per_level_.push_back(n);
  std::optional<WorkNode> root;
  if (!options.groups.empty()) root = build_grouped(b, leaves, options.groups, options.d0_mm, tree.nodes_per_level_);
  if (!root) root = build_levels(b, std::move(leaves), options.d0_mm, tree.nodes_per_level_);
  tree.intermediate_count_ = b.intermediate;

  lay_out(b.pool, *root, tree.nodes_, tree.levels_);
  tree.depth_ = tree_depth(tree.nodes_);
  tree.nodes_.shrink_to_fit();
  tree.levels_.shrink_to_fit();
  compute_coins(tree, mesh);
  return tree;
}

void SphereTree::compute_coins(SphereTree& tree, const mesh::TriangleMesh& mesh) {
  const std::size_t total = tree.nodes_.size();
  std::vector<Eigen::Vector3f> area_normal(total);
  for (std::size_t i = total; i-- > 0;) {
    const SphereNode& nd = tree.nodes_[i];
    if (nd.is_leaf()) {
      const Eigen::Vector3d& a = mesh.corner(nd.first, 0);
      area_normal[i] = (mesh.corner(nd.first, 1) - a).cross(mesh.corner(nd.first, 2) - a).cast<float>();
      continue;
    }
    Eigen::Vector3f sum = Eigen::Vector3f::Zero();
    for (std::uint32_t c = nd.first; c < nd.first + nd.count; ++c) sum += area_normal[c];
    area_normal[i] = sum;
  }
  tree.coins_.resize(total);
  for (std::size_t i = 0; i < total; ++i) {
    NodeCoin& coin = tree.coins_[i];
    coin = NodeCoin{{0, 0, 0}, 65535};  // the ball: n = 0, t ≥ radius
    const double length = area_normal[i].cast<double>().norm();
    if (!(length > 0) || !std::isfinite(length) || !(tree.nodes_[i].radius > 0)) continue;
    const Eigen::Vector3d unit = area_normal[i].cast<double>() / length;
    for (int a = 0; a < 3; ++a) coin.normal[a] = static_cast<std::int16_t>(std::lround(unit[a] * 32760.0));
  }
  // Depth-first over the tree with the path from the root held in a small array: a leaf's
  // corners raise the running maximum of every node on the path, and a node's maximum is final
  // when the walk leaves it. Every node is decoded once and the running maxima stay in cache.
  struct Frame {
    std::uint32_t node, next;
    Eigen::Vector3d normal, centre;
    double t;
  };
  std::vector<Frame> path;
  auto enter = [&](std::uint32_t i) {
    path.push_back({i, 0, coin_normal(tree.coins_[i]), tree.nodes_[i].centre_d(), 0.0});
  };
  auto leave = [&] {
    const Frame& f = path.back();
    NodeCoin& coin = tree.coins_[f.node];
    if (coin.normal[0] != 0 || coin.normal[1] != 0 || coin.normal[2] != 0) {
      // t ≤ |n|·radius < radius, so the 1.001 in the scale keeps the quotient below 65535.
      const double step = (1.001 / 65535.0) * static_cast<double>(tree.nodes_[f.node].radius);
      coin.thickness = static_cast<std::uint16_t>(std::min(65535.0, std::ceil(f.t * (1 + 1e-9) / step)));
    }
    path.pop_back();
  };
  enter(0);
  while (!path.empty()) {
    Frame& f = path.back();
    const SphereNode& nd = tree.nodes_[f.node];
    if (nd.is_leaf()) {
      const Eigen::Vector3d x[3] = {mesh.corner(nd.first, 0), mesh.corner(nd.first, 1), mesh.corner(nd.first, 2)};
      for (Frame& g : path)
        for (const Eigen::Vector3d& p : x) g.t = std::max(g.t, std::abs(g.normal.dot(p - g.centre)));
      leave();
    } else if (f.next < nd.count) {
      enter(nd.first + f.next++);
    } else {
      leave();
    }
  }
}

NearestTriangle nearest_triangle(const SphereTree& tree, const mesh::TriangleMesh& mesh,
                                 const Eigen::Vector3d& p, double max_distance) {
  NearestTriangle best;
  double best_d = max_distance;
  const auto& nodes = tree.nodes();
  const bool radial = tree.has_radial_intervals();
  const double rp = radial ? (p - *tree.radial_centre()).norm() : 0.0;
  auto lower_bound = [&](const SphereNode& nd) {
    double lb = (p - nd.centre_d()).norm() - nd.radius;
    if (radial) lb = std::max({lb, nd.r_min - rp, rp - static_cast<double>(nd.r_max)});
    return lb;
  };
  struct Item {
    std::uint32_t node;
    double lb;
  };
  std::vector<Item> stack;
  stack.push_back({0, lower_bound(nodes[0])});
  std::vector<Item> kids;
  while (!stack.empty()) {
    const Item it = stack.back();
    stack.pop_back();
    if (it.lb >= best_d) continue;
    const SphereNode& nd = nodes[it.node];
    if (nd.is_leaf()) {
      const auto t = static_cast<std::size_t>(nd.first);
      const auto r = geometry::closest_point_on_triangle(p, mesh.corner(t, 0), mesh.corner(t, 1), mesh.corner(t, 2));
      const double d = std::sqrt(r.squared_distance);
      if (d < best_d) {
        best_d = d;
        best.triangle = static_cast<std::int32_t>(t);
        best.closest = r;
        best.distance = d;
      }
      continue;
    }
    kids.clear();
    for (std::uint32_t c = nd.first; c < nd.first + nd.count; ++c) {
      const double lb = lower_bound(nodes[c]);
      if (lb < best_d) kids.push_back({c, lb});
    }
    // Nearest child on top of the stack: visited first, it tightens the bound soonest.
    std::sort(kids.begin(), kids.end(), [](const Item& a, const Item& b) { return a.lb > b.lb; });
    stack.insert(stack.end(), kids.begin(), kids.end());
  }
  return best;
}

}  // namespace orthosim::spatial
