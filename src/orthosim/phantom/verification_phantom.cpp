// Verification phantom (§5.2, Fig. 5-9) and the in-silico Tables 5-2 and 5-3.
#include "orthosim/phantom/verification_phantom.hpp"

#include <cmath>
#include <string>

#include "orthosim/collision/collision.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/core/random.hpp"

namespace orthosim::phantom {
namespace {

constexpr double kPi = 3.14159265358979323846;

/// Closed capped tube from z0 to z1 along +z, rings about 1 mm apart (short edges, §5.2).
void append_tube(mesh::TriangleMesh& m, double r, double z0, double z1, int segments) {
  const int rings = std::max(1, static_cast<int>(std::ceil((z1 - z0) / 1.0)));
  const auto base = static_cast<std::int32_t>(m.vertices.size());
  for (int i = 0; i <= rings; ++i) {
    const double z = z0 + (z1 - z0) * i / rings;
    for (int j = 0; j < segments; ++j) {
      const double a = 2 * kPi * j / segments;
      m.vertices.emplace_back(r * std::cos(a), r * std::sin(a), z);
    }
  }
  auto id = [&](int i, int j) { return base + i * segments + (j % segments); };
  for (int i = 0; i < rings; ++i)
    for (int j = 0; j < segments; ++j) {
      m.triangles.push_back({id(i, j), id(i, j + 1), id(i + 1, j + 1)});
      m.triangles.push_back({id(i, j), id(i + 1, j + 1), id(i + 1, j)});
    }
  const auto bottom = static_cast<std::int32_t>(m.vertices.size());
  m.vertices.emplace_back(0, 0, z0);
  const auto top = bottom + 1;
  m.vertices.emplace_back(0, 0, z1);
  for (int j = 0; j < segments; ++j) {
    m.triangles.push_back({bottom, id(0, j + 1), id(0, j)});
    m.triangles.push_back({top, id(rings, j), id(rings, j + 1)});
  }
}

/// Closed cone along +z: base disc of radius rb at z = 0, apex at z = h; rings ~1 mm apart.
void append_cone(mesh::TriangleMesh& m, double rb, double h, int segments, const Eigen::Isometry3d& place) {
  const int rings = std::max(1, static_cast<int>(std::ceil(h / 1.0)));
  const auto base = static_cast<std::int32_t>(m.vertices.size());
  for (int i = 0; i < rings; ++i) {  // ring i at z = h·i/rings, radius rb·(1 − i/rings)
    const double z = h * i / rings, r = rb * (1.0 - static_cast<double>(i) / rings);
    for (int j = 0; j < segments; ++j) {
      const double a = 2 * kPi * j / segments;
      m.vertices.push_back(place * Eigen::Vector3d(r * std::cos(a), r * std::sin(a), z));
    }
  }
  auto id = [&](int i, int j) { return base + i * segments + (j % segments); };
  const auto apex = static_cast<std::int32_t>(m.vertices.size());
  m.vertices.push_back(place * Eigen::Vector3d(0, 0, h));
  const auto centre = apex + 1;
  m.vertices.push_back(place * Eigen::Vector3d(0, 0, 0));
  for (int i = 0; i + 1 < rings; ++i)
    for (int j = 0; j < segments; ++j) {
      m.triangles.push_back({id(i, j), id(i, j + 1), id(i + 1, j + 1)});
      m.triangles.push_back({id(i, j), id(i + 1, j + 1), id(i + 1, j)});
    }
  for (int j = 0; j < segments; ++j) {
    m.triangles.push_back({id(rings - 1, j), id(rings - 1, j + 1), apex});
    m.triangles.push_back({centre, id(0, j + 1), id(0, j)});
  }
}

/// Box [lo, hi] in a local frame placed by `place` (outward, 12 triangles).
void append_box(mesh::TriangleMesh& m, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, const Eigen::Isometry3d& place) {
  const auto b = static_cast<std::int32_t>(m.vertices.size());
  for (int k = 0; k < 8; ++k)
    m.vertices.push_back(place * Eigen::Vector3d(k & 1 ? hi.x() : lo.x(), k & 2 ? hi.y() : lo.y(), k & 4 ? hi.z() : lo.z()));
  const int f[12][3] = {{0, 2, 3}, {0, 3, 1}, {4, 5, 7}, {4, 7, 6}, {0, 1, 5}, {0, 5, 4},
                        {2, 6, 7}, {2, 7, 3}, {0, 4, 6}, {0, 6, 2}, {1, 3, 7}, {1, 7, 5}};
  for (const auto& t : f) m.triangles.push_back({b + t[0], b + t[1], b + t[2]});
}

Eigen::Matrix3d small_rotation(const Eigen::Vector3d& w) {
  const double a = w.norm();
  if (a == 0) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(a, w / a).toRotationMatrix();
}

}  // namespace

double VerificationPhantom::tip_angle_deg() const {
  return std::acos(std::clamp(tip.normalized().z(), -1.0, 1.0)) * 180.0 / kPi;
}

Eigen::Isometry3d VerificationPhantom::shaft_pose(double clearance_mm, double spin_rad) const {
  // |T| sin φ − r = clearance  →  φ = asin((clearance + r)/|T|).
  const double t = tip.norm();
  const double s = (clearance_mm + options.shaft_radius_mm) / t;
  if (!(s > -1 && s < 1)) throw InputError("verification phantom", "clearance out of reach of the shaft");
  const double phi = std::asin(s);
  const Eigen::Vector3d axis = std::cos(phi) * tip.normalized() + std::sin(phi) * approach;
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.linear() = Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), axis).toRotationMatrix() *
                  Eigen::AngleAxisd(spin_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return pose;
}

