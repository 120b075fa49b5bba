// OpenVDB behind LevelSet (level_set.hpp). The only translation unit of the library that
// includes OpenVDB for level sets.
#include "orthosim/mesh/level_set.hpp"

#include <openvdb/openvdb.h>
#include <openvdb/tools/Composite.h>
#include <openvdb/tools/GridTransformer.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/LevelSetFilter.h>
#include <openvdb/tools/LevelSetMeasure.h>
#include <openvdb/tools/LevelSetRebuild.h>
#include <openvdb/tools/LevelSetUtil.h>
#include <openvdb/tools/MeshToVolume.h>
#include <openvdb/tools/SignedFloodFill.h>
#include <openvdb/tools/VolumeToMesh.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <mutex>
#include <numeric>
#include <string>

#include <Eigen/Geometry>

#include "orthosim/core/error.hpp"

namespace orthosim::mesh {

struct LevelSet::Impl {
  openvdb::FloatGrid::Ptr grid;
  double voxel = 0.5;
  double half_width = 3.0;
};

namespace {

void initialise_openvdb() {
  static std::once_flag once;
  std::call_once(once, [] { openvdb::initialize(); });
}

openvdb::FloatGrid::Ptr make_grid(double voxel, double half_width) {
  initialise_openvdb();
  auto grid = openvdb::FloatGrid::create(static_cast<float>(voxel * half_width));
  grid->setTransform(openvdb::math::Transform::createLinearTransform(voxel));
  grid->setGridClass(openvdb::GRID_LEVEL_SET);
  return grid;
}

LevelSet wrap(openvdb::FloatGrid::Ptr grid, double voxel, double half_width) {
  LevelSet out;
  out.impl().grid = std::move(grid);
  out.impl().voxel = voxel;
  out.impl().half_width = half_width;
  return out;
}

void require_same_voxel(const LevelSet& a, const LevelSet& b, const char* op) {
  if (std::abs(a.voxel_size_mm() - b.voxel_size_mm()) > 1e-12 * a.voxel_size_mm()) {
    throw ComputationError(std::string("level set ") + op + ": voxel sizes differ (" +
                           std::to_string(a.voxel_size_mm()) + " vs " +
                           std::to_string(b.voxel_size_mm()) + " mm)");
  }
}

double mesh_signed_volume(const TriangleMesh& m) {
  double v = 0.0;
  for (std::size_t t = 0; t < m.triangle_count(); ++t) {
    v += m.corner(t, 0).dot(m.corner(t, 1).cross(m.corner(t, 2)));
  }
  return v / 6.0;
}

}  // namespace

LevelSet::LevelSet() : impl_(std::make_unique<Impl>()) {}
LevelSet::~LevelSet() = default;
LevelSet::LevelSet(const LevelSet& other) : impl_(std::make_unique<Impl>(*other.impl_)) {
  if (other.impl_->grid) impl_->grid = other.impl_->grid->deepCopy();
}
LevelSet& LevelSet::operator=(const LevelSet& other) {
  if (this != &other) {
    *impl_ = *other.impl_;
    if (other.impl_->grid) impl_->grid = other.impl_->grid->deepCopy();
  }
  return *this;
}
LevelSet::LevelSet(LevelSet&& other) noexcept : impl_(std::make_unique<Impl>()) {
  std::swap(impl_, other.impl_);
}
LevelSet& LevelSet::operator=(LevelSet&& other) noexcept {
  std::swap(impl_, other.impl_);
  return *this;
}

double LevelSet::voxel_size_mm() const { return impl_->voxel; }
double LevelSet::half_width_voxels() const { return impl_->half_width; }
bool LevelSet::empty() const { return !impl_->grid || impl_->grid->activeVoxelCount() == 0; }
std::size_t LevelSet::active_voxel_count() const {
  return impl_->grid ? static_cast<std::size_t>(impl_->grid->activeVoxelCount()) : 0;
}

double LevelSet::sample(const Eigen::Vector3d& p) const {
  if (!impl_->grid) return impl_->voxel * impl_->half_width;
  // A sampler per call keeps this const and thread-safe (accessors are not shared).
  openvdb::tools::GridSampler<openvdb::FloatGrid, openvdb::tools::BoxSampler> sampler(
      *impl_->grid);
  return static_cast<double>(sampler.wsSample(openvdb::Vec3d(p.x(), p.y(), p.z())));
}

double LevelSet::volume_mm3() const {
  if (empty()) return 0.0;
  return openvdb::tools::levelSetVolume(*impl_->grid, true);
}

Box3 LevelSet::bounding_box() const {
  Box3 box;
  if (empty()) return box;
  const openvdb::CoordBBox b = impl_->grid->evalActiveVoxelBoundingBox();
  const double h = impl_->voxel;
  box.min = Eigen::Vector3d(b.min().x(), b.min().y(), b.min().z()) * h;
  box.max = Eigen::Vector3d(b.max().x(), b.max().y(), b.max().z()) * h;
  return box;
}

LevelSet level_set_from_implicit(const ImplicitFunction& f, const Box3& bounds,
                                 const LevelSetOptions& options, double lipschitz) {
  const double h = options.voxel_size_mm;
  const double band = options.half_width_voxels * h;
  if (!(h > 0.0) || !(options.half_width_voxels >= 1.0)) {
    throw ComputationError("level set: voxel size and band must be positive");
  }
  auto grid = make_grid(h, options.half_width_voxels);
  constexpr int kLeaf = 8;  // FloatGrid leaf nodes are 8³ voxels.
  auto floor_div = [](int a, int b) { return (a >= 0) ? a / b : -((-a + b - 1) / b); };
  std::array<int, 3> lo{}, count{};
  for (int a = 0; a < 3; ++a) {
    const int i0 = static_cast<int>(std::floor(bounds.min[a] / h)) - 1;
    const int i1 = static_cast<int>(std::ceil(bounds.max[a] / h)) + 1;
    lo[a] = floor_div(i0, kLeaf);
    count[a] = floor_div(i1, kLeaf) - lo[a] + 1;
  }
  // Outermost voxel indices of the lattice: an inside voxel there means the box cuts the shape.
  std::array<int, 3> first{}, last{};
  for (int a = 0; a < 3; ++a) {
    first[a] = lo[a] * kLeaf;
    last[a] = (lo[a] + count[a]) * kLeaf - 1;
  }
  const std::size_t blocks =
      static_cast<std::size_t>(count[0]) * static_cast<std::size_t>(count[1]) * count[2];
  // Half diagonal of a block of 8 voxels (centre to a voxel centre at the far corner).
  const double half_diagonal = std::sqrt(3.0) * 0.5 * (kLeaf - 1) * h;
  struct Voxel {
    std::int32_t i, j, k;
    float value;
  };
  std::vector<std::vector<Voxel>> per_block(blocks);
  std::vector<char> touches_box(blocks, 0);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, blocks, 16),
                    [&](const tbb::blocked_range<std::size_t>& range) {
    for (std::size_t b = range.begin(); b != range.end(); ++b) {
      const int bx = lo[0] + static_cast<int>(b % static_cast<std::size_t>(count[0]));
      const int by = lo[1] + static_cast<int>((b / count[0]) % static_cast<std::size_t>(count[1]));
      const int bz = lo[2] + static_cast<int>(b / (static_cast<std::size_t>(count[0]) * count[1]));
      const Eigen::Vector3d centre =
          (Eigen::Vector3d(bx, by, bz) * kLeaf + Eigen::Vector3d::Constant(0.5 * (kLeaf - 1))) * h;
      const double fc = f(centre);
      if (std::abs(fc) - lipschitz * half_diagonal > band) {
        const bool boundary_block = bx == lo[0] || by == lo[1] || bz == lo[2] ||
                                    bx == lo[0] + count[0] - 1 || by == lo[1] + count[1] - 1 ||
                                    bz == lo[2] + count[2] - 1;
        if (boundary_block && fc < 0.0) touches_box[b] = 1;
        continue;
      }
      auto& out = per_block[b];
      for (int k = 0; k < kLeaf; ++k) {
        for (int j = 0; j < kLeaf; ++j) {
          for (int i = 0; i < kLeaf; ++i) {
            const int gi = bx * kLeaf + i, gj = by * kLeaf + j, gk = bz * kLeaf + k;
            const double v = f(Eigen::Vector3d(gi, gj, gk) * h);
            if (std::abs(v) < band) out.push_back({gi, gj, gk, static_cast<float>(v)});
            const bool on_boundary = gi == first[0] || gj == first[1] || gk == first[2] ||
                                     gi == last[0] || gj == last[1] || gk == last[2];
            if (on_boundary && v < 0.0) touches_box[b] = 1;
          }
        }
      }
    }
  });
  if (std::any_of(touches_box.begin(), touches_box.end(), [](char c) { return c != 0; })) {
    throw ComputationError("level set: the implicit shape reaches the sampling box");
  }
  auto accessor = grid->getAccessor();
  for (const auto& block : per_block) {
    for (const Voxel& v : block) accessor.setValueOn(openvdb::Coord(v.i, v.j, v.k), v.value);
  }
  openvdb::tools::signedFloodFill(grid->tree());
  return wrap(grid, h, options.half_width_voxels);
}

