// Bottom-up bounding-sphere hierarchy of §5.2 (eq. 5-1) in a flat breadth-first array.
#include "orthosim/spatial/sphere_tree.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <string>

#include "orthosim/core/error.hpp"
#include "orthosim/geometry/bounding_sphere.hpp"

namespace orthosim::spatial {
namespace {

using geometry::Sphere;

/// A node while building: children are a range of `pool`.
struct WorkNode {
  Sphere sphere;
  double r_min = 0;
  double r_max = 0;
  std::int32_t triangle = -1;
  std::uint32_t child_begin = 0;
  std::uint32_t child_count = 0;
  std::uint8_t level = 0;  ///< eq. 5-1 level; bit 7 set for intermediate nodes
};

class Builder {
 public:
  Builder(std::size_t max_children) : max_children_(max_children) {}

  std::vector<WorkNode> work;
  std::vector<std::uint32_t> pool;
  std::size_t intermediate = 0;

  /// A parent enclosing `members` (≥ 2), split into a balanced subtree when larger than
  /// max_children. Returns the parent's index.
  std::uint32_t make_parent(std::vector<std::uint32_t>& members, bool is_intermediate, std::uint8_t level) {
    return make_parent(members, 0, members.size(), is_intermediate, level);
  }

 private:
  /// The parent of members[begin, end), reordering that range in place.
  std::uint32_t make_parent(std::vector<std::uint32_t>& members, std::size_t begin, std::size_t end,
                            bool is_intermediate, std::uint8_t level) {
    const std::size_t m = end - begin;
    std::vector<std::uint32_t> children;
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
    node.child_begin = static_cast<std::uint32_t>(pool.size());
    node.child_count = static_cast<std::uint32_t>(children.size());
    spheres_.clear();
    node.r_min = std::numeric_limits<double>::infinity();
    node.r_max = 0;
    for (std::uint32_t c : children) {
      pool.push_back(c);
      spheres_.push_back(work[c].sphere);
      node.r_min = std::min(node.r_min, work[c].r_min);
      node.r_max = std::max(node.r_max, work[c].r_max);
    }
    node.sphere = geometry::enclosing_sphere(spheres_);
    node.level = static_cast<std::uint8_t>(is_intermediate ? (level | 0x80) : level);
    work.push_back(node);
    return static_cast<std::uint32_t>(work.size() - 1);
  }

  /// Splits members[begin, end) into `parts` groups by median cuts along the longest axis of
  /// the centres' bounding box (balanced, spatially compact groups); appends each group's end
  /// to `cuts`.
  void split(std::vector<std::uint32_t>& members, std::size_t begin, std::size_t end, std::size_t parts,
             std::vector<std::size_t>& cuts) {
    const std::size_t n = end - begin;
    if (parts <= 1 || n <= 1) {
      cuts.push_back(end);
      return;
    }
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
    Eigen::Vector3d hi = -lo;
    for (std::size_t i = begin; i < end; ++i) {
      lo = lo.cwiseMin(work[members[i]].sphere.centre);
      hi = hi.cwiseMax(work[members[i]].sphere.centre);
    }
    int axis = 0;
    (hi - lo).maxCoeff(&axis);
    const std::size_t left_parts = parts / 2;
    const std::size_t mid = begin + std::max<std::size_t>(1, n * left_parts / parts);
    std::nth_element(members.begin() + static_cast<std::ptrdiff_t>(begin),
                     members.begin() + static_cast<std::ptrdiff_t>(mid),
                     members.begin() + static_cast<std::ptrdiff_t>(end),
                     [&](std::uint32_t a, std::uint32_t b) {
                       return work[a].sphere.centre[axis] < work[b].sphere.centre[axis];
                     });
    split(members, begin, mid, left_parts, cuts);
    split(members, mid, end, parts - left_parts, cuts);
  }

