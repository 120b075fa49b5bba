// Open3D lives only here (DESIGN.md: keep heavy headers behind small interfaces).
#include "orthosim/resection/seed_method.hpp"

#include <open3d/geometry/KDTreeSearchParam.h>
#include <open3d/geometry/PointCloud.h>
#include <open3d/geometry/TriangleMesh.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <numeric>

#include <tbb/parallel_for.h>

#include "orthosim/core/error.hpp"
#include "orthosim/mesh/checks.hpp"
#include "orthosim/mesh/measures.hpp"
#include "orthosim/mesh/weld.hpp"
#include "orthosim/spatial/point_mesh_query.hpp"

namespace orthosim::resection {

BallPivotingResult ball_pivoting_surface(const std::vector<Eigen::Vector3d>& cloud,
                                         const BallPivotingOptions& options) {
  BallPivotingResult out;
  if (cloud.size() < 4) return out;
  open3d::geometry::PointCloud pcd(cloud);
  auto down = options.downsample_mm > 0 ? pcd.VoxelDownSample(options.downsample_mm)
                                        : std::make_shared<open3d::geometry::PointCloud>(pcd);
  out.points = down->points_.size();
  if (out.points < 4) return out;
  const auto nn = down->ComputeNearestNeighborDistance();
  out.spacing_mm = std::accumulate(nn.begin(), nn.end(), 0.0) / static_cast<double>(nn.size());
  // Normals from the local plane of the 12 nearest points, oriented away from the centroid (the
  // resection volume is a compact bump, so its centroid is inside).
  down->EstimateNormals(open3d::geometry::KDTreeSearchParamKNN(12));
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const auto& p : down->points_) centroid += p;
  centroid /= static_cast<double>(down->points_.size());
  down->OrientNormalsTowardsCameraLocation(centroid);
  for (auto& n : down->normals_) n = -n;
  // Radii from the point spacing (Bernardini et al.: a ball slightly larger than the spacing,
  // then larger ones to bridge sparser parts).
  const double d = out.spacing_mm;
  out.radii_mm = {1.5 * d, 3.0 * d, 6.0 * d};
  auto mesh = open3d::geometry::TriangleMesh::CreateFromPointCloudBallPivoting(*down, out.radii_mm);
  if (options.smoothing_iterations > 0 && !mesh->triangles_.empty())
    mesh = mesh->FilterSmoothTaubin(options.smoothing_iterations);
  for (const auto& v : mesh->vertices_) out.mesh.vertices.push_back(v);
  for (const auto& t : mesh->triangles_) out.mesh.triangles.push_back({t.x(), t.y(), t.z()});
  if (!out.mesh.triangles.empty()) {
    mesh::weld(out.mesh, 0.0);
    // Ball pivoting keeps the input normals' side; make the majority face outward.
    double s = 0;
    for (std::size_t t = 0; t < out.mesh.triangles.size(); ++t) {
      const Eigen::Vector3d c = (out.mesh.corner(t, 0) + out.mesh.corner(t, 1) + out.mesh.corner(t, 2)) / 3.0;
      s += out.mesh.scaled_normal(t).dot(c - centroid);
    }
    if (s < 0)
      for (auto& t : out.mesh.triangles) std::swap(t[1], t[2]);
  }
  return out;
}

double winding_number(const mesh::TriangleMesh& m, const Eigen::Vector3d& p) {
  // Van Oosterom–Strackee solid angle of each triangle seen from p.
  double sum = 0;
  for (std::size_t t = 0; t < m.triangles.size(); ++t) {
    const Eigen::Vector3d a = m.corner(t, 0) - p, b = m.corner(t, 1) - p, c = m.corner(t, 2) - p;
    const double la = a.norm(), lb = b.norm(), lc = c.norm();
    const double num = a.dot(b.cross(c));
    const double den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
    sum += 2.0 * std::atan2(num, den);
  }
  return sum / (4.0 * M_PI);
}

namespace {

/// Signed distance to a closed-by-winding-number surface: magnitude from the closest point,
/// sign from the generalised winding number (inside when ≥ ½). It owns a copy of the surface:
/// the plan moves the ball-pivoting mesh into its details while this solid is still in use.
class WindingSolid {
 public:
  explicit WindingSolid(mesh::TriangleMesh s) : surface_(std::move(s)), query_(surface_, {}, {}, "seed surface") {}
  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* gradient) const {
    const auto c = query_.closest_point(p);
    const double d = std::sqrt(c.squared_distance);
    const bool inside = winding_number(surface_, p) >= 0.5;
    if (gradient) {
      Eigen::Vector3d g = p - c.point;
      if (g.norm() < 1e-12) g = surface_.scaled_normal(static_cast<std::size_t>(c.triangle));
      g.normalize();
      *gradient = inside ? Eigen::Vector3d(-g) : g;
    }
    return inside ? -d : d;
  }