LevelSet level_set_from_mesh(const TriangleMesh& mesh, const LevelSetOptions& options,
                             const std::string& source) {
  if (mesh.triangle_count() == 0) throw InputError(source, "mesh has no triangles");
  initialise_openvdb();
  std::vector<openvdb::Vec3s> points;
  points.reserve(mesh.vertex_count());
  for (const auto& v : mesh.vertices) {
    points.emplace_back(static_cast<float>(v.x()), static_cast<float>(v.y()),
                        static_cast<float>(v.z()));
  }
  std::vector<openvdb::Vec3I> triangles;
  triangles.reserve(mesh.triangle_count());
  const auto n = static_cast<std::int64_t>(mesh.vertex_count());
  for (std::size_t t = 0; t < mesh.triangle_count(); ++t) {
    const auto& tri = mesh.triangles[t];
    for (int c = 0; c < 3; ++c) {
      if (tri[static_cast<std::size_t>(c)] < 0 || tri[static_cast<std::size_t>(c)] >= n) {
        throw InputError(source, "triangle " + std::to_string(t) + " has an out-of-range index");
      }
    }
    triangles.emplace_back(static_cast<openvdb::Index32>(tri[0]),
                           static_cast<openvdb::Index32>(tri[1]),
                           static_cast<openvdb::Index32>(tri[2]));
  }
  auto transform = openvdb::math::Transform::createLinearTransform(options.voxel_size_mm);
  auto grid = openvdb::tools::meshToLevelSet<openvdb::FloatGrid>(
      *transform, points, triangles, static_cast<float>(options.half_width_voxels));
  grid->setGridClass(openvdb::GRID_LEVEL_SET);
  return wrap(grid, options.voxel_size_mm, options.half_width_voxels);
}

