#include "orthosim/resection/swept_volume.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <deque>
#include <limits>
#include <unordered_set>

#include <tbb/parallel_for.h>

#include "orthosim/core/error.hpp"

namespace orthosim::resection {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

double rotation_angle(const Eigen::Matrix3d& r) {
  const double c = std::clamp((r.trace() - 1.0) * 0.5, -1.0, 1.0);
  return std::acos(c);
}

}  // namespace

SweptPelvis::SweptPelvis(const collision::Body& pelvis, std::vector<std::vector<Eigen::Isometry3d>> sweeps,
                         const Eigen::Vector3d& femur_centre, double margin_mm)
    : pelvis_(pelvis), sweeps_(std::move(sweeps)), centre_(femur_centre), margin_(margin_mm) {
  // The advancement bound: between adjacent poses a femur point p moves (in pelvis coordinates)
  // by |ΔR (p − c) + Δ(pose·c)| ≤ φ·|p − c| + |Δ(pose·c)|, φ the relative rotation angle.
  for (const auto& sweep : sweeps_) {
    for (std::size_t k = 1; k < sweep.size(); ++k) {
      const Eigen::Matrix3d rel = sweep[k].linear() * sweep[k - 1].linear().transpose();
      step_angle_rad_ = std::max(step_angle_rad_, rotation_angle(rel));
      step_offset_mm_ = std::max(step_offset_mm_, (sweep[k] * centre_ - sweep[k - 1] * centre_).norm());
    }
  }
  // Rounding of the acos near 1 makes tiny angles inexact; never let the bound be zero.
  step_angle_rad_ = std::max(step_angle_rad_ * (1 + 1e-6), 1e-9);
}

std::size_t SweptPelvis::pose_count() const {
  std::size_t n = 0;
  for (const auto& s : sweeps_) n += s.size();
  return n;
}

double SweptPelvis::value(const Eigen::Vector3d& p, double lower, double upper, int* pose_of_min) const {
  // Work in pelvis-distance units: P = U + margin.
  const double lo = lower + margin_;
  const double hi = upper + margin_;
  const double step_bound = (p - centre_).norm() * step_angle_rad_ + step_offset_mm_ + 1e-9;
  // A bounded nearest-surface search is far cheaper than an unbounded one. Its "+inf" answer
  // means |P| > bound; the bound is chosen so that this can only mean "outside": P is never
  // below the previous value minus the motion since (advancement bound), and at the first pose
  // of a sweep (free of contact) a point near the femur is at most a few mm inside the pelvis.
  const double bound_later = std::max(std::abs(lo), std::abs(hi)) + step_bound + 1e-6;
  const double bound_first = std::max(hi, 0.0) + 6.0;
  double g = kInf;
  int arg = -1;
  int offset = 0;
  for (const auto& sweep : sweeps_) {
    const int n = static_cast<int>(sweep.size());
    double last = kInf;  // value (or bound) at the last evaluated pose
    int last_k = -1;
    int k = 0;
    while (k < n) {
      const double bound = last_k < 0 ? bound_first : bound_later;
      const double d_raw = pelvis_.signed_distance(sweep[static_cast<std::size_t>(k)] * p, bound).distance;
      const double d = std::isfinite(d_raw) ? d_raw : bound;  // ≥ bound (outside)
      if (std::isfinite(d_raw) && d_raw < g) {
        g = d_raw;
        arg = offset + k;
        if (g < lo) {
          if (pose_of_min) *pose_of_min = arg;
          // A membership test (lower ≥ upper) wants "below": report the value found.
          return lower >= upper ? g - margin_ : lower;
        }
      }
      last = d;
      last_k = k;
      // The next pose that could bring the value below c = min(g, hi).
      const double c = std::min(g, hi);
      int skip = 1;
      if (last > c) skip = std::max(1, static_cast<int>(std::floor((last - c) / step_bound)) + 1);
      if (lower >= upper && g < hi) break;  // pure membership test: done
      k += skip;
    }
    offset += n;
    if (lower >= upper && g < hi) break;
  }
  if (pose_of_min) *pose_of_min = g < hi ? arg : -1;
  if (!(g < hi)) return upper;
  return std::max(g - margin_, lower);
}