 private:
  mesh::TriangleMesh surface_;  // declared before query_, which is built from it
  spatial::PointMeshQuery query_;
};

/// The femur minus a solid given only by its signed distance (the seed method's closed ball-
/// pivoting volume lies entirely inside the bone and shares its lid with the femur surface, so
/// carving vertices onto it finds none strictly inside): max(F, −u) re-sampled over the whole
/// femur surface at `voxel` and meshed watertight. Unlike carve(), this re-samples every facet.
mesh::TriangleMesh resample_difference(const collision::Body& femur, const WindingSolid& solid,
                                       const Eigen::AlignedBox3d& solid_box, double voxel) {
  constexpr int B = SweptField::kBlock;
  SweptField sf;
  sf.voxel_mm = voxel;
  sf.band_mm = 3 * voxel;
  Eigen::AlignedBox3d box;
  for (const auto& p : femur.mesh().vertices) box.extend(p);
  const Eigen::Vector3i lo = ((box.min().array() - 4 * voxel) / (B * voxel)).floor().cast<int>();
  const Eigen::Vector3i hi = ((box.max().array() + 4 * voxel) / (B * voxel)).floor().cast<int>();
  const Eigen::Vector3i n = hi - lo + Eigen::Vector3i::Ones();
  const std::size_t count = static_cast<std::size_t>(n.x()) * n.y() * n.z();
  const double half = 0.5 * std::sqrt(3.0) * B * voxel;
  std::vector<std::uint8_t> needed(count, 0);
  tbb::parallel_for(std::size_t{0}, count, [&](std::size_t i) {
    const int x = static_cast<int>(i / (static_cast<std::size_t>(n.y()) * n.z()));
    const int y = static_cast<int>((i / n.z()) % n.y());
    const int z = static_cast<int>(i % n.z());
    const Eigen::Vector3d c = ((lo + Eigen::Vector3i(x, y, z)).cast<double>() * B + Eigen::Vector3d::Constant(B / 2.0 - 0.5)) * voxel;
    needed[i] = std::isfinite(femur.signed_distance(c, half + sf.band_mm).distance) ? 1 : 0;
  });
  std::vector<std::array<std::int32_t, 3>> blocks;
  for (std::size_t i = 0; i < count; ++i) {
    if (!needed[i]) continue;
    const int x = static_cast<int>(i / (static_cast<std::size_t>(n.y()) * n.z()));
    const int y = static_cast<int>((i / n.z()) % n.y());
    const int z = static_cast<int>(i % n.z());
    blocks.push_back({lo.x() + x, lo.y() + y, lo.z() + z});
  }
  Eigen::AlignedBox3d near_solid = solid_box;
  near_solid.min().array() -= sf.band_mm + voxel;
  near_solid.max().array() += sf.band_mm + voxel;
  sf.blocks.resize(blocks.size());
  tbb::parallel_for(std::size_t{0}, blocks.size(), [&](std::size_t k) {
    auto& blk = sf.blocks[k];
    blk.origin = {blocks[k][0] * B, blocks[k][1] * B, blocks[k][2] * B};
    for (int a = 0; a < B; ++a)
      for (int b = 0; b < B; ++b)
        for (int c = 0; c < B; ++c) {
          const Eigen::Vector3d p = Eigen::Vector3d(blk.origin[0] + a, blk.origin[1] + b, blk.origin[2] + c) * voxel;
          double f = femur.signed_distance(p, half + sf.band_mm + voxel).distance;
          if (!std::isfinite(f)) f = sf.band_mm;  // far outside: the block's centre was near the band
          double s = f;
          if (f < sf.band_mm && near_solid.contains(p)) s = std::max(f, -solid(p, nullptr));
          const std::size_t li = static_cast<std::size_t>((a * B + b) * B + c);
          blk.s[li] = static_cast<float>(std::clamp(s, -sf.band_mm, sf.band_mm));
          blk.f[li] = static_cast<float>(f);
        }
  });
  for (std::size_t k = 0; k < blocks.size(); ++k)
    sf.index.emplace(SweptField::key(blocks[k][0], blocks[k][1], blocks[k][2]), static_cast<std::uint32_t>(k));
  return mesh_field(sf);
}

}  // namespace