namespace {
enum class Csg { kUnion, kDifference, kIntersection };

LevelSet csg(const LevelSet& a, const LevelSet& b, Csg op, const char* name) {
  require_same_voxel(a, b, name);
  const double h = a.voxel_size_mm();
  const double hw = std::max(a.half_width_voxels(), b.half_width_voxels());
  auto ga = a.impl().grid ? a.impl().grid->deepCopy() : make_grid(h, hw);
  auto gb = b.impl().grid ? b.impl().grid->deepCopy() : make_grid(h, hw);
  switch (op) {
    case Csg::kUnion: openvdb::tools::csgUnion(*ga, *gb); break;
    case Csg::kDifference: openvdb::tools::csgDifference(*ga, *gb); break;
    case Csg::kIntersection: openvdb::tools::csgIntersection(*ga, *gb); break;
  }
  return wrap(ga, h, a.half_width_voxels());
}
}  // namespace

LevelSet level_set_union(const LevelSet& a, const LevelSet& b) {
  return csg(a, b, Csg::kUnion, "union");
}
LevelSet level_set_difference(const LevelSet& a, const LevelSet& b) {
  return csg(a, b, Csg::kDifference, "difference");
}
LevelSet level_set_intersection(const LevelSet& a, const LevelSet& b) {
  return csg(a, b, Csg::kIntersection, "intersection");
}

LevelSet level_set_offset(const LevelSet& a, double distance_mm) {
  if (a.empty() || distance_mm == 0.0) return a;
  // levelSetRebuild meshes an iso-surface and re-voxelises it with a new band. First widen the
  // band so that it reaches |distance|, then take the iso-surface φ = distance as the new zero.
  const double h = a.voxel_size_mm();
  const auto wide = static_cast<float>(std::abs(distance_mm) / h + a.half_width_voxels() + 1.0);
  openvdb::FloatGrid::Ptr grid = openvdb::tools::levelSetRebuild(*a.impl().grid, 0.0f, wide);
  grid = openvdb::tools::levelSetRebuild(*grid, static_cast<float>(distance_mm),
                                         static_cast<float>(a.half_width_voxels()));
  grid->setGridClass(openvdb::GRID_LEVEL_SET);
  return wrap(grid, h, a.half_width_voxels());
}

