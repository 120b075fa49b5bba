// The exact closest point by descent from the root: through the four-wide single-precision
// nodes (SSE) for queries within their reach, else through the binary nodes in double
// precision; and the range query (collect) that the neighbourhood cache builds its lists with.
#include "orthosim/spatial/detail/mesh_index.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "orthosim/core/float_rounding.hpp"

namespace orthosim::spatial::detail {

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

MeshPointResult MeshIndex::closest_point(const Eigen::Vector3d& p) const {
  return search(p, MeshPointResult{}, -1);
}

MeshPointResult MeshIndex::closest_point(const Eigen::Vector3d& p, std::int32_t hint) const {
  if (!contains_triangle(hint)) return search(p, MeshPointResult{}, -1);
  const std::int32_t slot = slot_of_triangle_[static_cast<std::size_t>(hint)];
  const Corners& c = corners_[static_cast<std::size_t>(slot)];
  const geometry::ClosestPointResult r = geometry::closest_point_on_triangle(p, c.a, c.b, c.c);
  MeshPointResult best{r.point, r.squared_distance, hint, r.feature};
  return search(p, best, slot);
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

void MeshIndex::collect(const Eigen::Vector3d& p, double radius2,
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

[[gnu::flatten]] MeshPointResult MeshIndex::search(const Eigen::Vector3d& p, MeshPointResult best,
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
inline void MeshIndex::scan_leaf(const Eigen::Vector3d& p, std::int32_t first, std::int32_t count,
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
inline void MeshIndex::scan_leaf_wide(const Eigen::Vector3d& p, const float* q, std::int32_t first,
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

bool MeshIndex::search_wide(const Eigen::Vector3d& p, MeshPointResult& best, std::int32_t& best_slot,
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
inline void MeshIndex::search_binary(const Eigen::Vector3d& p, MeshPointResult& best, std::int32_t& best_slot,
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

}  // namespace orthosim::spatial::detail
