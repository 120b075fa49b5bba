// Open3D lives only here (DESIGN.md: keep heavy headers behind small interfaces).
#include "orthosim/resection/seed_method.hpp"

#include <open3d/geometry/KDTreeSearchParam.h>
#include <open3d/geometry/PointCloud.h>
#include <open3d/geometry/TriangleMesh.h>

#include <cmath>
#include <numeric>

#include "orthosim/core/error.hpp"
#include "orthosim/mesh/weld.hpp"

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

}  // namespace orthosim::resection