std::vector<LevelSet> level_set_components(const LevelSet& a) {
  std::vector<LevelSet> out;
  if (a.empty()) return out;
  std::vector<openvdb::FloatGrid::Ptr> segments;
  openvdb::tools::segmentSDF(*a.impl().grid, segments);
  for (auto& g : segments) {
    g->setTransform(a.impl().grid->transform().copy());
    g->setGridClass(openvdb::GRID_LEVEL_SET);
    LevelSet piece = wrap(g, a.voxel_size_mm(), a.half_width_voxels());
    if (!piece.empty()) out.push_back(std::move(piece));
  }
  std::vector<double> volume(out.size());
  std::vector<Box3> box(out.size());
  for (std::size_t i = 0; i < out.size(); ++i) {
    volume[i] = out[i].volume_mm3();
    box[i] = out[i].bounding_box();
  }
  std::vector<std::size_t> order(out.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](std::size_t i, std::size_t j) {
    if (volume[i] != volume[j]) return volume[i] > volume[j];
    return std::lexicographical_compare(box[i].min.data(), box[i].min.data() + 3,
                                        box[j].min.data(), box[j].min.data() + 3);
  });
  std::vector<LevelSet> sorted;
  sorted.reserve(out.size());
  for (std::size_t i : order) sorted.push_back(std::move(out[i]));
  return sorted;
}

TriangleMesh level_set_to_mesh(const LevelSet& a) {
  TriangleMesh mesh;
  if (a.empty()) return mesh;
  std::vector<openvdb::Vec3s> points;
  std::vector<openvdb::Vec3I> triangles;
  std::vector<openvdb::Vec4I> quads;
  openvdb::tools::volumeToMesh(*a.impl().grid, points, triangles, quads, 0.0, 0.0, true);

  // Canonical vertex order (lexicographic by position) so that the output never depends on
  // the order in which OpenVDB's threads emitted points.
  std::vector<std::int32_t> order(points.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](std::int32_t i, std::int32_t j) {
    const auto& p = points[static_cast<std::size_t>(i)];
    const auto& q = points[static_cast<std::size_t>(j)];
    if (p.x() != q.x()) return p.x() < q.x();
    if (p.y() != q.y()) return p.y() < q.y();
    if (p.z() != q.z()) return p.z() < q.z();
    return i < j;
  });
  std::vector<std::int32_t> new_index(points.size());
  mesh.vertices.reserve(points.size());
  for (std::size_t n = 0; n < order.size(); ++n) {
    const auto& p = points[static_cast<std::size_t>(order[n])];
    new_index[static_cast<std::size_t>(order[n])] = static_cast<std::int32_t>(n);
    mesh.vertices.emplace_back(p.x(), p.y(), p.z());
  }
  auto idx = [&](openvdb::Index32 i) { return new_index[i]; };
  mesh.triangles.reserve(triangles.size() + 2 * quads.size());
  for (const auto& t : triangles) mesh.triangles.push_back({idx(t[0]), idx(t[1]), idx(t[2])});
  for (const auto& q : quads) {
    const std::array<std::int32_t, 4> v{idx(q[0]), idx(q[1]), idx(q[2]), idx(q[3])};
    auto pos = [&](int c) -> const Eigen::Vector3d& {
      return mesh.vertices[static_cast<std::size_t>(v[static_cast<std::size_t>(c)])];
    };
    // Split along the shorter diagonal: better-shaped triangles, and a deterministic choice
    // (ties go to the 0–2 diagonal).
    if ((pos(0) - pos(2)).squaredNorm() <= (pos(1) - pos(3)).squaredNorm()) {
      mesh.triangles.push_back({v[0], v[1], v[2]});
      mesh.triangles.push_back({v[0], v[2], v[3]});
    } else {
      mesh.triangles.push_back({v[0], v[1], v[3]});
      mesh.triangles.push_back({v[1], v[2], v[3]});
    }
  }
  // OpenVDB's winding depends on its conventions; we require outward (DESIGN.md: Mesh
  // orientation), so flip everything when the enclosed volume comes out negative.
  if (mesh_signed_volume(mesh) < 0.0) {
    for (auto& t : mesh.triangles) std::swap(t[1], t[2]);
  }
  // Canonical triangle order: rotate each so its smallest index comes first (keeps winding),
  // then sort.
  for (auto& t : mesh.triangles) {
    const auto m = std::min_element(t.begin(), t.end()) - t.begin();
    std::rotate(t.begin(), t.begin() + m, t.end());
  }
  std::sort(mesh.triangles.begin(), mesh.triangles.end());
  return mesh;
}

}  // namespace orthosim::mesh