double SweptPelvis::exact(const Eigen::Vector3d& p, Eigen::Vector3d* gradient) const {
  const double step_bound = (p - centre_).norm() * step_angle_rad_ + step_offset_mm_ + 1e-9;
  double g = kInf;
  const Eigen::Isometry3d* best_pose = nullptr;
  collision::Body::SignedDistance best{};
  for (const auto& sweep : sweeps_) {
    const int n = static_cast<int>(sweep.size());
    int k = 0;
    while (k < n) {
      const Eigen::Isometry3d& pose = sweep[static_cast<std::size_t>(k)];
      const auto sd = pelvis_.signed_distance(pose * p);
      if (sd.distance < g) {
        g = sd.distance;
        best = sd;
        best_pose = &pose;
      }
      int skip = 1;
      if (sd.distance > g) skip = std::max(1, static_cast<int>(std::floor((sd.distance - g) / step_bound)) + 1);
      k += skip;
    }
  }
  if (gradient) {
    *gradient = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
    if (best_pose) {
      const Eigen::Vector3d x = *best_pose * p;
      Eigen::Vector3d n = x - best.closest;
      if (std::abs(g) > 1e-9 && n.norm() > 1e-12) {
        n /= g;  // ∇P = (x − closest) / P on both sides of the surface
      } else {
        const auto& m = pelvis_.mesh();
        n = m.scaled_normal(static_cast<std::size_t>(best.triangle));
      }
      *gradient = (best_pose->linear().transpose() * n).normalized();
    }
  }
  return g - margin_;
}

// ---------------------------------------------------------------------------------------------

std::uint64_t SweptField::key(std::int32_t bx, std::int32_t by, std::int32_t bz) {
  auto u = [](std::int32_t v) { return static_cast<std::uint64_t>(static_cast<std::uint32_t>(v + (1 << 20))) & 0x1FFFFF; };
  return (u(bx) << 42) | (u(by) << 21) | u(bz);
}

namespace {

std::int32_t floor_div(std::int32_t a, std::int32_t b) {
  std::int32_t q = a / b;
  if ((a % b != 0) && ((a < 0) != (b < 0))) --q;
  return q;
}

int local_index(std::int32_t i, std::int32_t j, std::int32_t k, const std::array<std::int32_t, 3>& o) {
  constexpr int B = SweptField::kBlock;
  return ((i - o[0]) * B + (j - o[1])) * B + (k - o[2]);
}

}  // namespace

float SweptField::s_at(std::int32_t i, std::int32_t j, std::int32_t k) const {
  const auto it = index.find(key(floor_div(i, kBlock), floor_div(j, kBlock), floor_div(k, kBlock)));
  if (it == index.end()) return static_cast<float>(band_mm);
  const Block& b = blocks[it->second];
  return b.s[static_cast<std::size_t>(local_index(i, j, k, b.origin))];
}

float SweptField::f_at(std::int32_t i, std::int32_t j, std::int32_t k) const {
  const auto it = index.find(key(floor_div(i, kBlock), floor_div(j, kBlock), floor_div(k, kBlock)));
  if (it == index.end()) return std::numeric_limits<float>::quiet_NaN();
  const Block& b = blocks[it->second];
  return b.f[static_cast<std::size_t>(local_index(i, j, k, b.origin))];
}

std::size_t SweptField::inside_voxel_count() const {
  std::size_t n = 0;
  for (const auto& b : blocks)
    for (float v : b.s) n += v < 0 ? 1 : 0;
  return n;
}

