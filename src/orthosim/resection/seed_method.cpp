#include "orthosim/resection/seed_method.hpp"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <unordered_map>
#include <unordered_set>

#include <fmt/format.h>
#include <tbb/parallel_for.h>

#include "orthosim/core/error.hpp"
#include "orthosim/mesh/measures.hpp"
#include "orthosim/resection/ball_pivoting.hpp"
#include "orthosim/spatial/point_mesh_query.hpp"

namespace orthosim::resection {
namespace {

struct SeedSample {
  Eigen::Vector3d p;  ///< femur coordinates
  Eigen::Vector3d n;  ///< outward normal of the sampled surface, femur coordinates
  bool on_femur;      ///< a lid sample (else the pelvis bottom)
  bool rim;           ///< where the patch ends (the crease between lid and bottom)
};

/// What bounds a patch: `value(p)` < 0 inside (femur coordinates, about a distance near 0), and
/// the outward normal of the other surface there (the one that ends the patch), for rim points.
struct SeedPatchTest {
  std::function<double(const Eigen::Vector3d&)> value;
  std::function<Eigen::Vector3d(const Eigen::Vector3d&)> other_normal;  ///< empty: no rim points
};

/// The patch of a mesh's surface inside a region, grown over edge-adjacent triangles from
/// `seeds`: a triangle is sampled on a barycentric grid of step ≤ `step` (corners and edges
/// included; the spacing filter removes what neighbours repeat) and keeps the grid points
/// inside; the neighbours of a seed or of a triangle with a point inside are visited next, so
/// each triangle is sampled once. Where a grid segment crosses the patch's end, the crossing
/// (bisection) is a rim point whose normal bisects the two surfaces' normals: ball pivoting
/// with the meshes' normals alone cannot turn the crease between lid and bottom (the facets
/// there would face away from one side's normals). Points and normals are mapped by
/// `to_femur` and moved by `offset` along the facet's normal. Breadth-first by waves, each wave in parallel; the output order is deterministic.
std::vector<SeedSample> seed_grow_patch(const collision::Body& body, const std::vector<std::int32_t>& seeds,
                                        const Eigen::Isometry3d& to_femur, double offset, double step,
                                        const SeedPatchTest& test, bool on_femur, std::size_t* triangles_sampled) {
  const auto& m = body.mesh();
  const auto& topo = body.topology();
  std::vector<std::uint8_t> visited(m.triangles.size(), 0);
  std::vector<std::uint8_t> is_seed(m.triangles.size(), 0);
  std::vector<std::int32_t> frontier;
  for (auto t : seeds) {
    if (t < 0 || static_cast<std::size_t>(t) >= m.triangles.size() || visited[static_cast<std::size_t>(t)]) continue;
    visited[static_cast<std::size_t>(t)] = is_seed[static_cast<std::size_t>(t)] = 1;
    frontier.push_back(t);
  }
  std::sort(frontier.begin(), frontier.end());
  std::vector<SeedSample> out;
  std::size_t sampled = 0;
  while (!frontier.empty()) {
    std::vector<std::vector<SeedSample>> kept(frontier.size());
    std::vector<std::uint8_t> any_inside(frontier.size(), 0);
    tbb::parallel_for(std::size_t{0}, frontier.size(), [&](std::size_t i) {
      const auto t = static_cast<std::size_t>(frontier[i]);
      Eigen::Vector3d a = to_femur * m.corner(t, 0), b = to_femur * m.corner(t, 1), c = to_femur * m.corner(t, 2);
      const Eigen::Vector3d sn = (b - a).cross(c - a);
      if (!(sn.norm() > 0)) return;  // degenerate: its neighbours are reached through the others
      const Eigen::Vector3d n = sn.normalized();
      a += offset * n;
      b += offset * n;
      c += offset * n;
      const double longest = std::max({(b - a).norm(), (c - b).norm(), (a - c).norm()});
      const int g = std::max(1, static_cast<int>(std::ceil(longest / step)));
      auto at = [&](int u, int v) { return Eigen::Vector3d(a + (b - a) * (static_cast<double>(u) / g) + (c - a) * (static_cast<double>(v) / g)); };
      // Row u holds v = 0 .. g − u.
      std::vector<double> val;
      std::vector<int> row(static_cast<std::size_t>(g) + 2, 0);
      for (int u = 0; u <= g; ++u) {
        row[static_cast<std::size_t>(u) + 1] = row[static_cast<std::size_t>(u)] + (g - u + 1);
        for (int v = 0; u + v <= g; ++v) {
          const Eigen::Vector3d p = at(u, v);
          const double f = test.value(p);
          val.push_back(f);
          if (f < 0) kept[i].push_back({p, n, on_femur, false});
        }
      }
      if (kept[i].empty()) return;
      any_inside[i] = 1;
      if (!test.other_normal) return;
      auto value_at = [&](int u, int v) { return val[static_cast<std::size_t>(row[static_cast<std::size_t>(u)] + v)]; };
      auto crossing = [&](int u0, int v0, int u1, int v1) {
        const double f0 = value_at(u0, v0), f1 = value_at(u1, v1);
        if ((f0 < 0) == (f1 < 0)) return;
        Eigen::Vector3d in = f0 < 0 ? at(u0, v0) : at(u1, v1), outp = f0 < 0 ? at(u1, v1) : at(u0, v0);
        for (int it = 0; it < 10; ++it) {
          const Eigen::Vector3d mid = 0.5 * (in + outp);
          (test.value(mid) < 0 ? in : outp) = mid;
        }
        const Eigen::Vector3d q = 0.5 * (in + outp);
        const Eigen::Vector3d bis = n + test.other_normal(q);
        kept[i].push_back({q, bis.norm() > 1e-6 ? Eigen::Vector3d(bis.normalized()) : n, on_femur, true});
      };
      for (int u = 0; u <= g; ++u)
        for (int v = 0; u + v <= g; ++v) {
          if (u + v + 1 <= g) {
            crossing(u, v, u + 1, v);
            crossing(u, v, u, v + 1);
            crossing(u + 1, v, u, v + 1);
          }
        }
    });
    sampled += frontier.size();
    std::vector<std::int32_t> next;
    for (std::size_t i = 0; i < frontier.size(); ++i) {
      const auto t = static_cast<std::size_t>(frontier[i]);
      if (!any_inside[i] && !is_seed[t]) continue;
      out.insert(out.end(), kept[i].begin(), kept[i].end());
      for (int k = 0; k < 3; ++k) {
        const std::int32_t nb = topo.edge_neighbour[t][static_cast<std::size_t>(k)];
        if (nb < 0 || visited[static_cast<std::size_t>(nb)]) continue;
        visited[static_cast<std::size_t>(nb)] = 1;
        next.push_back(nb);
      }
    }
    std::sort(next.begin(), next.end());
    frontier = std::move(next);
  }
  if (triangles_sampled) *triangles_sampled = sampled;
  return out;
}

/// Keeps, in order, each sample farther than `min_distance` from every sample kept before it
/// (a hash grid of that cell size): the same spacing on both bones, no point twice.
std::vector<SeedSample> seed_space_samples(const std::vector<SeedSample>& in, double min_distance) {
  const double inv = 1.0 / min_distance;
  const double r2 = min_distance * min_distance;
  auto cell_key = [](std::int64_t x, std::int64_t y, std::int64_t z) {
    return (static_cast<std::uint64_t>(x & 0x1FFFFF) << 42) | (static_cast<std::uint64_t>(y & 0x1FFFFF) << 21) |
           static_cast<std::uint64_t>(z & 0x1FFFFF);
  };
  std::unordered_map<std::uint64_t, std::vector<std::uint32_t>> grid;
  std::vector<SeedSample> out;
  for (const auto& s : in) {
    const Eigen::Vector3d q = s.p * inv;
    const auto x = static_cast<std::int64_t>(std::floor(q.x())), y = static_cast<std::int64_t>(std::floor(q.y())),
               z = static_cast<std::int64_t>(std::floor(q.z()));
    bool near = false;
    for (std::int64_t dx = -1; dx <= 1 && !near; ++dx)
      for (std::int64_t dy = -1; dy <= 1 && !near; ++dy)
        for (std::int64_t dz = -1; dz <= 1 && !near; ++dz) {
          const auto it = grid.find(cell_key(x + dx, y + dy, z + dz));
          if (it == grid.end()) continue;
          for (auto k : it->second)
            if ((out[k].p - s.p).squaredNorm() < r2) {
              near = true;
              break;
            }
        }
    if (near) continue;
    grid[cell_key(x, y, z)].push_back(static_cast<std::uint32_t>(out.size()));
    out.push_back(s);
  }
  return out;
}

/// The solid to remove: the closed fitted surface grown by `dilation`, for the planner's carve.
/// Outside it the value is the exact signed distance to the grown solid. Inside, it is minus the
/// distance along the femur's inward normal (at the femur point closest to p) to the grown
/// solid's boundary, with that direction reversed as the gradient: the carve moves every femur
/// vertex inside along the gradient by the value, so a vertex of the lid goes down through the
/// bone onto the grown bottom — the nearest boundary of a solid whose lid lies on the femur
/// surface is the grown lid just outside the bone, and projecting onto it would push bone out.
/// Both branches have the same zero set. Refers to `femur`, which must outlive it; owns its
/// surface (the plan moves the fitted mesh into its details while this solid is in use).
class SeedSolid {
 public:
  SeedSolid(mesh::TriangleMesh surface, double dilation, const collision::Body& femur)
      : surface_(std::move(surface)), body_(collision::make_body(surface_, {})), femur_(femur), dilation_(dilation) {
    (void)body_->topology();  // built once here, not by the first of many parallel queries
  }
  /// Exact signed distance to the grown solid.
  double grown(const Eigen::Vector3d& p, Eigen::Vector3d* gradient = nullptr) const {
    const auto sd = body_->signed_distance(p);
    if (gradient) {
      Eigen::Vector3d g = p - sd.closest;
      if (std::abs(sd.distance) > 1e-9 && g.norm() > 1e-12) {
        g /= sd.distance;  // ∇d = (p − closest) / d on both sides
      } else {
        g = surface_.scaled_normal(static_cast<std::size_t>(sd.triangle));
      }
      *gradient = g.normalized();
    }
    return sd.distance - dilation_;
  }

  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* gradient) const {
    const double g0 = grown(p, gradient);
    if (g0 >= 0) return g0;
    const auto fs = femur_.signed_distance(p);
    if (fs.triangle < 0) return g0;
    const Eigen::Vector3d down = -femur_.mesh().scaled_normal(static_cast<std::size_t>(fs.triangle)).normalized();
    // Sphere tracing from inside: a step of |grown| never crosses the boundary.
    double t = 0;
    for (int it = 0; it < 400; ++it) {
      const double v = grown(p + t * down);
      if (v >= -1e-6) break;
      t += -v;
    }
    if (gradient) *gradient = down;  // the value rises to 0 along it
    return -t;
  }