VerificationPhantom make_verification_phantom(const VerificationPhantomOptions& o) {
  if (!(o.shaft_radius_mm > 0) || !(o.shaft_length_mm > 0) || !(o.spike_length_mm > 0) ||
      !(o.spike_half_angle_deg > 0 && o.spike_half_angle_deg < 80) || o.segments < 8 || !o.tip.allFinite())
    throw InputError("verification phantom", "sizes must be positive, the spike half-angle in (0, 80)°, segments ≥ 8");
  VerificationPhantom ph;
  ph.options = o;
  ph.tip = o.tip;
  const Eigen::Vector3d t = o.tip.normalized();
  Eigen::Vector3d e = Eigen::Vector3d::UnitZ() - t.z() * t;  // towards z, ⟂ t
  if (e.norm() < 1e-9) e = Eigen::Vector3d::UnitX() - t.x() * t;
  ph.approach = e.normalized();
  append_tube(ph.shaft, o.shaft_radius_mm, -10.0, o.shaft_length_mm - 10.0, o.segments);
  // Spike frame: z along the apex direction, x along the tip direction.
  Eigen::Isometry3d spike = Eigen::Isometry3d::Identity();
  spike.linear().col(0) = t;
  spike.linear().col(1) = ph.approach.cross(t);
  spike.linear().col(2) = ph.approach;
  spike.translation() = o.tip - o.spike_length_mm * ph.approach;
  const double rb = o.spike_length_mm * std::tan(o.spike_half_angle_deg * kPi / 180.0);
  append_cone(ph.base, rb, o.spike_length_mm, o.segments, spike);
  // The base block behind the spike (overlapping its base by 1 mm, a separate closed part).
  const double w = std::max(15.0, 2 * rb);
  append_box(ph.base, Eigen::Vector3d(-w, -w, -20.0), Eigen::Vector3d(w, w, 1.0), spike);
  return ph;
}