SweptField compute_swept_field(const collision::Body& femur, const SweptPelvis& u,
                               const Eigen::Vector3d& femur_centre, const SweptVolumeOptions& options) {
  (void)femur_centre;
  if (!(options.voxel_mm > 0) || !std::isfinite(options.voxel_mm))
    throw InputError("SweptVolumeOptions::voxel_mm", "must be a positive length in mm");
  if (!(options.band_voxels >= 1.5)) throw InputError("SweptVolumeOptions::band_voxels", "must be at least 1.5 voxels");
  constexpr int B = SweptField::kBlock;
  constexpr int kSuper = 4;  // blocks per super-block edge
  const double v = options.voxel_mm;
  SweptField field;
  field.voxel_mm = v;
  field.band_mm = options.band_voxels * v;
  field.margin_mm = options.margin_mm;
  const double band = field.band_mm;

  Eigen::AlignedBox3d box;
  for (const auto& p : femur.mesh().vertices) box.extend(p);
  box.min().array() -= band + 2 * v;
  box.max().array() += band + 2 * v;
  const double super_edge = kSuper * B * v;
  const Eigen::Vector3i smin = (box.min() / super_edge).array().floor().cast<int>();
  const Eigen::Vector3i smax = (box.max() / super_edge).array().floor().cast<int>();
  const Eigen::Vector3i scount = smax - smin + Eigen::Vector3i::Ones();

  std::atomic<std::uint64_t> femur_queries{0}, pelvis_queries{0};
  // A cube of edge e centred at c: every point is within e·√3/2 of c, and distance fields are
  // 1-Lipschitz, so a centre value beyond the band plus that half-diagonal settles the cube.
  auto cube_needed = [&](const Eigen::Vector3d& c, double half_diag) {
    femur_queries.fetch_add(1, std::memory_order_relaxed);
    const double f = femur.signed_distance(c).distance;
    if (!(f < half_diag + band)) return false;
    pelvis_queries.fetch_add(1, std::memory_order_relaxed);
    const double t = half_diag + band;
    return u.value(c, t, t) < t;
  };

  // Level 1: super-blocks (32 voxels).
  const std::size_t nsuper = static_cast<std::size_t>(scount.x()) * scount.y() * scount.z();
  std::vector<std::uint8_t> super_needed(nsuper, 0);
  const double super_half = 0.5 * std::sqrt(3.0) * super_edge;
  tbb::parallel_for(std::size_t{0}, nsuper, [&](std::size_t n) {
    const int x = static_cast<int>(n / (static_cast<std::size_t>(scount.y()) * scount.z()));
    const int y = static_cast<int>((n / scount.z()) % scount.y());
    const int z = static_cast<int>(n % scount.z());
    const Eigen::Vector3i s = smin + Eigen::Vector3i(x, y, z);
    // Voxel centres of the super-block span index s·32 … s·32+31: centre at (s·32 + 15.5)·v.
    const Eigen::Vector3d c = (s.cast<double>() * (kSuper * B) + Eigen::Vector3d::Constant(kSuper * B / 2.0 - 0.5)) * v;
    super_needed[n] = cube_needed(c, super_half) ? 1 : 0;
  });

  // Level 2: blocks (8 voxels) inside needed super-blocks.
  std::vector<std::array<std::int32_t, 3>> candidates;
  for (std::size_t n = 0; n < nsuper; ++n) {
    if (!super_needed[n]) continue;
    const int x = static_cast<int>(n / (static_cast<std::size_t>(scount.y()) * scount.z()));
    const int y = static_cast<int>((n / scount.z()) % scount.y());
    const int z = static_cast<int>(n % scount.z());
    const Eigen::Vector3i s = smin + Eigen::Vector3i(x, y, z);
    for (int a = 0; a < kSuper; ++a)
      for (int b = 0; b < kSuper; ++b)
        for (int c = 0; c < kSuper; ++c)
          candidates.push_back({s.x() * kSuper + a, s.y() * kSuper + b, s.z() * kSuper + c});
  }
  std::vector<std::uint8_t> block_needed(candidates.size(), 0);
  const double block_half = 0.5 * std::sqrt(3.0) * B * v;
  tbb::parallel_for(std::size_t{0}, candidates.size(), [&](std::size_t n) {
    const auto& b = candidates[n];
    const Eigen::Vector3d c = (Eigen::Vector3d(b[0], b[1], b[2]) * B + Eigen::Vector3d::Constant(B / 2.0 - 0.5)) * v;
    block_needed[n] = cube_needed(c, block_half) ? 1 : 0;
  });
  std::vector<std::array<std::int32_t, 3>> active;
  for (std::size_t n = 0; n < candidates.size(); ++n)
    if (block_needed[n]) active.push_back(candidates[n]);
  std::sort(active.begin(), active.end());

  // Level 3: every voxel of the needed blocks, exactly.
  field.blocks.resize(active.size());
  tbb::parallel_for(std::size_t{0}, active.size(), [&](std::size_t n) {
    SweptField::Block& blk = field.blocks[n];
    blk.origin = {active[n][0] * B, active[n][1] * B, active[n][2] * B};
    std::uint64_t fq = 0, pq = 0;
    for (int a = 0; a < B; ++a)
      for (int b = 0; b < B; ++b)
        for (int c = 0; c < B; ++c) {
          const Eigen::Vector3d p = Eigen::Vector3d(blk.origin[0] + a, blk.origin[1] + b, blk.origin[2] + c) * v;
          const std::size_t li = static_cast<std::size_t>((a * B + b) * B + c);
          ++fq;
          const double f = femur.signed_distance(p).distance;
          blk.f[li] = static_cast<float>(f);
          double s = f;
          if (f < band) {
            ++pq;
            s = std::max(f, u.value(p, -band, band));
          }
          blk.s[li] = static_cast<float>(std::clamp(s, -band, band));
        }
    femur_queries.fetch_add(fq, std::memory_order_relaxed);
    pelvis_queries.fetch_add(pq, std::memory_order_relaxed);
  });
  for (std::size_t n = 0; n < field.blocks.size(); ++n)
    field.index.emplace(SweptField::key(active[n][0], active[n][1], active[n][2]), static_cast<std::uint32_t>(n));
  field.evaluations_femur = static_cast<double>(femur_queries.load());
  field.evaluations_pelvis = static_cast<double>(pelvis_queries.load());
  return field;
}

