#include "orthosim/spatial/point_mesh_query.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <mutex>
#include <numeric>
#include <optional>
#include <string>
#include <utility>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "orthosim/core/error.hpp"
#include "orthosim/core/float_rounding.hpp"

namespace orthosim::spatial {

namespace {
// Which of two triangles answers a query: the smaller computed squared distance, and among
// equal ones the lower slot. Every path (hierarchy, candidate grid, neighbourhood cache) picks
// by this rule from a candidate set that holds every triangle that could win, so all of them
// give the same triangle and the same bits, whatever the hint, the cache or the search order.
inline bool closer(double d2, std::int32_t slot, double best_d2, std::int32_t best_slot) {
  return d2 < best_d2 || (d2 == best_d2 && slot < best_slot);
}

// Makes slot's exact answer r the best when closer() says it wins; true when it did.
inline bool take_if_closer(const geometry::ClosestPointResult& r, std::int32_t slot, MeshPointResult& best,
                           std::int32_t& best_slot) {
  if (!closer(r.squared_distance, slot, best.squared_distance, best_slot)) return false;
  best.point = r.point;
  best.squared_distance = r.squared_distance;
  best.feature = r.feature;
  best_slot = slot;
  return true;
}

// a > b ? a : b, and max(x, 0) (0 for NaN), in one instruction where SSE2 has it: GCC 12
// compiles std::max on doubles in these loops into branches, and in a search their outcome
// is a coin toss for the branch predictor (cachegrind, far queries: more than half of the
// search's mispredicted branches once box_distance2 had lost its ternary). The same value
// either way.
inline double greater_of(double a, double b) {
#if defined(__SSE2__)
  return _mm_cvtsd_f64(_mm_max_sd(_mm_set_sd(a), _mm_set_sd(b)));
#else
  return a > b ? a : b;
#endif
}
inline double positive_part(double x) { return greater_of(x, 0.0); }

// Squared distance from p to the box [lo, hi] (0 inside). Without branches: which side of a
// box the point lies on is unpredictable (the ternary form of this line took 42 % of the
// search's mispredicted branches, cachegrind, far queries). At most one of below and above
// is positive, so the maximum is the same value as the ternary's.
inline double box_distance2(const double* lo, const double* hi, const Eigen::Vector3d& p) {
  double d2 = 0;
  for (int k = 0; k < 3; ++k) {
    const double d = positive_part(greater_of(lo[k] - p[k], p[k] - hi[k]));
    d2 += d * d;
  }
  return d2;
}

}  // namespace

// The candidate grid: a dense array of cells over the bounding box grown by the band, each
// cell's list built the first time a query lands in it (only the cells ICP's points visit are
// ever built). Cell (i, j, k) is the box origin + cell·[i, i+1]×[j, j+1]×[k, k+1] at index
// (k·n1 + j)·n0 + i. A list depends only on its cell, never on which query or thread built it,
// so answers do not depend on the order of queries or on the thread count.
// An entry carries its triangle's bounding ball relative to the cell's centre, so that a query
// rejects most entries from the list it reads in order anyway (24 bytes, ~2.7 per cache line)
// instead of loading each triangle's own data from a random place.
struct PointMeshQuery::GridEntry {
  std::int32_t slot;
  float lower;   ///< distance from the cell's centre to the triangle, rounded down
  float ball[3]; ///< centre of a ball holding the triangle, relative to the cell's centre
  float radius;  ///< its radius, rounded up (and grown by the slack)
};

struct PointMeshQuery::Grid {
  using Entry = GridEntry;
  struct Cell {
    std::atomic<const Entry*> entries{nullptr};  ///< nullptr: not built; else a tag or the list
    std::uint32_t count = 0;                      ///< written before `entries` is published
    std::atomic<std::uint32_t> visits{0};         ///< near queries before the list was built
  };
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  double cell = 1, inv_cell = 1;
  double half_diagonal = 0;  ///< |x − centre| ≤ this inside a cell
  double band = 0;
  double slack = 0;  ///< absorbs rounding in the pruning tests (mm)
  std::uint32_t list_on_visit = 1;  ///< a cell's list is built on its n-th near query
  std::int64_t n[3] = {0, 0, 0};
  std::unique_ptr<Cell[]> cells;
  mutable std::atomic<std::size_t> listed{0}, entries{0};