ImpingementVerification run_impingement_verification(const VerificationPhantom& ph,
                                                     const ImpingementVerificationOptions& o) {
  if (o.precision_tests < 1 || o.precision_poses < 1 || o.accuracy_tests < 1 || o.accuracy_poses < 1)
    throw InputError("verify impingement", "test and pose counts must be at least 1");
  if (!(o.tracking_rms_mm >= 0) || !(o.marker_lever_mm > 0))
    throw InputError("verify impingement", "tracking noise must be ≥ 0 and the marker lever > 0");
  collision::BodyOptions bo;
  bo.rotation_centre = Eigen::Vector3d::Zero();  // the shaft rotates about the phantom's centre
  // The spiked base plays the pelvis, the shaft the femur.
  const auto bodies = collision::make_bodies(ph.base, bo, ph.shaft, bo);
  const auto& base = bodies.pelvis;
  const auto& shaft = bodies.femur;
  collision::CollisionRequest rq;
  rq.mode = o.seed_mode ? collision::NarrowPhase::seed : collision::NarrowPhase::exact;
  rq.touching_threshold_mm = o.threshold_mm;
  rq.want_contacts = true;

  // Tracking noise on each tracked body (0.25 mm RMS in 3-D: σ per axis = rms/√3), rotation
  // noise σ/lever per axis, both about the phantom centre. The measured relative pose is
  // (N_base)⁻¹ · base_from_shaft · N_shaft (eq. 5-2 with noisy trackers).
  const double sigma_t = o.tracking_rms_mm / std::sqrt(3.0);
  const double sigma_r = sigma_t / o.marker_lever_mm;
  auto noise = [&](std::mt19937_64& rng) {
    Eigen::Isometry3d n = Eigen::Isometry3d::Identity();
    n.linear() = small_rotation(sigma_r * Eigen::Vector3d(standard_normal(rng), standard_normal(rng), standard_normal(rng)));
    n.translation() = sigma_t * Eigen::Vector3d(standard_normal(rng), standard_normal(rng), standard_normal(rng));
    return n;
  };
  auto measured = [&](const Eigen::Isometry3d& truth, std::mt19937_64& rng) {
    const Eigen::Isometry3d nb = noise(rng);
    const Eigen::Isometry3d ns = noise(rng);
    return Eigen::Isometry3d(nb.inverse() * truth * ns);
  };

  ImpingementVerification out;
  out.true_tip = ph.tip;
  out.true_angle_deg = ph.tip_angle_deg();

  // Precision (Table 5-2): the shaft rests on the tip; 100 tracked poses per test.
  const Eigen::Isometry3d resting = ph.shaft_pose(-o.press_mm, 0.0);
  for (int test = 0; test < o.precision_tests; ++test) {
    PrecisionRow row;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    for (int k = 0; k < o.precision_poses; ++k) {
      auto rng = make_stream_rng(o.seed, static_cast<std::uint64_t>(test) * 100000u + static_cast<std::uint64_t>(k));
      const auto r = collision::collide(*base, *shaft, measured(resting, rng), rq);
      if (!r.impinging || r.contacts.empty()) continue;
      // Detected location: centroid of the contacts (midpoint of each pair's closest points).
      Eigen::Vector3d c = Eigen::Vector3d::Zero();
      for (const auto& ct : r.contacts) c += 0.5 * (ct.point_on_pelvis + ct.point_on_femur);
      sum += c / static_cast<double>(r.contacts.size());
      ++row.detected;
    }
    if (row.detected > 0) {
      row.mean_location = sum / row.detected;
      row.distance_error_mm = (row.mean_location - ph.tip).norm();
      row.angle_deg = std::acos(std::clamp(row.mean_location.normalized().z(), -1.0, 1.0)) * 180.0 / kPi;
      row.angular_error_deg = std::abs(row.angle_deg - out.true_angle_deg);
    }
    out.precision.push_back(row);
  }
  auto stats = [&](auto get) {
    double m = 0, s = 0;
    const auto n = static_cast<double>(out.precision.size());
    for (const auto& r : out.precision) m += get(r);
    m /= n;
    for (const auto& r : out.precision) s += (get(r) - m) * (get(r) - m);
    return std::pair<double, double>(m, out.precision.size() > 1 ? std::sqrt(s / (n - 1)) : 0.0);
  };
  for (int a = 0; a < 3; ++a) {
    const auto [m, s] = stats([a](const PrecisionRow& r) { return r.mean_location[a]; });
    out.precision_mean.mean_location[a] = m;
    out.precision_sd.mean_location[a] = s;
  }
  std::tie(out.precision_mean.distance_error_mm, out.precision_sd.distance_error_mm) =
      stats([](const PrecisionRow& r) { return r.distance_error_mm; });
  std::tie(out.precision_mean.angle_deg, out.precision_sd.angle_deg) = stats([](const PrecisionRow& r) { return r.angle_deg; });
  std::tie(out.precision_mean.angular_error_deg, out.precision_sd.angular_error_deg) =
      stats([](const PrecisionRow& r) { return r.angular_error_deg; });
  {
    const auto [m, s] = stats([](const PrecisionRow& r) { return static_cast<double>(r.detected); });
    out.precision_mean.detected = static_cast<int>(std::lround(m));
    out.precision_sd.detected = static_cast<int>(std::lround(s));
  }

  // Accuracy (Table 5-3): 30 poses per category, the true clearance drawn uniformly in
  // far (5, 25] mm, close [0.5, 5] mm (no contact), contact [−0.5, 0] mm (the shaft on the
  // tip), a random spin; detection on the noisy tracked pose.
  const double lo[3] = {5.0, 0.5, -0.5}, hi[3] = {25.0, 5.0, 0.0};
  int correct[3] = {0, 0, 0};
  for (int test = 0; test < o.accuracy_tests; ++test) {
    AccuracyRow row;
    for (int cat = 0; cat < 3; ++cat) {
      for (int k = 0; k < o.accuracy_poses; ++k) {
        auto rng = make_stream_rng(o.seed ^ 0xACC0ACC0ull,
                                   (static_cast<std::uint64_t>(test) * 3u + static_cast<std::uint64_t>(cat)) * 100000u +
                                       static_cast<std::uint64_t>(k));
        const double clearance = lo[cat] + (hi[cat] - lo[cat]) * uniform01(rng);
        const double spin = 2 * kPi * uniform01(rng);
        const auto truth = ph.shaft_pose(clearance, spin);
        const bool detected = collision::collide(*base, *shaft, measured(truth, rng), rq).impinging;
        const bool positive = cat == 2;
        if (detected && positive) ++row.tp[cat];
        if (!detected && !positive) ++row.tn[cat];
        if (detected && !positive) ++row.fp[cat];
        if (!detected && positive) ++row.fn[cat];
        if (detected == positive) ++correct[cat];
      }
    }
    out.accuracy.push_back(row);
  }
  for (int cat = 0; cat < 3; ++cat)
    out.accuracy_percent[cat] = 100.0 * correct[cat] / (o.accuracy_tests * o.accuracy_poses);
  return out;
}

}  // namespace orthosim::phantom