std::vector<std::array<std::int32_t, 3>> blocks_covering(const Eigen::AlignedBox3d& box, double voxel_mm) {
  constexpr int B = SweptField::kBlock;
  std::vector<std::array<std::int32_t, 3>> blocks;
  if (box.isEmpty()) return blocks;
  // Voxel (i,j,k) is centred at (i,j,k)·voxel, so block b holds the centres b·B … b·B + B − 1.
  const Eigen::Vector3i lo = (box.min() / (B * voxel_mm)).array().floor().cast<int>();
  const Eigen::Vector3i hi = (box.max() / (B * voxel_mm)).array().floor().cast<int>();
  for (int x = lo.x(); x <= hi.x(); ++x)
    for (int y = lo.y(); y <= hi.y(); ++y)
      for (int z = lo.z(); z <= hi.z(); ++z) blocks.push_back({x, y, z});
  return blocks;
}

SweptField sample_field(std::vector<std::array<std::int32_t, 3>> blocks, double voxel_mm, double band_mm,
                        const FieldSample& sample) {
  constexpr int B = SweptField::kBlock;
  std::sort(blocks.begin(), blocks.end());
  blocks.erase(std::unique(blocks.begin(), blocks.end()), blocks.end());
  SweptField field;
  field.voxel_mm = voxel_mm;
  field.band_mm = band_mm;
  field.blocks.resize(blocks.size());
  tbb::parallel_for(std::size_t{0}, blocks.size(), [&](std::size_t n) {
    SweptField::Block& blk = field.blocks[n];
    blk.origin = {blocks[n][0] * B, blocks[n][1] * B, blocks[n][2] * B};
    for (int a = 0; a < B; ++a)
      for (int b = 0; b < B; ++b)
        for (int c = 0; c < B; ++c) {
          const Eigen::Vector3d p = Eigen::Vector3d(blk.origin[0] + a, blk.origin[1] + b, blk.origin[2] + c) * voxel_mm;
          const auto [s, f] = sample(p);
          const std::size_t li = static_cast<std::size_t>((a * B + b) * B + c);
          blk.s[li] = static_cast<float>(std::clamp(s, -band_mm, band_mm));
          blk.f[li] = static_cast<float>(f);
        }
  });
  for (std::size_t n = 0; n < blocks.size(); ++n)
    field.index.emplace(SweptField::key(blocks[n][0], blocks[n][1], blocks[n][2]), static_cast<std::uint32_t>(n));
  return field;
}