 private:
  mesh::TriangleMesh surface_;  // declared before the body built from it
  std::shared_ptr<const collision::Body> body_;
  const collision::Body& femur_;
  double dilation_;
};

}  // namespace

SeedResection seed_resection(const collision::Body& pelvis_body, const collision::Body& femur_body,
                             const anatomy::HipFrames& frames, const std::vector<SeedSweep>& sweeps,
                             const SeedOptions& options) {
  if (!(options.step_deg > 0) || !std::isfinite(options.step_deg))
    throw InputError("seed method", fmt::format("the increment must be > 0°, got {}", options.step_deg));
  if (!(options.sample_spacing_mm > 0) || !std::isfinite(options.sample_spacing_mm))
    throw InputError("seed method", fmt::format("the sample spacing must be > 0 mm, got {}", options.sample_spacing_mm));
  if (!(options.voxel_mm > 0) || !(options.threshold_mm >= 0))
    throw InputError("seed method", "the voxel must be > 0 mm and the threshold ≥ 0 mm");
  SeedResection out;
  SeedDetails& details = out.details;
  const double h = options.sample_spacing_mm;
  details.sample_spacing_mm = h;

  // --- 1. Contacts at the increments (Fig. 5-14): the triangles of both bones that touch -----
  collision::CollisionRequest rq;
  rq.mode = collision::NarrowPhase::exact;  // every touching triangle pair, edge crossings included
  rq.touching_threshold_mm = options.threshold_mm;
  rq.want_contacts = true;
  rq.max_contacts = std::numeric_limits<std::size_t>::max();
  std::vector<std::int32_t> lid_seeds;
  struct Increment {
    double angle_deg = 0;
    Eigen::Isometry3d pelvis_from_femur;
    std::vector<std::int32_t> pelvis_seeds;  ///< pelvis triangles in contact
  };
  std::vector<std::vector<Increment>> increments(sweeps.size());
  std::vector<std::vector<Eigen::Isometry3d>> membership_poses(sweeps.size());
  for (std::size_t si = 0; si < sweeps.size(); ++si) {
    const SeedSweep& s = sweeps[si];
    // θp: the first impinging step (the dissertation's "pathologic angle", 3° in §5.3).
    std::vector<double> angles;
    for (double a = s.first_deg; a <= s.target_deg + 1e-9; a += options.step_deg) angles.push_back(a);
    if (angles.empty() || angles.back() < s.target_deg - 1e-9) angles.push_back(s.target_deg);
    out.poses.push_back(angles.size());
    // The step before the first impinging one is free of contact: it starts the membership
    // sweep (SweptPelvis's advancement bound) and the validation between increments.
    angles.insert(angles.begin(), angles.front() - options.step_deg);
    for (std::size_t k = 0; k < angles.size(); ++k) {
      Increment inc;
      inc.angle_deg = angles[k];
      inc.pelvis_from_femur = frames.pelvis_from_femur(s.motion.at(angles[k]));
      if (k > 0) {
        const auto res = collision::collide(pelvis_body, femur_body, inc.pelvis_from_femur, rq);
        details.collision_points += 2 * res.contacts.size();
        for (const auto& c : res.contacts) {
          lid_seeds.push_back(c.femur_triangle);
          inc.pelvis_seeds.push_back(c.pelvis_triangle);
        }
      }
      membership_poses[si].push_back(inc.pelvis_from_femur);
      increments[si].push_back(std::move(inc));
    }
  }
  if (lid_seeds.empty()) return out;  // nothing touches: the planner reports it

  // --- 2. The boundary, sampled at one spacing on both bones ---------------------------------
  // Membership in the pelvis at some increment: min_k P(pose_k · p) (swept_volume.hpp).
  // The pelvis grown by the touching threshold t: what the closed loop must clear is every femur
  // point within t of the pelvis at some pose, so both boundaries are those of F ∩ (P ⊕ t) —
  // the lid reaches as far as the pelvis comes within t (a grazing contact touches a wide, thin
  // zone that growing the fitted solid by t afterwards would not reach), the bottom is the
  // pelvis surface moved out by t.
  const double t_mm = options.threshold_mm;
  const SweptPelvis swept(pelvis_body, membership_poses, frames.head_centre_mm, t_mm);
  // Values are needed exactly only near 0 (bisection); the sweep skips poses farther than this.
  const double clamp = 0.5 * h;
  const double grid_step = 0.6 * h;
  auto femur_value = [&](const Eigen::Vector3d& p) {
    const double f = femur_body.signed_distance(p, 30.0).distance;
    return std::isfinite(f) ? f : 30.0;  // +inf: farther than 30 mm, outside
  };
  auto femur_normal = [&](const Eigen::Vector3d& p) {
    const auto sd = femur_body.signed_distance(p, 30.0);
    if (sd.triangle < 0) return Eigen::Vector3d(Eigen::Vector3d::Zero());
    return Eigen::Vector3d(femur_body.mesh().scaled_normal(static_cast<std::size_t>(sd.triangle)).normalized());
  };
  auto pelvis_normal = [](const SweptPelvis& u, const Eigen::Vector3d& p) {
    Eigen::Vector3d g;
    u.exact(p, &g);
    return g.allFinite() ? g : Eigen::Vector3d(Eigen::Vector3d::Zero());
  };
  // The lid: the femur surface inside the pelvis at some increment; it ends where the pelvis
  // surface crosses it.
  std::size_t lid_triangles = 0;
  SeedPatchTest lid_test{[&](const Eigen::Vector3d& p) { return swept.value(p, -clamp, clamp); },
                         [&](const Eigen::Vector3d& p) { return pelvis_normal(swept, p); }};
  auto lid = seed_grow_patch(femur_body, lid_seeds, Eigen::Isometry3d::Identity(), 0.0, grid_step, lid_test, true, &lid_triangles);
  details.lid_triangles = lid_triangles;
  // The bottom: the pelvis surface of every increment inside the femur, kept where no other
  // increment's pelvis covers it — the envelope of the stacked pelvis positions. (At the end
  // pose this is the dissertation's projection of the collision points onto the cone's hollow
  // side; the earlier increments add the groove that the pelvis's nearest edge cuts on its
  // way, which the end pose alone does not cover.)
  std::vector<SeedSample> bottom;
  for (std::size_t si = 0; si < sweeps.size(); ++si)
    for (std::size_t k = 0; k < increments[si].size(); ++k) {
      const auto& inc = increments[si][k];
      if (inc.pelvis_seeds.empty()) continue;
      // Every increment but this one.
      std::vector<std::vector<Eigen::Isometry3d>> others;
      for (std::size_t sj = 0; sj < sweeps.size(); ++sj) {
        const auto& poses = membership_poses[sj];
        if (sj != si) {
          others.push_back(poses);
          continue;
        }
        if (k > 0) others.emplace_back(poses.begin(), poses.begin() + static_cast<std::ptrdiff_t>(k));
        if (k + 1 < poses.size()) others.emplace_back(poses.begin() + static_cast<std::ptrdiff_t>(k) + 1, poses.end());
      }
      const SweptPelvis other(pelvis_body, std::move(others), frames.head_centre_mm, t_mm);
      auto bottom_value = [&](const Eigen::Vector3d& p) {
        const double f = femur_value(p);
        if (f >= 0) return f;  // outside the bone: the sign is all that matters
        return std::max(f, -other.value(p, -clamp, clamp));
      };
      SeedPatchTest test{bottom_value, [&](const Eigen::Vector3d& p) {
                           return femur_value(p) >= -other.value(p, -clamp, clamp) ? femur_normal(p) : pelvis_normal(other, p);
                         }};
      std::size_t sampled = 0;
      auto part = seed_grow_patch(pelvis_body, inc.pelvis_seeds, inc.pelvis_from_femur.inverse(), t_mm, grid_step, test,
                                  false, &sampled);
      details.bottom_triangles += sampled;
      bottom.insert(bottom.end(), part.begin(), part.end());
    }
  // The spacing filter over both sets, rim points first, then the lid, then the bottom: near the
  // rim, where lid and bottom meet, the first kept point stands for both.
  std::vector<SeedSample> all;
  for (int pass = 0; pass < 3; ++pass)
    for (const auto* set : {&lid, &bottom})
      for (const auto& x : *set)
        if ((pass == 0 && x.rim) || (pass == 1 && !x.rim && x.on_femur) || (pass == 2 && !x.rim && !x.on_femur)) all.push_back(x);
  const double min_distance = 0.75 * h;
  const auto cloud = seed_space_samples(all, min_distance);
  details.lid_points = static_cast<std::size_t>(
      std::count_if(cloud.begin(), cloud.end(), [](const SeedSample& x) { return x.on_femur; }));
  details.projected_points = cloud.size() - details.lid_points;
  details.cloud_points = cloud.size();
  if (details.lid_points == 0 || details.projected_points == 0) return out;

  // --- 3. Ball pivoting, checked closure, smoothing (Fig. 5-17) ------------------------------
  // The filter leaves every candidate within 0.75 h of a kept sample and candidates lie on a
  // grid of step 0.6 h (any surface point within 0.6 h/√3 of one), so every surface point is
  // within ≈ 1.1 h of a sample: a ball of 1.25 h rests on the sampling's Delaunay triangles; 2 h and
  // 3 h bridge what the rim's crease leaves.
  std::vector<Eigen::Vector3d> points, normals;
  points.reserve(cloud.size());
  normals.reserve(cloud.size());
  for (const auto& s : cloud) {
    points.push_back(s.p);
    normals.push_back(s.n);
  }
  BallPivotingOptions bo;
  bo.radii_mm = {1.25 * h, 2.0 * h, 3.0 * h};
  bo.smoothing_iterations = options.smoothing_iterations;
  bo.max_hole_perimeter_mm = options.max_hole_spacings * h;
  auto bpa = ball_pivoting_surface(points, normals, bo);
  details.ball_radii_mm = bo.radii_mm;
  details.bpa_triangles = bpa.bpa_triangles;
  details.bpa_boundary_edges = bpa.bpa_boundary_edges;
  details.non_manifold_triangles_removed = bpa.non_manifold_triangles_removed;
  details.holes_filled = bpa.holes_filled;
  details.largest_hole_perimeter_mm = bpa.largest_hole_perimeter_mm;
  details.fill_area_mm2 = bpa.fill_area_mm2;
  details.surface_area_mm2 = bpa.area_mm2;
  details.closed = true;  // ball_pivoting_surface throws otherwise
  details.closure = bpa.holes_filled == 0 && bpa.non_manifold_triangles_removed == 0
                        ? "closed as pivoted"
                        : fmt::format("repaired: {} non-manifold facets removed, {} holes filled ({:.1f} mm2)",
                                      bpa.non_manifold_triangles_removed, bpa.holes_filled, bpa.fill_area_mm2);
  details.surface_volume_mm3 = mesh::signed_volume(bpa.mesh);

  // --- 4. Dilation by the threshold plus the reconstruction error ---------------------------
  // The reconstruction error: how far boundary points lie outside the fitted surface — the
  // samples themselves (what smoothing and the fans moved) and the pelvis surface inside the
  // femur half-way between increments (what the 1° stacking leaves between its contours).
  std::vector<Eigen::Vector3d> validation;
  for (const auto& c : cloud) validation.push_back(c.p);
  for (std::size_t si = 0; si < sweeps.size(); ++si) {
    const SeedSweep& s = sweeps[si];
    const auto& incs = increments[si];
    for (std::size_t k = 0; k + 1 < incs.size(); ++k) {
      std::vector<std::int32_t> seeds = incs[k].pelvis_seeds;
      seeds.insert(seeds.end(), incs[k + 1].pelvis_seeds.begin(), incs[k + 1].pelvis_seeds.end());
      if (seeds.empty()) continue;
      const double mid_deg = 0.5 * (incs[k].angle_deg + incs[k + 1].angle_deg);
      const Eigen::Isometry3d mid = frames.pelvis_from_femur(s.motion.at(mid_deg));
      std::size_t sampled = 0;
      const SeedPatchTest inside_femur{femur_value, {}};
      for (const auto& v : seed_grow_patch(pelvis_body, seeds, mid.inverse(), t_mm, grid_step, inside_femur, false, &sampled))
        validation.push_back(v.p);
    }
  }
  details.validation_points = validation.size();
  auto solid = std::make_shared<SeedSolid>(bpa.mesh, 0.0, femur_body);
  std::vector<double> outside(validation.size(), 0.0);
  tbb::parallel_for(std::size_t{0}, validation.size(),
                    [&](std::size_t i) { outside[i] = std::max(0.0, solid->grown(validation[i])); });
  details.reconstruction_error_mm = *std::max_element(outside.begin(), outside.end());
  // The threshold is in the sampled boundary already (the pelvis grown by t); the fit is grown
  // by its measured error.
  details.dilation_mm = options.threshold_mm + details.reconstruction_error_mm;
  solid = std::make_shared<SeedSolid>(bpa.mesh, details.reconstruction_error_mm, femur_body);
  details.bpa_surface = std::move(bpa.mesh);
  out.solid = [solid](const Eigen::Vector3d& p, Eigen::Vector3d* g) { return (*solid)(p, g); };

  // --- 5. The resection field S = max(solid, F) around the solid -------------------------------
  const double v = options.voxel_mm;
  const double band = 3 * v;
  details.closure_voxel_mm = v;
  Eigen::AlignedBox3d box = mesh::bounding_box(details.bpa_surface);
  box.min().array() -= details.dilation_mm + 4 * v;
  box.max().array() += details.dilation_mm + 4 * v;
  auto blocks = blocks_covering(box, v);
  {
    // Only blocks that can hold a voxel with S inside the band (1-Lipschitz bound at the centre).
    constexpr int B = SweptField::kBlock;
    const double half = 0.5 * std::sqrt(3.0) * (B - 1) * v;
    std::vector<std::uint8_t> keep(blocks.size(), 0);
    tbb::parallel_for(std::size_t{0}, blocks.size(), [&](std::size_t k) {
      const Eigen::Vector3d c = (Eigen::Vector3d(blocks[k][0], blocks[k][1], blocks[k][2]) * B +
                                 Eigen::Vector3d::Constant((B - 1) / 2.0)) * v;
      keep[k] = solid->grown(c) < half + band ? 1 : 0;
    });
    std::vector<std::array<std::int32_t, 3>> kept;
    for (std::size_t k = 0; k < blocks.size(); ++k)
      if (keep[k]) kept.push_back(blocks[k]);
    blocks = std::move(kept);
  }
  out.field = sample_field(std::move(blocks), v, band, [&](const Eigen::Vector3d& p) {
    // Only bone can be removed: the solid is clipped by the femur.
    const double f = femur_body.signed_distance(p).distance;
    return std::pair<double, double>{std::max(solid->grown(p), f), f};
  });
  out.field->margin_mm = details.dilation_mm;
  return out;
}

}  // namespace orthosim::resection