SeedResection seed_resection(const collision::Body& pelvis_body, const collision::Body& femur_body,
                             const anatomy::HipFrames& frames, const std::vector<SeedSweep>& sweeps,
                             const SeedOptions& options) {
  SeedResection out;
  SeedDetails& details = out.details;
  std::vector<Eigen::Vector3d> cloud;
  collision::CollisionRequest rq;
  rq.mode = collision::NarrowPhase::seed;  // pelvis vertices against femur triangles (Fig. 5-8)
  rq.touching_threshold_mm = options.threshold_mm;
  rq.want_contacts = true;
  rq.max_contacts = 200000;
  std::vector<Eigen::Vector3d> pelvis_points;  // pelvis coordinates, for the closing projection
  std::vector<std::size_t> sweep_of_point;
  for (std::size_t si = 0; si < sweeps.size(); ++si) {
    const SeedSweep& s = sweeps[si];
    // θp: the first impinging 1° step (the dissertation's "pathologic angle", 3° in §5.3).
    std::vector<double> angles;
    for (double a = s.first_deg; a <= s.target_deg + 1e-9; a += options.step_deg) angles.push_back(a);
    if (angles.empty() || angles.back() < s.target_deg - 1e-9) angles.push_back(s.target_deg);
    out.poses.push_back(angles.size());
    for (double a : angles) {
      const Eigen::Isometry3d pf = frames.pelvis_from_femur(s.motion.at(a));
      const auto res = collision::collide(pelvis_body, femur_body, pf, rq);
      const Eigen::Isometry3d fp = pf.inverse();
      for (const auto& c : res.contacts) {
        // Both points of a collision: the femur's (its surface, the lid of the volume) and
        // the pelvis vertex (how deep the pelvis reaches at this increment).
        cloud.push_back(fp * c.point_on_femur);
        cloud.push_back(fp * c.point_on_pelvis);
        pelvis_points.push_back(c.point_on_pelvis);
        sweep_of_point.push_back(si);
      }
    }
  }
  details.collision_points = cloud.size();  // two per contact
  // Close the cone's hollow side (Fig. 5-15): every collision point, as a point of the pelvis,
  // placed at the end pose of its sweep. (The text says "back to the pathologic angle"; with
  // the femur rotating from θp to θt, the pose that puts those pelvis points on the far side
  // of the bone to remove is the final one — docs/resection.md discusses it.)
  for (std::size_t i = 0; i < pelvis_points.size(); ++i) {
    const SeedSweep& s = sweeps[sweep_of_point[i]];
    cloud.push_back(frames.pelvis_from_femur(s.motion.at(s.target_deg)).inverse() * pelvis_points[i]);
  }
  details.projected_points = pelvis_points.size();
  BallPivotingOptions bo;
  bo.smoothing_iterations = options.smoothing_iterations;
  bo.downsample_mm = std::max(0.3, options.voxel_mm);
  auto bpa = ball_pivoting_surface(cloud, bo);
  details.cloud_points = bpa.points;
  details.ball_radii_mm = bpa.radii_mm;
  details.bpa_triangles = bpa.mesh.triangles.size();
  details.bpa_boundary_edges = bpa.mesh.triangles.empty() ? 0 : mesh::check_mesh(bpa.mesh).boundary_edges;
  details.bpa_surface = bpa.mesh;
  if (bpa.mesh.triangles.empty()) return out;
  auto solid = std::make_shared<WindingSolid>(details.bpa_surface);
  out.solid = [solid](const Eigen::Vector3d& p, Eigen::Vector3d* g) { return (*solid)(p, g); };
  // The enclosed volume as a level set (voxel ≥ 0.4 mm: the winding number costs one pass over
  // the surface per sample), meshed watertight — the closed resection surface.
  const double v = std::max(0.4, options.voxel_mm);
  details.closure_voxel_mm = v;
  Eigen::AlignedBox3d box = mesh::bounding_box(details.bpa_surface);
  box.min().array() -= 4 * v;
  box.max().array() += 4 * v;
  out.field = sample_field(blocks_covering(box, v), v, 3 * v, [&](const Eigen::Vector3d& p) {
    // Only bone can be removed: the solid is clipped by the femur.
    const double f = femur_body.signed_distance(p).distance;
    return std::pair<double, double>{std::max((*solid)(p, nullptr), f), f};
  });
  out.femur_resected = resample_difference(femur_body, *solid, mesh::bounding_box(details.bpa_surface), v);
  return out;
}

}  // namespace orthosim::resection
