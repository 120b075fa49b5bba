// Closest points through the candidate grid (closest_point_near): per-cell lists of every
// triangle that can be closest to some point of the cell, built lazily and thread-safely.
#include "orthosim/spatial/detail/mesh_index.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <mutex>
#include <optional>
#include <utility>

#include "orthosim/core/float_rounding.hpp"

namespace orthosim::spatial::detail {

// The candidate grid: a dense array of cells over the bounding box grown by the band, each
// cell's list built the first time a query lands in it (only the cells ICP's points visit are
// ever built). Cell (i, j, k) is the box origin + cell·[i, i+1]×[j, j+1]×[k, k+1] at index
// (k·n1 + j)·n0 + i. A list depends only on its cell, never on which query or thread built it,
// so answers do not depend on the order of queries or on the thread count.
// An entry carries its triangle's bounding ball relative to the cell's centre, so that a query
// rejects most entries from the list it reads in order anyway (24 bytes, ~2.7 per cache line)
// instead of loading each triangle's own data from a random place.
struct MeshIndex::GridEntry {
  std::int32_t slot;
  float lower;   ///< distance from the cell's centre to the triangle, rounded down
  float ball[3]; ///< centre of a ball holding the triangle, relative to the cell's centre
  float radius;  ///< its radius, rounded up (and grown by the slack)
};

struct MeshIndex::Grid {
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

struct MeshIndex::GridState {
  std::once_flag once;
  std::unique_ptr<Grid> grid;
};

std::shared_ptr<MeshIndex::GridState> MeshIndex::make_grid_state() { return std::make_shared<GridState>(); }

const MeshIndex::Grid& MeshIndex::grid() const {
  std::call_once(grid_state_->once, [&] { grid_state_->grid = build_grid(); });
  return *grid_state_->grid;
}

CandidateGridStats MeshIndex::grid_stats() const {
  const Grid& g = grid();
  CandidateGridStats s;
  s.cell_mm = g.cell;
  s.cells = static_cast<std::size_t>(g.n[0] * g.n[1] * g.n[2]);
  s.listed_cells = g.listed.load();
  s.entries = g.entries.load();
  return s;
}

std::unique_ptr<MeshIndex::Grid> MeshIndex::build_grid() const {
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
const MeshIndex::Grid::Entry* MeshIndex::build_cell(const Grid& g, const Eigen::Vector3d& centre,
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

MeshPointResult MeshIndex::closest_point_near(const Eigen::Vector3d& p, std::int32_t hint) const {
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
[[gnu::flatten]] MeshPointResult MeshIndex::scan_cell(const Eigen::Vector3d& p, const Eigen::Vector3d& centre,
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

}  // namespace orthosim::spatial::detail
