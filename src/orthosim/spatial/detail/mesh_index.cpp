// Building PointMeshQuery's layout: the binary box hierarchy with its coins, the four-wide
// single-precision copy of it and the slots' prism bounds (see mesh_index.hpp).
#include "orthosim/spatial/detail/mesh_index.hpp"

#include <algorithm>
#include <cstring>
#include <numeric>
#include <string>

#include "orthosim/core/error.hpp"
#include "orthosim/core/float_rounding.hpp"

namespace orthosim::spatial::detail {

MeshIndex::MeshIndex(const mesh::TriangleMesh& mesh, std::span<const std::int32_t> triangles,
                     const PointMeshQueryOptions& options, const std::string& source)
    : options_(options), grid_state_(make_grid_state()) {
  std::vector<std::int32_t> selected;
  if (triangles.empty()) {
    selected.resize(mesh.triangle_count());
    std::iota(selected.begin(), selected.end(), 0);
  } else {
    selected.assign(triangles.begin(), triangles.end());
  }
  if (selected.empty()) throw InputError(source, "no triangles to search (empty mesh or region of interest)");
  slot_of_triangle_.assign(mesh.triangle_count(), -1);
  std::vector<Eigen::Vector3d> centroids;
  centroids.reserve(selected.size());
  for (std::int32_t t : selected) {
    if (t < 0 || static_cast<std::size_t>(t) >= mesh.triangle_count()) {
      throw InputError(source, "triangle index " + std::to_string(t) + " is out of range");
    }
    const auto& tri = mesh.triangles[static_cast<std::size_t>(t)];
    for (int k = 0; k < 3; ++k) {
      const std::int32_t v = tri[static_cast<std::size_t>(k)];
      if (v < 0 || static_cast<std::size_t>(v) >= mesh.vertex_count()) {
        throw InputError(source, "triangle " + std::to_string(t) + " has vertex index " +
                                     std::to_string(v) + " out of range");
      }
      if (!mesh.vertices[static_cast<std::size_t>(v)].allFinite()) {
        throw InputError(source, "triangle " + std::to_string(t) + " has a non-finite vertex");
      }
    }
    centroids.push_back((mesh.corner(static_cast<std::size_t>(t), 0) + mesh.corner(static_cast<std::size_t>(t), 1) +
                         mesh.corner(static_cast<std::size_t>(t), 2)) / 3.0);
  }
  // Work on positions 0..n−1 of `selected`; the build permutes `order`.
  std::vector<std::int32_t> order(selected.size());
  std::iota(order.begin(), order.end(), 0);
  // Corners of each selected triangle, indexed like `selected`.
  std::vector<Corners> by_position(selected.size());
  for (std::size_t i = 0; i < selected.size(); ++i) {
    const std::size_t t = static_cast<std::size_t>(selected[i]);
    by_position[i] = {mesh.corner(t, 0), mesh.corner(t, 1), mesh.corner(t, 2)};
  }
  corners_ = by_position;  // bounds during the build read corners_ by position
  build(order, centroids, std::max(1, options.leaf_size));
  // Lay the triangles out in leaf order.
  corners_.resize(order.size());
  triangle_of_slot_.resize(order.size());
  for (std::size_t s = 0; s < order.size(); ++s) {
    const std::size_t i = static_cast<std::size_t>(order[s]);
    corners_[s] = by_position[i];
    triangle_of_slot_[s] = selected[i];
    slot_of_triangle_[static_cast<std::size_t>(selected[i])] = static_cast<std::int32_t>(s);
  }
  // The coins of SlotBound, grown by a slack far above the rounding of the bound's own
  // arithmetic (≈ 1e-16 relative) and far below any distance that matters.
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  for (const Corners& c : corners_) {
    lo = lo.cwiseMin(c.a).cwiseMin(c.b).cwiseMin(c.c);
    hi = hi.cwiseMax(c.a).cwiseMax(c.b).cwiseMax(c.c);
  }
  const double slack = 1e-9 * (1.0 + std::max(lo.cwiseAbs().maxCoeff(), hi.cwiseAbs().maxCoeff()));
  bounds_.resize(corners_.size());
  for (std::size_t s = 0; s < corners_.size(); ++s) bounds_[s] = coin_of(&corners_[s], 1, slack);
  // The same coin around every node's triangles (their corners lie in it, and the coin is
  // convex, so the whole patch does): on a smooth bone a leaf is a nearly flat patch whose box
  // is far fatter than the patch when it lies oblique to the axes, so the coin prunes far
  // more of the nodes that a query off the surface would otherwise open.
  std::vector<std::int32_t> range_begin(nodes_.size()), range_end(nodes_.size());
  for (std::size_t i = nodes_.size(); i-- > 0;) {
    const Node& node = nodes_[i];
    if (node.count > 0) {
      range_begin[i] = node.first;
      range_end[i] = node.first + node.count;
    } else {
      range_begin[i] = range_begin[static_cast<std::size_t>(node.first)];
      range_end[i] = range_end[static_cast<std::size_t>(node.first) + 1];
    }
  }
  for (std::size_t i = 0; i < nodes_.size(); ++i) {
    nodes_[i].coin = coin_of(&corners_[static_cast<std::size_t>(range_begin[i])],
                              static_cast<std::size_t>(range_end[i] - range_begin[i]), slack);
  }
  // The wide nodes' single-precision bounds, relative to the box centre. A query within the
  // reach below (∞-norm) is at most |v| ≤ 2√3·(E + 10) + E < 4.5·(E + 10) from any coin
  // centre or box (E the half diagonal), and every rounding of the bound's arithmetic (p, s
  // and n rounded to float, about 20 products and sums) stays below 20·2⁻²⁴·|v| ≈ 1.2e-6·|v|.
  // The margin, 5e-5·(E + 10) ≥ 1.1e-5·|v|, covers that nine times over (the tests pass with a
  // hundredth of it) and is far below any distance that matters: 5 µm on the phantom femur's
  // region of interest. Queries beyond the reach (ICP far off the bone) use the double nodes.
  wide_origin_ = 0.5 * (lo + hi);
  const double half_diagonal = 0.5 * (hi - lo).norm();
  wide_reach_ = 2.0 * (half_diagonal + 10.0);
  build_wide(5e-5 * (half_diagonal + 10.0));
}

// The coin around a run of triangles: centre = their area-weighted centroid (the plain mean
// of the centroids when the area vanishes), normal = their summed area normals (zero, hence
// a ball, when that vanishes: a degenerate triangle or a closed patch), r = the farthest
// corner from the centre, t = the farthest corner off the plane; both grown by `slack`.
MeshIndex::SlotBound MeshIndex::coin_of(const Corners* run, std::size_t count, double slack) {
  Eigen::Vector3d weighted = Eigen::Vector3d::Zero(), centre = Eigen::Vector3d::Zero(), mean = Eigen::Vector3d::Zero();
  double area_sum = 0;
  for (std::size_t k = 0; k < count; ++k) {
    const Corners& c = run[k];
    const Eigen::Vector3d cross = (c.b - c.a).cross(c.c - c.a);
    const Eigen::Vector3d centroid = (c.a + c.b + c.c) / 3.0;
    const double area = cross.norm();
    weighted += cross;
    centre += area * centroid;
    mean += centroid;
    area_sum += area;
  }
  if (count == 1 || !(area_sum > 0 && std::isfinite(area_sum))) {
    centre = mean / static_cast<double>(count);
  } else {
    centre /= area_sum;
  }
  const double wn = weighted.norm();
  const Eigen::Vector3d n = wn > 0 && std::isfinite(wn) ? Eigen::Vector3d(weighted / wn) : Eigen::Vector3d::Zero();
  double r = 0, t = 0;
  for (std::size_t k = 0; k < count; ++k) {
    for (const Eigen::Vector3d* x : {&run[k].a, &run[k].b, &run[k].c}) {
      r = std::max(r, (*x - centre).norm());
      t = std::max(t, std::abs(n.dot(*x - centre)));
    }
  }
  SlotBound b;
  for (int k = 0; k < 3; ++k) {
    b.s[k] = centre[k];
    b.n[k] = n[k];
  }
  b.r = r + slack;
  b.t = t + slack;
  return b;
}

void MeshIndex::build(std::vector<std::int32_t>& order, const std::vector<Eigen::Vector3d>& centroids,
                           int leaf_size) {
  // Top-down median split on the longest axis of the centroids' box. Both children of a node
  // are created together, so they sit side by side in nodes_.
  struct Task {
    std::int32_t node, begin, end;
  };
  nodes_.clear();
  nodes_.reserve(2 * order.size() / static_cast<std::size_t>(leaf_size) + 2);
  nodes_.push_back({});
  std::vector<Task> tasks{{0, 0, static_cast<std::int32_t>(order.size())}};
  while (!tasks.empty()) {
    const Task task = tasks.back();
    tasks.pop_back();
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
    Eigen::Vector3d hi = -lo, clo = lo, chi = hi;
    for (std::int32_t i = task.begin; i < task.end; ++i) {
      const std::size_t k = static_cast<std::size_t>(order[static_cast<std::size_t>(i)]);
      const Corners& c = corners_[k];
      lo = lo.cwiseMin(c.a).cwiseMin(c.b).cwiseMin(c.c);
      hi = hi.cwiseMax(c.a).cwiseMax(c.b).cwiseMax(c.c);
      clo = clo.cwiseMin(centroids[k]);
      chi = chi.cwiseMax(centroids[k]);
    }
    Node node{};
    for (int k = 0; k < 3; ++k) {
      node.lo[k] = lo[k];
      node.hi[k] = hi[k];
    }
    const std::int32_t n = task.end - task.begin;
    if (n <= leaf_size) {
      node.first = task.begin;
      node.count = n;
      nodes_[static_cast<std::size_t>(task.node)] = node;
      continue;
    }
    int axis = 0;
    const Eigen::Vector3d extent = chi - clo;
    extent.maxCoeff(&axis);
    const std::int32_t mid = task.begin + n / 2;
    std::nth_element(order.begin() + task.begin, order.begin() + mid, order.begin() + task.end,
                     [&](std::int32_t x, std::int32_t y) {
                       return centroids[static_cast<std::size_t>(x)][axis] <
                              centroids[static_cast<std::size_t>(y)][axis];
                     });
    const std::int32_t left = static_cast<std::int32_t>(nodes_.size());
    nodes_.push_back({});
    nodes_.push_back({});
    node.first = left;
    node.count = 0;
    nodes_[static_cast<std::size_t>(task.node)] = node;
    tasks.push_back({left + 1, mid, task.end});
    tasks.push_back({left, task.begin, mid});
  }
}

void MeshIndex::build_wide(double margin) {
  // Triangles under each binary node, to open the biggest child first.
  std::vector<std::int32_t> size(nodes_.size(), 0);
  for (std::size_t i = nodes_.size(); i-- > 0;) {
    const Node& node = nodes_[i];
    const std::size_t left = static_cast<std::size_t>(node.first);
    size[i] = node.count > 0 ? node.count : size[left] + size[left + 1];
  }
  wide_.clear();
  wide_.reserve(nodes_.size() / 2 + 1);
  struct Task {
    std::int32_t wide;
    std::int32_t binary;  ///< the binary node whose descendants fill it
    bool itself;          ///< the root: start from the node itself, not from its children
  };
  std::vector<Task> tasks{{0, 0, true}};
  wide_.emplace_back();
  while (!tasks.empty()) {
    const Task task = tasks.back();
    tasks.pop_back();
    const Node& b = nodes_[static_cast<std::size_t>(task.binary)];
    std::vector<std::int32_t> lanes;
    if (task.itself) {
      lanes.push_back(task.binary);
    } else {
      lanes.push_back(b.first);
      lanes.push_back(b.first + 1);
    }
    // Up to four lanes: open the inner lane with the most triangles (two levels at a time on
    // a balanced tree).
    while (lanes.size() < 4) {
      int widest = -1;
      std::int32_t widest_size = 0;
      for (std::size_t k = 0; k < lanes.size(); ++k) {
        const std::size_t c = static_cast<std::size_t>(lanes[k]);
        if (nodes_[c].count == 0 && (widest < 0 || size[c] > widest_size)) {
          widest = static_cast<int>(k);
          widest_size = size[c];
        }
      }
      if (widest < 0) break;
      const std::int32_t c = lanes[static_cast<std::size_t>(widest)];
      lanes[static_cast<std::size_t>(widest)] = nodes_[static_cast<std::size_t>(c)].first;
      lanes.push_back(nodes_[static_cast<std::size_t>(c)].first + 1);
    }
    WideNode w;
    std::memset(&w, 0, sizeof w);
    for (int k = 0; k < 4; ++k) {
      w.count[k] = -1;
      for (int a = 0; a < 3; ++a) {
        w.lo[a][k] = std::numeric_limits<float>::max();
        w.hi[a][k] = -std::numeric_limits<float>::max();
      }
    }
    for (std::size_t k = 0; k < lanes.size(); ++k) {
      const Node& c = nodes_[static_cast<std::size_t>(lanes[k])];
      for (int a = 0; a < 3; ++a) {
        w.lo[a][k] = float_below(c.lo[a] - wide_origin_[a] - margin);
        w.hi[a][k] = float_above(c.hi[a] - wide_origin_[a] + margin);
        w.s[a][k] = static_cast<float>(c.coin.s[a] - wide_origin_[a]);
        w.n[a][k] = static_cast<float>(c.coin.n[a]);
      }
      w.r[k] = float_above(c.coin.r + margin);
      w.t[k] = float_above(c.coin.t + margin);
      if (c.count > 0) {
        w.first[k] = c.first;
        w.count[k] = c.count;
      } else {
        w.first[k] = static_cast<std::int32_t>(wide_.size());
        w.count[k] = 0;
        tasks.push_back({w.first[k], lanes[k], false});
        wide_.emplace_back();
      }
    }
    wide_[static_cast<std::size_t>(task.wide)] = w;
  }
  // The slots' prism bounds (SlotQuad). Their arithmetic is that of the coins above (p and
  // the planes rounded to float, four dot products of three terms), so the same margin covers
  // its rounding; n and m_i are unit and orthogonal in double and within a few 2⁻²⁴ of it in
  // float, which changes the bound by a relative few 2⁻²⁴, far below the margin's share of it
  // for any query within the reach. The corners lie off the plane n·x = h by the rounding of
  // n (≈ 1e-16 relative, over 1e-6 for the thinnest triangle kept below) at most: the margin
  // takes that too (a triangle off by more than an eighth of it is treated as degenerate).
  // Zero-filled lanes (degenerate triangles and the last quad's padding) bound nothing.
  wide_margin_ = float_above(margin);
  quads_.assign((corners_.size() + 3) / 4, SlotQuad{});
  for (std::size_t slot = 0; slot < corners_.size(); ++slot) {
    SlotQuad& q = quads_[slot / 4];
    const std::size_t k = slot % 4;
    for (int i = 0; i < 3; ++i) q.c[i][k] = wide_margin_;
    const Corners& c = corners_[slot];
    Eigen::Vector3d corner[3] = {c.a - wide_origin_, c.b - wide_origin_, c.c - wide_origin_};
    // Edge i runs from corner i to corner i + 1; edge 1, opposite corner 0, is made the longest,
    // so that corners 1 and 2 are the two angles of at most 90° (see SlotQuad).
    const double length2[3] = {(corner[1] - corner[0]).squaredNorm(), (corner[2] - corner[1]).squaredNorm(),
                                (corner[0] - corner[2]).squaredNorm()};
    const int longest = length2[0] > length2[1] ? (length2[0] > length2[2] ? 0 : 2) : (length2[1] > length2[2] ? 1 : 2);
    std::rotate(corner, corner + (longest + 2) % 3, corner + 3);
    const Eigen::Vector3d ab = corner[1] - corner[0], ac = corner[2] - corner[0];
    const Eigen::Vector3d normal = ab.cross(ac);
    // The exact test's own threshold for a triangle too thin for its regions to be trusted.
    if (!(normal.squaredNorm() > 1e-12 * ab.squaredNorm() * ac.squaredNorm())) continue;
    const Eigen::Vector3d n = normal.normalized();
    const double h = n.dot((corner[0] + corner[1] + corner[2]) / 3.0);
    double off_plane = 0;
    for (const auto& x : corner) off_plane = std::max(off_plane, std::abs(n.dot(x) - h));
    if (!(off_plane <= margin / 8)) continue;
    for (int i = 0; i < 3; ++i) {
      const Eigen::Vector3d& from = corner[i];
      Eigen::Vector3d m = (corner[(i + 1) % 3] - from).cross(n).normalized();
      if (m.dot(corner[(i + 2) % 3] - from) > 0) m = -m;
      double offset = -std::numeric_limits<double>::infinity();
      for (const auto& x : corner) offset = std::max(offset, m.dot(x));
      for (int a = 0; a < 3; ++a) q.m[i][a][k] = static_cast<float>(m[a]);
      q.c[i][k] = float_above(offset + margin);
    }
    for (int a = 0; a < 3; ++a) q.n[a][k] = static_cast<float>(n[a]);
    q.h[k] = static_cast<float>(h);
  }
}

}  // namespace orthosim::spatial::detail