  std::size_t max_children_;
  std::vector<Sphere> spheres_;
};

float round_up(double x) {
  const float f = static_cast<float>(x);
  return static_cast<double>(f) >= x ? f : std::nextafter(f, std::numeric_limits<float>::infinity());
}
float round_down(double x) {
  const float f = static_cast<float>(x);
  return static_cast<double>(f) <= x ? f : std::nextafter(f, -std::numeric_limits<float>::infinity());
}

std::uint64_t cell_key(const Eigen::Vector3d& p, const Eigen::Vector3d& origin, double cell) {
  // 21 bits per axis: enough for any bone at any level (2^21 cells of ≥ 10 mm).
  auto coord = [&](int k) {
    const double v = std::floor((p[k] - origin[k]) / cell);
    return static_cast<std::uint64_t>(std::clamp(v, 0.0, double((1u << 21) - 1)));
  };
  return (coord(0) << 42) | (coord(1) << 21) | coord(2);
}

}  // namespace

SphereTree SphereTree::build(const mesh::TriangleMesh& mesh, const SphereTreeOptions& options) {
  if (mesh.triangles.empty()) throw InputError("sphere tree", "mesh has no triangles");
  if (!(options.d0_mm > 0)) throw InputError("sphere tree", "d0 must be positive, got " + std::to_string(options.d0_mm));
  const std::size_t n = mesh.triangle_count();
  for (const auto& t : mesh.triangles)
    for (int k = 0; k < 3; ++k)
      if (t[k] < 0 || static_cast<std::size_t>(t[k]) >= mesh.vertex_count())
        throw InputError("sphere tree", "triangle references vertex " + std::to_string(t[k]) + " out of range");

  Builder b(options.max_children);
  b.work.reserve(n + n / 2);
  // Leaves (level 0): the smallest sphere of each triangle and its radial interval.
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  for (std::size_t t = 0; t < n; ++t) {
    const Eigen::Vector3d& a = mesh.corner(t, 0);
    const Eigen::Vector3d& c1 = mesh.corner(t, 1);
    const Eigen::Vector3d& c2 = mesh.corner(t, 2);
    WorkNode leaf;
    leaf.sphere = geometry::smallest_enclosing_sphere(a, c1, c2);
    if (!std::isfinite(leaf.sphere.radius) || !leaf.sphere.centre.allFinite())
      throw InputError("sphere tree", "triangle " + std::to_string(t) + " has a non-finite vertex");
    leaf.triangle = static_cast<std::int32_t>(t);
    if (options.radial_centre) {
      const Eigen::Vector3d& o = *options.radial_centre;
      leaf.r_max = std::max({(a - o).norm(), (c1 - o).norm(), (c2 - o).norm()});
      leaf.r_min = std::sqrt(geometry::closest_point_on_triangle(o, a, c1, c2).squared_distance);
    } else {
      leaf.r_min = 0;
      leaf.r_max = std::numeric_limits<double>::infinity();
    }
    lo = lo.cwiseMin(leaf.sphere.centre);
    b.work.push_back(leaf);
  }

  SphereTree tree;
  tree.leaf_count_ = n;
  tree.radial_centre_ = options.radial_centre;
  std::vector<std::uint32_t> level(n);
  std::iota(level.begin(), level.end(), 0u);
  tree.nodes_per_level_.push_back(n);

  // Levels by eq. 5-1: gather within d_i = d0·2^i of a seed, using a uniform grid of cell d_i
  // so that a gather looks at the 27 cells around the seed only.
  std::vector<std::pair<std::uint64_t, std::uint32_t>> cells;
  std::vector<char> merged;
  std::vector<std::uint32_t> group;
  std::vector<Eigen::Vector3d> sorted_centres;
  std::vector<std::uint64_t> sorted_keys;
  std::vector<std::uint32_t> position_of;
  for (int i = 0; level.size() > 1; ++i) {
    const double d = options.d0_mm * std::ldexp(1.0, i);
    const double d2 = d * d;
    const Eigen::Vector3d origin = lo - Eigen::Vector3d::Constant(2 * d);
    // Sort the level by grid cell and copy the centres into that order, so that a gather
    // scans contiguous memory (the gather dominated the build when it chased WorkNodes).
    cells.clear();
    for (std::uint32_t k = 0; k < level.size(); ++k)
      cells.emplace_back(cell_key(b.work[level[k]].sphere.centre, origin, d), k);
    std::sort(cells.begin(), cells.end());
    sorted_centres.resize(cells.size());
    sorted_keys.resize(cells.size());
    position_of.resize(cells.size());
    for (std::size_t q = 0; q < cells.size(); ++q) {
      sorted_centres[q] = b.work[level[cells[q].second]].sphere.centre;
      sorted_keys[q] = cells[q].first;
      position_of[cells[q].second] = static_cast<std::uint32_t>(q);
    }
    merged.assign(level.size(), 0);  // indexed by sorted position
    std::vector<std::uint32_t> next;
    for (std::uint32_t s = 0; s < level.size(); ++s) {
      if (merged[position_of[s]]) continue;
      const Eigen::Vector3d cs = b.work[level[s]].sphere.centre;
      const std::uint64_t key = sorted_keys[position_of[s]];
      const auto kx = key >> 42, ky = (key >> 21) & 0x1FFFFF, kz = key & 0x1FFFFF;
      group.clear();
      for (std::uint64_t x = kx - 1; x <= kx + 1; ++x)
        for (std::uint64_t y = ky - 1; y <= ky + 1; ++y) {
          // The three z-cells of a (x, y) column are adjacent in the sorted order.
          const std::uint64_t k0 = (x << 42) | (y << 21) | (kz - 1);
          const std::uint64_t k1 = (x << 42) | (y << 21) | (kz + 1);
          auto q = static_cast<std::size_t>(std::lower_bound(sorted_keys.begin(), sorted_keys.end(), k0) - sorted_keys.begin());
          for (; q < sorted_keys.size() && sorted_keys[q] <= k1; ++q) {
            if (merged[q]) continue;
            if ((sorted_centres[q] - cs).squaredNorm() <= d2) {
              merged[q] = 1;
              group.push_back(level[cells[q].second]);
            }
          }
        }
      // The seed is within 0 of itself, so it is always in its own group.
      if (group.size() == 1) {
        next.push_back(group.front());  // a lone node moves up unchanged
      } else {
        next.push_back(b.make_parent(group, false, static_cast<std::uint8_t>(std::min(i + 1, 127))));
      }
    }
    tree.nodes_per_level_.push_back(next.size());
    level.swap(next);
  }
  tree.intermediate_count_ = b.intermediate;

  // Breadth-first layout: root at 0, each node's children contiguous.
  const std::uint32_t root = level.front();
  tree.nodes_.reserve(b.work.size());
  tree.levels_.reserve(b.work.size());
  std::vector<std::uint32_t> order{root};
  std::vector<std::uint32_t> depth_of{1};
  tree.nodes_.resize(1);
  for (std::size_t q = 0; q < order.size(); ++q) {
    const WorkNode& w = b.work[order[q]];
    SphereNode& out = tree.nodes_[q];
    tree.levels_.push_back(w.level);
    const Eigen::Vector3f cf = w.sphere.centre.cast<float>();
    const double err = (cf.cast<double>() - w.sphere.centre).norm();
    out.centre[0] = cf.x(), out.centre[1] = cf.y(), out.centre[2] = cf.z();
    out.radius = round_up(w.sphere.radius + err);
    out.r_min = std::max(0.0f, round_down(w.r_min));
    out.r_max = std::isfinite(w.r_max) ? round_up(w.r_max) : std::numeric_limits<float>::infinity();
    tree.depth_ = std::max<std::size_t>(tree.depth_, depth_of[q]);
    if (w.child_count == 0) {
      out.first = static_cast<std::uint32_t>(w.triangle);
      out.count = 0;
      continue;
    }
    out.first = static_cast<std::uint32_t>(order.size());
    out.count = w.child_count;
    for (std::uint32_t c = 0; c < w.child_count; ++c) {
      order.push_back(b.pool[w.child_begin + c]);
      depth_of.push_back(depth_of[q] + 1);
    }
    tree.nodes_.resize(order.size());
  }
  tree.nodes_.shrink_to_fit();
  tree.levels_.shrink_to_fit();
  return tree;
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