SweptField unite_fields(const SweptField& a, const SweptField& b) {
  if (a.blocks.empty()) return b;
  if (b.blocks.empty()) return a;
  if (a.voxel_mm != b.voxel_mm || a.band_mm != b.band_mm)
    throw InputError("resection fields", "a union needs the same voxel and band");
  constexpr int B = SweptField::kBlock;
  std::vector<std::array<std::int32_t, 3>> keys;
  for (const auto* fld : {&a, &b})
    for (const auto& blk : fld->blocks) keys.push_back({floor_div(blk.origin[0], B), floor_div(blk.origin[1], B), floor_div(blk.origin[2], B)});
  SweptField u = sample_field(keys, a.voxel_mm, a.band_mm, [&](const Eigen::Vector3d& p) {
    const Eigen::Vector3d q = p / a.voxel_mm;
    const std::int32_t i = static_cast<std::int32_t>(std::lround(q.x())), j = static_cast<std::int32_t>(std::lround(q.y())),
                       k = static_cast<std::int32_t>(std::lround(q.z()));
    const float fa = a.f_at(i, j, k);
    return std::pair<double, double>{std::min(a.s_at(i, j, k), b.s_at(i, j, k)), std::isnan(fa) ? b.f_at(i, j, k) : fa};
  });
  u.margin_mm = std::max(a.margin_mm, b.margin_mm);
  u.evaluations_femur = a.evaluations_femur + b.evaluations_femur;
  u.evaluations_pelvis = a.evaluations_pelvis + b.evaluations_pelvis;
  return u;
}

std::vector<VoxelRegion> label_regions(const SweptField& field) {
  constexpr int B = SweptField::kBlock;
  auto vkey = [](std::int32_t i, std::int32_t j, std::int32_t k) { return SweptField::key(i, j, k); };
  std::unordered_set<std::uint64_t> visited;
  std::vector<VoxelRegion> regions;
  const double v = field.voxel_mm;
  for (const auto& blk : field.blocks) {
    for (int a = 0; a < B; ++a)
      for (int b = 0; b < B; ++b)
        for (int c = 0; c < B; ++c) {
          const std::size_t li = static_cast<std::size_t>((a * B + b) * B + c);
          if (!(blk.s[li] < 0)) continue;
          const std::array<std::int32_t, 3> seed{blk.origin[0] + a, blk.origin[1] + b, blk.origin[2] + c};
          if (!visited.insert(vkey(seed[0], seed[1], seed[2])).second) continue;
          VoxelRegion region;
          std::deque<std::array<std::int32_t, 3>> queue{seed};
          while (!queue.empty()) {
            const auto q = queue.front();
            queue.pop_front();
            region.voxels.push_back(q);
            // 26-connectivity: a sliver joined to the rest only along a voxel edge or corner is
            // still one piece of bone (and one piece of the meshed surface).
            for (int dx = -1; dx <= 1; ++dx)
              for (int dy = -1; dy <= 1; ++dy)
                for (int dz = -1; dz <= 1; ++dz) {
                  if (!dx && !dy && !dz) continue;
                  const std::int32_t i = q[0] + dx, j = q[1] + dy, k = q[2] + dz;
                  if (!(field.s_at(i, j, k) < 0)) continue;
                  if (visited.insert(vkey(i, j, k)).second) queue.push_back({i, j, k});
                }
          }
          std::sort(region.voxels.begin(), region.voxels.end());
          Eigen::Vector3d sum = Eigen::Vector3d::Zero();
          for (const auto& q : region.voxels) {
            const Eigen::Vector3d p = field.centre_of(q[0], q[1], q[2]);
            sum += p;
            region.bbox.extend(p - Eigen::Vector3d::Constant(v / 2));
            region.bbox.extend(p + Eigen::Vector3d::Constant(v / 2));
            const double depth = -field.f_at(q[0], q[1], q[2]);
            if (depth > region.max_depth_mm) {
              region.max_depth_mm = depth;
              region.deepest_point = p;
            }
          }
          region.centroid = sum / static_cast<double>(region.voxels.size());
          regions.push_back(std::move(region));
        }
  }
  std::stable_sort(regions.begin(), regions.end(), [](const VoxelRegion& x, const VoxelRegion& y) {
    if (x.voxels.size() != y.voxels.size()) return x.voxels.size() > y.voxels.size();
    return x.voxels.front() < y.voxels.front();
  });
  return regions;
}

}  // namespace orthosim::resection