  static const Entry* building() {
    static const Entry tag{};
    return &tag;
  }
  static const Entry* outside() {
    static const Entry tag{};
    return &tag;
  }
  ~Grid() {
    const std::size_t total = static_cast<std::size_t>(n[0] * n[1] * n[2]);
    for (std::size_t c = 0; c < total && cells; ++c) {
      const Entry* e = cells[c].entries.load(std::memory_order_relaxed);
      if (e != nullptr && e != building() && e != outside()) delete[] e;
    }
  }
};

struct PointMeshQuery::GridState {
  std::once_flag once;
  std::unique_ptr<Grid> grid;
};

PointMeshQuery::PointMeshQuery(const mesh::TriangleMesh& mesh, std::span<const std::int32_t> triangles,
                               const PointMeshQueryOptions& options, const std::string& source)
    : options_(options), grid_state_(std::make_shared<GridState>()) {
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
PointMeshQuery::SlotBound PointMeshQuery::coin_of(const Corners* run, std::size_t count, double slack) {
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

inline bool PointMeshQuery::farther_than(const SlotBound& b, const Eigen::Vector3d& p, double best_d, double best2) {
  const double vx = p.x() - b.s[0], vy = p.y() - b.s[1], vz = p.z() - b.s[2];
  const double v2 = vx * vx + vy * vy + vz * vz;
  // The ball of radius r about s (no square root): |v| − r > best.
  const double reach = best_d + b.r;
  if (v2 > reach * reach) return true;
  return coin_farther_than(b, vx, vy, vz, v2, best2);
}

// The coin's lower bound, squared, without branches (the sum is the same as in
// coin_farther_than, except that the rim term is max(0, √w² − r), which can exceed the
// branch's zero by an ulp when w² ≤ r²: far inside the slack, so still a lower bound).
inline double PointMeshQuery::coin_distance2(const SlotBound& b, const Eigen::Vector3d& p) {
  const double vx = p.x() - b.s[0], vy = p.y() - b.s[1], vz = p.z() - b.s[2];
  const double v2 = vx * vx + vy * vy + vz * vz;
  const double alpha = vx * b.n[0] + vy * b.n[1] + vz * b.n[2];
  const double off_face = positive_part(std::abs(alpha) - b.t);
  const double off_rim = positive_part(std::sqrt(positive_part(v2 - alpha * alpha)) - b.r);
  return off_face * off_face + off_rim * off_rim;
}

inline bool PointMeshQuery::coin_farther_than(const SlotBound& b, double vx, double vy, double vz, double v2,
                                              double best2) {
  // The coin: off its faces by |α| − t, off its rim by |w| − r.
  const double alpha = vx * b.n[0] + vy * b.n[1] + vz * b.n[2];
  const double off_face = std::max(0.0, std::abs(alpha) - b.t);
  const double w2 = std::max(0.0, v2 - alpha * alpha);
  double lb2 = off_face * off_face;
  if (w2 > b.r * b.r) {
    const double off_rim = std::sqrt(w2) - b.r;
    lb2 += off_rim * off_rim;
  }
  return lb2 > best2;
}

void PointMeshQuery::build(std::vector<std::int32_t>& order, const std::vector<Eigen::Vector3d>& centroids,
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

namespace {
// A float not below x ≥ 0 (+∞ beyond the float range), without float_above's branch, which
// the search would take once per leaf: x·(1 + 2⁻²²) exceeds x by more than the rounding of
// the product and of the conversion together.
inline float float_not_below(double x) {
  const double y = x * (1.0 + 0x1p-22);
  // (A double beyond the float range has no defined conversion.)
  return y <= static_cast<double>(std::numeric_limits<float>::max()) ? static_cast<float>(y)
                                                                     : std::numeric_limits<float>::infinity();
}
}  // namespace

#if defined(__SSE2__)
namespace {
// The single-precision coin bound, squared, of four lanes (see WideNode).
inline __m128 coin_lanes2(const float (&s)[3][4], const float (&n)[3][4], const float* r, const float* t, __m128 px,
                          __m128 py, __m128 pz) {
  const __m128 zero = _mm_setzero_ps();
  const __m128 vx = _mm_sub_ps(px, _mm_load_ps(s[0]));
  const __m128 vy = _mm_sub_ps(py, _mm_load_ps(s[1]));
  const __m128 vz = _mm_sub_ps(pz, _mm_load_ps(s[2]));
  const __m128 nx = _mm_load_ps(n[0]), ny = _mm_load_ps(n[1]), nz = _mm_load_ps(n[2]);
  const __m128 alpha = _mm_add_ps(_mm_add_ps(_mm_mul_ps(vx, nx), _mm_mul_ps(vy, ny)), _mm_mul_ps(vz, nz));
  const __m128 face = _mm_max_ps(_mm_sub_ps(_mm_andnot_ps(_mm_set1_ps(-0.0f), alpha), _mm_load_ps(t)), zero);
  // The rim distance from v − αn directly (v² − α² would cancel for a point over the coin).
  const __m128 wx = _mm_sub_ps(vx, _mm_mul_ps(alpha, nx));
  const __m128 wy = _mm_sub_ps(vy, _mm_mul_ps(alpha, ny));
  const __m128 wz = _mm_sub_ps(vz, _mm_mul_ps(alpha, nz));
  const __m128 w2 = _mm_add_ps(_mm_add_ps(_mm_mul_ps(wx, wx), _mm_mul_ps(wy, wy)), _mm_mul_ps(wz, wz));
  const __m128 rim = _mm_max_ps(_mm_sub_ps(_mm_sqrt_ps(w2), _mm_load_ps(r)), zero);
  return _mm_add_ps(_mm_mul_ps(face, face), _mm_mul_ps(rim, rim));
}
// The lanes of a wide node that hold a child (count ≥ 0), as a mask.
template <class Wide>
inline __m128 present_lanes(const Wide& w) {
  const __m128i count = _mm_load_si128(reinterpret_cast<const __m128i*>(w.count));
  return _mm_castsi128_ps(_mm_cmpgt_epi32(count, _mm_set1_epi32(-1)));
}
// The single-precision box bound, squared, of a wide node's four lanes.
template <class Wide>
inline __m128 box_lanes2(const Wide& w, __m128 px, __m128 py, __m128 pz) {
  const __m128 zero = _mm_setzero_ps();
  auto gap = [&](int a, __m128 pa) {
    const __m128 below = _mm_sub_ps(_mm_load_ps(w.lo[a]), pa);
    const __m128 above = _mm_sub_ps(pa, _mm_load_ps(w.hi[a]));
    return _mm_max_ps(_mm_max_ps(below, above), zero);
  };
  const __m128 gx = gap(0, px), gy = gap(1, py), gz = gap(2, pz);
  return _mm_add_ps(_mm_add_ps(_mm_mul_ps(gx, gx), _mm_mul_ps(gy, gy)), _mm_mul_ps(gz, gz));
}
// The single-precision prism bound, squared, of a SlotQuad's four lanes; `margin` is the
// wide bounds' margin (the edge offsets carry theirs already).
template <class Quad>
inline __m128 prism_lanes2(const Quad& b, __m128 px, __m128 py, __m128 pz, __m128 margin) {
  auto dot = [&](const float (&v)[3][4]) {
    return _mm_add_ps(_mm_add_ps(_mm_mul_ps(px, _mm_load_ps(v[0])), _mm_mul_ps(py, _mm_load_ps(v[1]))),
                      _mm_mul_ps(pz, _mm_load_ps(v[2])));
  };
  const __m128 zero = _mm_setzero_ps();
  const __m128 height = _mm_andnot_ps(_mm_set1_ps(-0.0f), _mm_sub_ps(dot(b.n), _mm_load_ps(b.h)));
  const __m128 face = _mm_max_ps(_mm_sub_ps(height, margin), zero);
  const __m128 out0 = _mm_sub_ps(dot(b.m[0]), _mm_load_ps(b.c[0]));
  const __m128 out1 = _mm_sub_ps(dot(b.m[1]), _mm_load_ps(b.c[1]));
  const __m128 out2 = _mm_sub_ps(dot(b.m[2]), _mm_load_ps(b.c[2]));
  // Corners 1 and 2 are at most right angles: beyond both edges that meet at one of them, the
  // point lies in that corner's normal cone, at least √(out² + out²) from it.
  const __m128 across = _mm_max_ps(out1, zero);
  const __m128 beside = _mm_max_ps(_mm_max_ps(out0, out2), zero);
  return _mm_add_ps(_mm_mul_ps(face, face), _mm_add_ps(_mm_mul_ps(across, across), _mm_mul_ps(beside, beside)));
}
}  // namespace
#endif

void PointMeshQuery::build_wide(double margin) {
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

bool PointMeshQuery::contains_triangle(std::int32_t t) const {
  return t >= 0 && static_cast<std::size_t>(t) < slot_of_triangle_.size() &&
         slot_of_triangle_[static_cast<std::size_t>(t)] >= 0;
}

MeshPointResult PointMeshQuery::closest_point(const Eigen::Vector3d& p) const {
  return search(p, MeshPointResult{}, -1);
}

MeshPointResult PointMeshQuery::closest_point(const Eigen::Vector3d& p, std::int32_t hint) const {
  if (!contains_triangle(hint)) return search(p, MeshPointResult{}, -1);
  const std::int32_t slot = slot_of_triangle_[static_cast<std::size_t>(hint)];
  const Corners& c = corners_[static_cast<std::size_t>(slot)];
  const geometry::ClosestPointResult r = geometry::closest_point_on_triangle(p, c.a, c.b, c.c);
  MeshPointResult best{r.point, r.squared_distance, hint, r.feature};
  return search(p, best, slot);
}

[[gnu::flatten]] MeshPointResult PointMeshQuery::closest_point(const Eigen::Vector3d& p, NeighbourhoodCache& cache,
                                                               double margin) const {
  // The closest listed triangle, when the list was scanned: the search's first bound on a miss.
  MeshPointResult start;
  std::int32_t start_slot = -1;
  if (cache.radius >= 0) {
    const double s = (p - cache.centre).norm();
    if (s < cache.radius) {
      // In order of distance from the centre: once |c − T| − s exceeds the best distance, this
      // triangle and every later one are farther from p than the best (triangle inequality).
      const double slack = 1e-9 * (1.0 + p.cwiseAbs().maxCoeff());
      MeshPointResult& best = start;
      std::int32_t& best_slot = start_slot;
      double bound = std::numeric_limits<double>::infinity();
      for (const NeighbourhoodCache::Entry& e : cache.entries) {
        if (static_cast<double>(e.lower) - s > bound + slack) break;
        const Corners& c = corners_[static_cast<std::size_t>(e.slot)];
        if (take_if_closer(geometry::closest_point_on_triangle(p, c.a, c.b, c.c), e.slot, best, best_slot)) {
          bound = std::sqrt(best.squared_distance);
        }
      }
      // Exact when d + s ≤ radius (with room for the rounding of d and s).
      if (best_slot >= 0 && bound + s + slack <= cache.radius) {
        best.triangle = triangle_of_slot_[static_cast<std::size_t>(best_slot)];
        cache.last_triangle = best.triangle;
        cache.previous = p;
        cache.has_previous = true;
        return best;
      }
    }
  }
  const double moved = cache.has_previous ? (p - cache.previous).norm() : std::numeric_limits<double>::infinity();
  // Warm-started from the closest of: the listed triangles scanned above (a point coming back
  // near its list, on the pass after a perturbed start's first, far one), the previous answer
  // and, when the list was not scanned, the triangle the point settled on (its first entry).
  auto consider = [&](std::int32_t slot) {
    if (slot == start_slot) return;
    const Corners& c = corners_[static_cast<std::size_t>(slot)];
    take_if_closer(geometry::closest_point_on_triangle(p, c.a, c.b, c.c), slot, start, start_slot);
  };
  const bool scanned = start_slot >= 0;
  if (contains_triangle(cache.last_triangle)) {
    consider(slot_of_triangle_[static_cast<std::size_t>(cache.last_triangle)]);
  }
  if (!scanned && cache.radius >= 0 && !cache.entries.empty()) consider(cache.entries.front().slot);
  if (start_slot >= 0) start.triangle = triangle_of_slot_[static_cast<std::size_t>(start_slot)];
  const MeshPointResult r = search(p, start, start_slot);
  cache.last_triangle = r.triangle;
  cache.previous = p;
  cache.has_previous = true;
  // A neighbourhood pays off once the point has settled (moves less than the margin per
  // query); while it travels, the warm-started hierarchy search alone is cheaper, and the
  // list it settled in before is kept for when it comes back.
  if (moved < margin) {
    cache.centre = p;
    cache.radius = std::sqrt(r.squared_distance) + margin;
    collect(p, cache.radius * cache.radius, cache.entries);
    ++cache.rebuilds;
    // A point that settles far off the surface would get a shell of hundreds of triangles,
    // nearly all of which every later query would test: the hierarchy answers it better.
    if (cache.entries.size() > NeighbourhoodCache::kMaxEntries) {
      cache.radius = -1;
      cache.entries.clear();
    }
  }
  return r;
}

void PointMeshQuery::prepare_grid() const { (void)grid(); }

const PointMeshQuery::Grid& PointMeshQuery::grid() const {
  std::call_once(grid_state_->once, [&] { grid_state_->grid = build_grid(); });
  return *grid_state_->grid;
}

CandidateGridStats PointMeshQuery::grid_stats() const {
  const Grid& g = grid();
  CandidateGridStats s;
  s.cell_mm = g.cell;
  s.cells = static_cast<std::size_t>(g.n[0] * g.n[1] * g.n[2]);
  s.listed_cells = g.listed.load();
  s.entries = g.entries.load();
  return s;
}

std::unique_ptr<PointMeshQuery::Grid> PointMeshQuery::build_grid() const {
  auto g = std::make_unique<Grid>();
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  double edge_sum = 0;
  for (const Corners& c : corners_) {
    lo = lo.cwiseMin(c.a).cwiseMin(c.b).cwiseMin(c.c);
    hi = hi.cwiseMax(c.a).cwiseMax(c.b).cwiseMax(c.c);
    edge_sum += (c.b - c.a).norm() + (c.c - c.b).norm() + (c.a - c.c).norm();
  }
  const double band = std::max(0.0, options_.grid_band_mm);
  double cell = options_.grid_cell_mm > 0 ? options_.grid_cell_mm : edge_sum / (3.0 * static_cast<double>(corners_.size()));
  const double size = std::max((hi - lo).maxCoeff(), 1e-9);
  if (!std::isfinite(cell) || !(cell > 1e-4 * size)) cell = std::max(1e-4 * size, 1e-6);
  const std::size_t max_cells = std::max<std::size_t>(options_.grid_max_cells, 1);
  for (;;) {
    const double pad = band + cell;
    g->origin = lo - Eigen::Vector3d::Constant(pad);
    double total = 1;
    for (int k = 0; k < 3; ++k) {
      g->n[k] = std::max<std::int64_t>(1, static_cast<std::int64_t>(std::ceil((hi[k] - lo[k] + 2 * pad) / cell)));
      total *= static_cast<double>(g->n[k]);
    }
    if (total <= static_cast<double>(max_cells)) break;
    cell *= 1.25;
  }
  g->cell = cell;
  g->inv_cell = 1.0 / cell;
  g->half_diagonal = 0.5 * std::sqrt(3.0) * cell;
  g->band = band;
  g->list_on_visit = static_cast<std::uint32_t>(std::max(1, options_.grid_list_on_visit));
  const double scale = std::max(lo.cwiseAbs().maxCoeff(), hi.cwiseAbs().maxCoeff()) + size;
  g->slack = 1e-9 * (1.0 + scale);
  g->cells = std::make_unique<Grid::Cell[]>(static_cast<std::size_t>(g->n[0] * g->n[1] * g->n[2]));
  return g;
}

// The list of cell (i, j, k) with centre c. d_c = distance from c to the surface; every point
// x of the cell is within U = min(d_c + h, max over the cell's corners of the distance to c's
// closest triangle) of the surface (the distance to one triangle is convex, so its maximum
// over the box is at a corner). The triangle T closest to x is then within U of x, hence
//   |c − T| ≤ U + h   and   distance(box(T), cell) ≤ U,
// and every triangle passing both tests is listed — the list holds every possible answer,
// sorted by |c − T| (ties by slot). Cells whose centre is farther than the band get no list.
const PointMeshQuery::Grid::Entry* PointMeshQuery::build_cell(const Grid& g, const Eigen::Vector3d& centre,
                                                             std::uint32_t& count) const {
  count = 0;
  const MeshPointResult nearest = search(centre, MeshPointResult{}, -1);
  const double dc = std::sqrt(nearest.squared_distance);
  if (!(dc <= g.band)) return Grid::outside();
  const double h = g.half_diagonal;
  const Corners& tc = corners_[static_cast<std::size_t>(slot_of_triangle_[static_cast<std::size_t>(nearest.triangle)])];
  double corner_max2 = 0;
  for (int corner = 0; corner < 8; ++corner) {
    const Eigen::Vector3d q =
        centre + 0.5 * g.cell * Eigen::Vector3d(corner & 1 ? 1 : -1, corner & 2 ? 1 : -1, corner & 4 ? 1 : -1);
    corner_max2 = std::max(corner_max2, geometry::closest_point_on_triangle(q, tc.a, tc.b, tc.c).squared_distance);
  }
  const double u = std::min(dc + h, std::sqrt(corner_max2)) + g.slack;
  const double radius = u + h + g.slack;
  const double radius2 = radius * radius;
  const Eigen::Vector3d blo = centre - Eigen::Vector3d::Constant(0.5 * g.cell);
  const Eigen::Vector3d bhi = centre + Eigen::Vector3d::Constant(0.5 * g.cell);
  thread_local std::vector<std::pair<double, std::int32_t>> found;
  found.clear();
  std::int32_t stack[128];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const Node& node = nodes_[static_cast<std::size_t>(stack[--top])];
    if (box_distance2(node.lo, node.hi, centre) > radius2) continue;
    if (node.count == 0) {
      stack[top++] = node.first;
      stack[top++] = node.first + 1;
      continue;
    }
    for (std::int32_t s = node.first; s < node.first + node.count; ++s) {
      const Corners& t = corners_[static_cast<std::size_t>(s)];
      // Box of the triangle against the cell's box first (cheap), then the exact distance.
      const Eigen::Vector3d tlo = t.a.cwiseMin(t.b).cwiseMin(t.c);
      const Eigen::Vector3d thi = t.a.cwiseMax(t.b).cwiseMax(t.c);
      const Eigen::Vector3d gap = (tlo - bhi).cwiseMax(blo - thi).cwiseMax(0.0);
      if (gap.squaredNorm() > u * u) continue;
      // Farther than the radius for certain: it would fail the exact test below too.
      if (farther_than(bounds_[static_cast<std::size_t>(s)], centre, radius, radius2)) continue;
      const double d2 = geometry::closest_point_on_triangle(centre, t.a, t.b, t.c).squared_distance;
      if (d2 > radius2) continue;
      found.emplace_back(std::sqrt(d2), s);
    }
  }
  std::sort(found.begin(), found.end());
  auto* list = new Grid::Entry[found.size()];
  for (std::size_t k = 0; k < found.size(); ++k) {
    const std::int32_t slot = found[k].second;
    const SlotBound& b = bounds_[static_cast<std::size_t>(slot)];
    Grid::Entry& e = list[k];
    e.slot = slot;
    e.lower = float_below(found[k].first);
    // The ball's centre is whatever the float offset says; the radius is measured from it (read
    // back as stored: see core/float_rounding.hpp).
    for (int a = 0; a < 3; ++a) e.ball[a] = static_cast<float>(b.s[a] - centre[a]);
    const Eigen::Vector3d ball =
        centre + Eigen::Vector3d(stored_float(e.ball[0]), stored_float(e.ball[1]), stored_float(e.ball[2]));
    const Corners& t = corners_[static_cast<std::size_t>(slot)];
    const double r = std::max({(t.a - ball).norm(), (t.b - ball).norm(), (t.c - ball).norm()});
    e.radius = float_above(r + g.slack);
  }
  count = static_cast<std::uint32_t>(found.size());
  return list;
}

MeshPointResult PointMeshQuery::closest_point_near(const Eigen::Vector3d& p, std::int32_t hint) const {
  const Grid& g = grid();
  std::int64_t idx[3];
  for (int k = 0; k < 3; ++k) {
    const double f = (p[k] - g.origin[k]) * g.inv_cell;
    // (also false for NaN)
    if (!(f >= 0.0 && f < static_cast<double>(g.n[k]))) return closest_point(p, hint);
    idx[k] = static_cast<std::int64_t>(f);
  }
  const Eigen::Vector3d centre(g.origin.x() + (static_cast<double>(idx[0]) + 0.5) * g.cell,
                               g.origin.y() + (static_cast<double>(idx[1]) + 0.5) * g.cell,
                               g.origin.z() + (static_cast<double>(idx[2]) + 0.5) * g.cell);
  Grid::Cell& cell = g.cells[static_cast<std::size_t>((idx[2] * g.n[1] + idx[1]) * g.n[0] + idx[0])];
  const Grid::Entry* list = cell.entries.load(std::memory_order_acquire);
  if (list == nullptr) {
    // A point this far from the surface puts the centre beyond the band (d_c ≥ d(p) − h): the
    // cell is outside without a search of its own, and the point's answer is the hierarchy's.
    // When the hint's distance already shows the point near, that search would be wasted.
    const double near = g.band + g.half_diagonal + g.slack;
    bool maybe_far = true;
    if (contains_triangle(hint)) {
      const Corners& t = corners_[static_cast<std::size_t>(slot_of_triangle_[static_cast<std::size_t>(hint)])];
      maybe_far = geometry::closest_point_on_triangle(p, t.a, t.b, t.c).squared_distance > near * near;
    }
    std::optional<MeshPointResult> direct;
    if (maybe_far) {
      direct = closest_point(p, hint);
      if (std::sqrt(direct->squared_distance) > near) {
        const Grid::Entry* expected = nullptr;
        cell.entries.compare_exchange_strong(expected, Grid::outside(), std::memory_order_acq_rel);
        return *direct;
      }
    }
    // The list is built on the cell's n-th query (PointMeshQueryOptions::grid_list_on_visit);
    // the earlier ones are answered by the hierarchy, which gives the same bits (see closer()),
    // so it does not matter which thread's query was the n-th.
    const std::uint32_t visit = cell.visits.fetch_add(1, std::memory_order_relaxed) + 1;
    if (visit < g.list_on_visit) return direct ? *direct : closest_point(p, hint);
    const Grid::Entry* expected = nullptr;
    if (cell.entries.compare_exchange_strong(expected, Grid::building(), std::memory_order_acq_rel)) {
      std::uint32_t count = 0;
      list = build_cell(g, centre, count);
      cell.count = count;
      cell.entries.store(list, std::memory_order_release);
      if (list != Grid::outside()) {
        g.listed.fetch_add(1, std::memory_order_relaxed);
        g.entries.fetch_add(count, std::memory_order_relaxed);
      }
    } else {
      list = expected;
    }
    if (direct) return *direct;
  }
  // Another thread is building this cell: the hierarchy answers meanwhile (the same bits).
  if (list == Grid::building() || list == Grid::outside()) return closest_point(p, hint);
  return scan_cell(p, centre, list, cell.count, g.slack, hint);
}

// The answer is the entry of the lowest slot among those at the least computed distance (the
// rule of closer(), as in the hierarchy), as if every entry were tested. Two bounds skip entries that
// cannot be that one: the hint's distance u (an upper bound on the least; typically the
// previous ICP iteration's triangle, still the closest or nearly so) and the best so far b.
// An entry whose lower bound exceeds min(u, b) is strictly farther than the least: skipping it
// changes nothing, not even which of several equally close triangles wins (the hint only
// bounds, it never wins by being tested first).
[[gnu::flatten]] MeshPointResult PointMeshQuery::scan_cell(const Eigen::Vector3d& p, const Eigen::Vector3d& centre,
                                                          const GridEntry* list, std::uint32_t count, double slack,
                                                          std::int32_t hint) const {
  const Eigen::Vector3d q = p - centre;
  const double delta = q.norm();
  double bound2 = std::numeric_limits<double>::infinity();
  // The hint's exact answer, reused when its entry comes up in the list (the same call on the
  // same corners: the same bits), so that it costs one triangle test, not two.
  std::int32_t hint_slot = -1;
  geometry::ClosestPointResult hint_result{Eigen::Vector3d::Zero(), 0.0, geometry::TriangleFeature::F, Eigen::Vector3d::Zero()};
  if (contains_triangle(hint)) {
    hint_slot = slot_of_triangle_[static_cast<std::size_t>(hint)];
    const Corners& t = corners_[static_cast<std::size_t>(hint_slot)];
    hint_result = geometry::closest_point_on_triangle(p, t.a, t.b, t.c);
    bound2 = hint_result.squared_distance;
  }
  if (hint_slot < 0 && count > 0) {
    // No hint: the entry nearest the cell's centre bounds the scan instead (it only bounds,
    // like a hint: its answer counts when its entry comes up).
    hint_slot = list[0].slot;
    const Corners& t = corners_[static_cast<std::size_t>(hint_slot)];
    hint_result = geometry::closest_point_on_triangle(p, t.a, t.b, t.c);
    bound2 = hint_result.squared_distance;
  }
  double bound = std::sqrt(bound2);
  MeshPointResult best;
  std::int32_t best_slot = -1;
  // In runs of entries: first the entries' balls, without branches (whether a ball prunes is
  // unpredictable), keeping those that the bound at the run's start does not rule out; then
  // their coins, likewise; then, in list order, the exact tests of those that the bound, as it
  // tightens, still does not rule out. Every test is a lower bound, so what is skipped is
  // strictly farther than the least, as in a test-as-you-go loop.
  constexpr std::uint32_t kRun = 16;
  bool ended = false;
  for (std::uint32_t run = 0; run < count && !ended; run += kRun) {
    const std::uint32_t run_end = std::min(count, run + kRun);
    std::uint32_t kept[kRun];
    int n_kept = 0;
    for (std::uint32_t e = run; e < run_end; ++e) {
      const GridEntry& entry = list[e];
      // |p − T| ≥ |c − T| − |p − c|: this triangle and every later one (sorted) are farther.
      if (static_cast<double>(entry.lower) - delta > bound + slack) {
        ended = true;
        break;
      }
      // The entry's ball: |p − T| ≥ |p − ball| − radius.
      const double bx = q.x() - entry.ball[0], by = q.y() - entry.ball[1], bz = q.z() - entry.ball[2];
      const double reach = bound + static_cast<double>(entry.radius);
      kept[n_kept] = e;
      n_kept += (bx * bx + by * by + bz * bz <= reach * reach) | (entry.slot == hint_slot);
    }
    // The coins (their own ball is the entry's, about the same centre, as stored in float).
    double coin_bound2[kRun];
    for (int k = 0; k < n_kept; ++k) {
      const std::int32_t slot = list[kept[k]].slot;
      coin_bound2[k] = slot == hint_slot ? 0.0 : coin_distance2(bounds_[static_cast<std::size_t>(slot)], p);
    }
    int n_tested = 0;
    for (int k = 0; k < n_kept; ++k) {
      kept[n_tested] = kept[k];
      coin_bound2[n_tested] = coin_bound2[k];
      n_tested += coin_bound2[k] <= bound2;
    }
    for (int k = 0; k < n_tested; ++k) {
      const GridEntry& entry = list[kept[k]];
      if (coin_bound2[k] > bound2) continue;
      geometry::ClosestPointResult r;
      if (entry.slot == hint_slot) {
        r = hint_result;
      } else {
        const Corners& t = corners_[static_cast<std::size_t>(entry.slot)];
        r = geometry::closest_point_on_triangle(p, t.a, t.b, t.c);
      }
      if (take_if_closer(r, entry.slot, best, best_slot) && r.squared_distance < bound2) {
        bound2 = r.squared_distance;
        bound = std::sqrt(bound2);
      }
    }
  }
  best.triangle = triangle_of_slot_[static_cast<std::size_t>(best_slot)];
  return best;
}

// Every triangle within sqrt(radius2) of p, sorted by distance (then slot), each distance
// rounded down to float.
namespace {
// A neighbourhood's order: by distance from its centre, then by slot.
void sort_by_distance(std::vector<NeighbourhoodCache::Entry>& entries) {
  std::sort(entries.begin(), entries.end(), [](const NeighbourhoodCache::Entry& x, const NeighbourhoodCache::Entry& y) {
    return x.lower < y.lower || (x.lower == y.lower && x.slot < y.slot);
  });
}
}  // namespace

void PointMeshQuery::collect(const Eigen::Vector3d& p, double radius2,
                             std::vector<NeighbourhoodCache::Entry>& entries) const {
  entries.clear();
#if defined(__SSE2__)
  const Eigen::Vector3d q = p - wide_origin_;
  if (q.cwiseAbs().maxCoeff() <= wide_reach_) {
    // Through the wide nodes: a child or slot whose single-precision bound exceeds the radius
    // holds no triangle within it (see WideNode).
    const __m128 px = _mm_set1_ps(static_cast<float>(q.x()));
    const __m128 py = _mm_set1_ps(static_cast<float>(q.y()));
    const __m128 pz = _mm_set1_ps(static_cast<float>(q.z()));
    const __m128 reach2 = _mm_set1_ps(float_above(radius2));
    const __m128 margin = _mm_set1_ps(wide_margin_);
    std::int32_t stack[256];
    int top = 0;
    stack[top++] = 0;
    while (top > 0) {
      const WideNode& w = wide_[static_cast<std::size_t>(stack[--top])];
      const __m128 lb2 = _mm_max_ps(box_lanes2(w, px, py, pz), coin_lanes2(w.s, w.n, w.r, w.t, px, py, pz));
      int mask = _mm_movemask_ps(_mm_and_ps(_mm_cmple_ps(lb2, reach2), present_lanes(w)));
      while (mask != 0) {
        const int k = __builtin_ctz(static_cast<unsigned>(mask));
        mask &= mask - 1;
        if (w.count[k] == 0) {
          stack[top++] = w.first[k];
          continue;
        }
        const std::int32_t first = w.first[k], end = w.first[k] + w.count[k];
        for (std::int32_t quad = first / 4; quad * 4 < end; ++quad) {
          const SlotQuad& b = quads_[static_cast<std::size_t>(quad)];
          int slots = _mm_movemask_ps(_mm_cmple_ps(prism_lanes2(b, px, py, pz, margin), reach2));
          while (slots != 0) {
            const int j = __builtin_ctz(static_cast<unsigned>(slots));
            slots &= slots - 1;
            const std::int32_t slot = quad * 4 + j;
            if (slot < first || slot >= end) continue;
            const Corners& c = corners_[static_cast<std::size_t>(slot)];
            const double d2 = geometry::closest_point_on_triangle(p, c.a, c.b, c.c).squared_distance;
            if (d2 <= radius2) entries.push_back({float_below(std::sqrt(d2)), slot});
          }
        }
      }
    }
    sort_by_distance(entries);
    return;
  }
#endif
  const double radius = std::sqrt(radius2);
  std::int32_t stack[128];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const Node& node = nodes_[static_cast<std::size_t>(stack[--top])];
    if (box_distance2(node.lo, node.hi, p) > radius2) continue;
    if (node.count > 0) {
      for (std::int32_t s = node.first; s < node.first + node.count; ++s) {
        if (farther_than(bounds_[static_cast<std::size_t>(s)], p, radius, radius2)) continue;
        const Corners& c = corners_[static_cast<std::size_t>(s)];
        const double d2 = geometry::closest_point_on_triangle(p, c.a, c.b, c.c).squared_distance;
        if (d2 <= radius2) entries.push_back({float_below(std::sqrt(d2)), s});
      }
      continue;
    }
    stack[top++] = node.first;
    stack[top++] = node.first + 1;
  }
  sort_by_distance(entries);
}

[[gnu::flatten]] MeshPointResult PointMeshQuery::search(const Eigen::Vector3d& p, MeshPointResult best,
                                                       std::int32_t skip_slot) const {
  std::int32_t best_slot = skip_slot;
  if (!search_wide(p, best, best_slot, skip_slot)) search_binary(p, best, best_slot, skip_slot);
  if (best_slot >= 0) best.triangle = triangle_of_slot_[static_cast<std::size_t>(best_slot)];
  return best;
}

// A leaf's slots in double precision (search_binary): first every slot's coin bound, without
// branches, keeping the slots it does not rule out against the best so far; then, in slot
// order, the exact tests of those still not ruled out by the best as it tightens. Each slot is
// thus judged by its coin against the same best as in a test-as-you-go loop, without a
// mispredicted branch per slot.
inline void PointMeshQuery::scan_leaf(const Eigen::Vector3d& p, std::int32_t first, std::int32_t count,
                                      MeshPointResult& best, std::int32_t& best_slot, std::int32_t skip_slot) const {
  const std::int32_t end = first + count;
  constexpr std::int32_t kRun = 32;
  for (std::int32_t run = first; run < end; run += kRun) {
    const std::int32_t run_end = std::min(run + kRun, end);
    std::int32_t kept[kRun];
    double kept_bound2[kRun];
    int n_kept = 0;
    for (std::int32_t s = run; s < run_end; ++s) {
      const double lb2 = coin_distance2(bounds_[static_cast<std::size_t>(s)], p);
      kept[n_kept] = s;
      kept_bound2[n_kept] = lb2;
      n_kept += (lb2 <= best.squared_distance) & (s != skip_slot);
    }
    // The exact tests read the corners (72 bytes, often two lines): ask for them all first.
    for (int k = 0; k < n_kept; ++k) {
      const char* c = reinterpret_cast<const char*>(&corners_[static_cast<std::size_t>(kept[k])]);
      __builtin_prefetch(c);
      __builtin_prefetch(c + sizeof(Corners) - 1);
    }
    for (int k = 0; k < n_kept; ++k) {
      if (kept_bound2[k] > best.squared_distance) continue;
      const std::int32_t s = kept[k];
      const Corners& c = corners_[static_cast<std::size_t>(s)];
      take_if_closer(geometry::closest_point_on_triangle(p, c.a, c.b, c.c), s, best, best_slot);
    }
  }
}

#if defined(__SSE2__)
inline void PointMeshQuery::scan_leaf_wide(const Eigen::Vector3d& p, const float* q, std::int32_t first,
                                           std::int32_t count, MeshPointResult& best, std::int32_t& best_slot,
                                           std::int32_t skip_slot) const {
  const __m128 px = _mm_set1_ps(q[0]), py = _mm_set1_ps(q[1]), pz = _mm_set1_ps(q[2]);
  const __m128 margin = _mm_set1_ps(wide_margin_);
  const std::int32_t end = first + count;
  constexpr int kMax = 64;
  std::int32_t kept[kMax + 4];
  float kept_bound2[kMax + 4];
  int n_kept = 0;
  // The exact tests of the kept slots, in order, each still admitted by the tightening best.
  auto test_kept = [&] {
    for (int k = 0; k < n_kept; ++k) {
      if (static_cast<double>(kept_bound2[k]) > best.squared_distance) continue;
      const Corners& c = corners_[static_cast<std::size_t>(kept[k])];
      take_if_closer(geometry::closest_point_on_triangle(p, c.a, c.b, c.c), kept[k], best, best_slot);
    }
  };
  const __m128 best2 = _mm_set1_ps(float_not_below(best.squared_distance));
  for (std::int32_t quad = first / 4; quad * 4 < end; ++quad) {
    const SlotQuad& b = quads_[static_cast<std::size_t>(quad)];
    const __m128 lb2 = prism_lanes2(b, px, py, pz, margin);
    int mask = _mm_movemask_ps(_mm_cmple_ps(lb2, best2));
    alignas(16) float lb[4];
    _mm_store_ps(lb, lb2);
    for (int k = 0; k < 4; ++k) {
      const std::int32_t slot = quad * 4 + k;
      kept[n_kept] = slot;
      kept_bound2[n_kept] = lb[k];
      n_kept += ((mask >> k) & 1) & (slot >= first) & (slot < end) & (slot != skip_slot);
    }
    if (n_kept >= kMax) {
      // A leaf bigger than the buffer (leaf_size > 60): test what is kept so far.
      test_kept();
      n_kept = 0;
    }
  }
  if (n_kept == 0) return;
  // The slot of the lowest bound first (found without branches): it is usually the closest,
  // and the best it sets rules out more of the others.
  int first_k = 0;
  for (int k = 1; k < n_kept; ++k) first_k = kept_bound2[k] < kept_bound2[first_k] ? k : first_k;
  std::swap(kept[0], kept[first_k]);
  std::swap(kept_bound2[0], kept_bound2[first_k]);
  for (int k = 0; k < n_kept; ++k) {
    const char* c = reinterpret_cast<const char*>(&corners_[static_cast<std::size_t>(kept[k])]);
    __builtin_prefetch(c);
    __builtin_prefetch(c + sizeof(Corners) - 1);
  }
  test_kept();
}
#endif

bool PointMeshQuery::search_wide(const Eigen::Vector3d& p, MeshPointResult& best, std::int32_t& best_slot,
                                 std::int32_t skip_slot) const {
#if defined(__SSE2__)
  const Eigen::Vector3d q = p - wide_origin_;
  if (!(q.cwiseAbs().maxCoeff() <= wide_reach_)) return false;  // also false for NaN
  const float qf[3] = {static_cast<float>(q.x()), static_cast<float>(q.y()), static_cast<float>(q.z())};
  const __m128 px = _mm_set1_ps(qf[0]), py = _mm_set1_ps(qf[1]), pz = _mm_set1_ps(qf[2]);
  struct Entry {
    std::int32_t first, count;
    float lb2;
  };
  Entry stack[260];  // ≤ 3 per level of a tree of depth < 64, and 4 written past the top
  int top = 0;
  stack[top++] = {0, 0, 0.0f};
  float best2 = float_not_below(best.squared_distance);
  while (top > 0) {
    const Entry e = stack[--top];
    // Strictly: a child at exactly the best distance may hold an equally close triangle of a
    // lower slot, which wins the tie.
    if (e.lb2 > best2) continue;
    if (e.count > 0) {
      scan_leaf_wide(p, qf, e.first, e.count, best, best_slot, skip_slot);
      best2 = float_not_below(best.squared_distance);
      continue;
    }
    const WideNode& w = wide_[static_cast<std::size_t>(e.first)];
    const __m128 lb2 = _mm_max_ps(box_lanes2(w, px, py, pz), coin_lanes2(w.s, w.n, w.r, w.t, px, py, pz));
    const __m128 kept = _mm_and_ps(_mm_cmple_ps(lb2, _mm_set1_ps(best2)), present_lanes(w));
    const int mask = _mm_movemask_ps(kept);
    if (mask == 0) continue;
    // Push the kept children farthest first, so that the nearest is searched next and
    // tightens the bound, without a branch per child: a kept child's place above `top` is
    // the number of kept children farther than it (ties to the lower lane), a dropped child
    // (key −∞) goes above all of them, past the new top.
    const __m128 minus_infinity = _mm_set1_ps(-std::numeric_limits<float>::infinity());
    const __m128 key = _mm_or_ps(_mm_and_ps(kept, lb2), _mm_andnot_ps(kept, minus_infinity));
    __m128i rank = _mm_setzero_si128();
    auto count_farther = [&](__m128 other, __m128i lower_lane) {
      const __m128 tie_to_lower = _mm_and_ps(_mm_cmpeq_ps(other, key), _mm_castsi128_ps(lower_lane));
      const __m128 farther = _mm_or_ps(_mm_cmpgt_ps(other, key), tie_to_lower);
      rank = _mm_sub_epi32(rank, _mm_castps_si128(farther));
    };
    // Lane k against lane k + r (mod 4), which is a lower lane when k + r ≥ 4.
    count_farther(_mm_shuffle_ps(key, key, _MM_SHUFFLE(0, 3, 2, 1)), _mm_setr_epi32(0, 0, 0, -1));
    count_farther(_mm_shuffle_ps(key, key, _MM_SHUFFLE(1, 0, 3, 2)), _mm_setr_epi32(0, 0, -1, -1));
    count_farther(_mm_shuffle_ps(key, key, _MM_SHUFFLE(2, 1, 0, 3)), _mm_setr_epi32(0, -1, -1, -1));
    alignas(16) float lb[4];
    alignas(16) std::int32_t place[4];
    _mm_store_ps(lb, lb2);
    _mm_store_si128(reinterpret_cast<__m128i*>(place), rank);
    for (int k = 0; k < 4; ++k) {
      stack[top + place[k]] = {w.first[k], w.count[k], lb[k]};
      // The memory a kept child will read: its wide node, or its leaf's first prisms (for a
      // dropped child, this node again, which is in the cache already).
      const std::size_t child = static_cast<std::size_t>(std::max(0, w.first[k]));
      const char* next = w.count[k] == 0 ? reinterpret_cast<const char*>(&wide_[child])
                                         : reinterpret_cast<const char*>(&quads_[child / 4]);
      next = (mask >> k) & 1 ? next : reinterpret_cast<const char*>(&w);
      __builtin_prefetch(next);
      __builtin_prefetch(next + 64);
    }
    // (__builtin_popcount is a call into libgcc without -mpopcnt, which x86-64's baseline lacks.)
    constexpr std::int8_t kKeptOf[16] = {0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4};
    top += kKeptOf[mask];
  }
  return true;
#else
  (void)p, (void)best, (void)best_slot, (void)skip_slot;
  return false;
#endif
}

// The double-precision descent of the binary nodes, for queries beyond the wide nodes' reach.
inline void PointMeshQuery::search_binary(const Eigen::Vector3d& p, MeshPointResult& best, std::int32_t& best_slot,
                                          std::int32_t skip_slot) const {
  struct Entry {
    std::int32_t node;
    double d2;
  };
  Entry stack[128];  // depth ≤ log2(n) + 1 with median splits; 128 is far beyond any mesh
  int top = 0;
  stack[top++] = {0, box_distance2(nodes_[0].lo, nodes_[0].hi, p)};
  while (top > 0) {
    const Entry e = stack[--top];
    // Strictly: a node at exactly the best distance may hold an equally close triangle of a
    // lower slot, which wins the tie.
    if (e.d2 > best.squared_distance) continue;
    const Node& node = nodes_[static_cast<std::size_t>(e.node)];
    if (coin_distance2(node.coin, p) > best.squared_distance) continue;
    if (node.count > 0) {
      scan_leaf(p, node.first, node.count, best, best_slot, skip_slot);
      continue;
    }
    const std::int32_t l = node.first, r = node.first + 1;
    const Node& ln = nodes_[static_cast<std::size_t>(l)];
    const Node& rn = nodes_[static_cast<std::size_t>(r)];
    // Their coins are read when they are popped (the nearer one next): ask for them now, while
    // the boxes load.
    __builtin_prefetch(&ln.coin);
    __builtin_prefetch(&rn.coin);
    const double dl = box_distance2(ln.lo, ln.hi, p);
    const double dr = box_distance2(rn.lo, rn.hi, p);
    // Nearer child on top of the stack (the left one when level): it is searched first and
    // tightens the bound. Pushed without branches; a child beyond the best is not kept.
    const bool left_nearer = dl <= dr;
    const Entry nearer{left_nearer ? l : r, left_nearer ? dl : dr};
    const Entry farther{left_nearer ? r : l, left_nearer ? dr : dl};
    stack[top] = farther;
    top += farther.d2 <= best.squared_distance;
    stack[top] = nearer;
    top += nearer.d2 <= best.squared_distance;
  }
}

}  // namespace orthosim::spatial
