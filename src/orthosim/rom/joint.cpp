#include "orthosim/rom/joint.hpp"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>
#include <array>
#include <map>
#include <set>

#include "orthosim/core/error.hpp"
#include "orthosim/core/parse_number.hpp"
#include "orthosim/core/units.hpp"

namespace orthosim::rom {

std::string RegionLabels::name_of(std::int32_t triangle) const {
  if (triangle < 0 || static_cast<std::size_t>(triangle) >= per_triangle.size()) return "";
  const std::int32_t id = per_triangle[static_cast<std::size_t>(triangle)];
  if (id < 0 || static_cast<std::size_t>(id) >= names.size()) return "";
  return structure_name(names[static_cast<std::size_t>(id)]);
}

RegionLabels parse_region_labels_csv(const std::string& text, std::size_t triangle_count,
                                     const std::string& source) {
  RegionLabels labels;
  labels.per_triangle.assign(triangle_count, -1);
  std::map<std::string, std::int32_t> ids;
  std::size_t line_no = 0, start = 0;
  while (start < text.size()) {
    std::size_t end = text.find('\n', start);
    if (end == std::string::npos) end = text.size();
    std::string line = text.substr(start, end - start);
    start = end + 1;
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line[0] == '#') continue;
    const auto comma = line.find(',');
    if (comma == std::string::npos) throw InputError(source, fmt::format("line {}: expected triangle,region", line_no));
    const std::string index = line.substr(0, comma), name = line.substr(comma + 1);
    if (line_no == 1 && index == "triangle") continue;  // header
    const long long t = parse_integer(skip_leading_space(index)).value_or(-1);
    if (t < 0) {
      throw InputError(source, fmt::format("line {}: '{}' is not a triangle index", line_no, index));
    }
    if (static_cast<std::size_t>(t) >= triangle_count) {
      throw InputError(source, fmt::format("line {}: triangle {} is beyond the mesh's {} triangles", line_no, t,
                                           triangle_count));
    }
    auto [it, inserted] = ids.emplace(name, static_cast<std::int32_t>(labels.names.size()));
    if (inserted) labels.names.push_back(name);
    labels.per_triangle[static_cast<std::size_t>(t)] = it->second;
  }
  return labels;
}

std::string structure_name(const std::string& r) {
  if (r == "head_neck_junction") return "head-neck junction";
  if (r == "rim") return "acetabular rim";
  if (r == "aiis") return "AIIS";
  if (r == "neck") return "femoral neck";
  if (r == "head") return "femoral head";
  if (r == "shaft") return "femoral shaft";
  if (r == "greater_trochanter") return "greater trochanter";
  if (r == "lesser_trochanter") return "lesser trochanter";
  std::string out = r;
  for (auto& c : out) if (c == '_') c = ' ';
  return out;
}

namespace {

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

}  // namespace

void estimate_joint_radii(JointModel& model, const mesh::TriangleMesh& pelvis,
                          const mesh::TriangleMesh& femur) {
  const double cos30 = std::cos(deg_to_rad(30.0));
  const Eigen::Isometry3d pelvic_from_pelvis = model.frames.pelvis_from_pelvic_frame.inverse();
  const Eigen::Isometry3d femoral_from_femur = model.frames.femur_from_femoral_frame.inverse();
  std::vector<double> cup, head;
  for (const auto& v : pelvis.vertices) {
    const Eigen::Vector3d p = pelvic_from_pelvis * v;
    const double r = p.norm();
    // Only the nearest shell: the dome of the cup lies within ~15 mm of any plausible head.
    if (r > 1e-9 && r < 45 && p.z() / r > cos30) cup.push_back(r);
  }
  for (const auto& v : femur.vertices) {
    const Eigen::Vector3d p = femoral_from_femur * v;
    const double r = p.norm();
    if (r > 1e-9 && r < 45 && p.z() / r > cos30) head.push_back(r);
  }
  // The cup's dome: the nearest pelvis surface above the head (the rest of the cone reaches the
  // ilium's outer table), so take the lower quartile rather than the median.
  if (!cup.empty()) {
    std::sort(cup.begin(), cup.end());
    model.acetabulum_radius_mm = cup[cup.size() / 4];
  }
  if (!head.empty()) model.head_radius_mm = median(head);
}

double clock_hours(const Eigen::Vector3d& d, anatomy::Side side) {
  // Superior is +Z on both sides; anterior is −Y for a left hip and +Y for a right hip
  // (anatomy/frames.hpp), so "anterior" = −side_sign·Y.
  const double superior = d.z();
  const double anterior = -anatomy::side_sign(side) * d.y();
  double deg = rad_to_deg(std::atan2(anterior, superior));  // 0 superior, +90 anterior
  if (deg < 0) deg += 360;
  double h = deg / 30.0;
  if (h < 0.5 / 60.0) h += 12.0;  // 0:00 reads 12:00
  return h;
}

std::string clock_text(double hours) {
  int minutes = static_cast<int>(std::lround(hours * 60.0)) % (12 * 60);
  if (minutes <= 0) minutes += 12 * 60;
  int h = minutes / 60;
  const int m = minutes % 60;
  if (h == 0) h = 12;
  return fmt::format("{}:{:02d}", h, m);
}

std::string femur_structure(const Eigen::Vector3d& p, double head_radius_mm) {
  const double d = p.norm();
  if (d <= head_radius_mm + 5.0) return "head-neck junction";
  if (p.z() < -45.0) return "femoral shaft";
  if (p.x() > 30.0 && d > head_radius_mm + 15.0) return "greater trochanter";
  return "femoral neck";
}

std::string pelvis_region(const Eigen::Vector3d& p, anatomy::Side side) {
  const double anterior = -anatomy::side_sign(side) * p.y();
  if (p.z() > 0) return anterior > 0 ? "AIIS" : "ilium";
  return anterior > 0 ? "pubis" : "ischium";
}

std::string pelvis_structure(const Eigen::Vector3d& p, anatomy::Side side,
                             double acetabulum_radius_mm) {
  if (p.norm() <= acetabulum_radius_mm + 6.0) return "acetabular rim";
  return pelvis_region(p, side);
}

ProbeFn make_probe(const JointModel& model, const Motion& motion, const RomOptions& options) {
  return [&model, motion, &options](double s, bool want_distance) {
    collision::CollisionRequest req;
    req.mode = options.mode;
    req.touching_threshold_mm = options.search.threshold_mm;
    req.exclude_articular_pairs = !options.include_articular;
    req.want_distance = want_distance;
    req.stop_at_first = !want_distance;
    const collision::CollisionResult r =
        model.evaluator->evaluate(model.frames.pelvis_from_femur(motion.at(s)), req);
    return Probe{r.impinging, want_distance ? r.min_signed_distance_mm
                                            : std::numeric_limits<double>::infinity()};
  };
}

Impingement describe_impingement(const JointModel& model, const Eigen::Isometry3d& pelvis_from_femur,
                                 const RomOptions& options) {
  collision::CollisionRequest req;
  req.mode = options.mode;
  req.touching_threshold_mm = options.search.threshold_mm;
  req.exclude_articular_pairs = !options.include_articular;
  req.want_contacts = true;
  req.max_contacts = options.max_contacts;
  req.want_penetration_depth = true;
  const collision::CollisionResult r = model.evaluator->evaluate(pelvis_from_femur, req);
  const anatomy::HipFrames& f = model.frames;
  const Eigen::Isometry3d pelvic_from_pelvis = f.pelvis_from_pelvic_frame.inverse();
  // Contact points are in pelvis coordinates; the femur's structure is judged in its own frame.
  const Eigen::Isometry3d femoral_from_pelvis =
      f.femur_from_femoral_frame.inverse() * pelvis_from_femur.inverse();
  Impingement imp;
  imp.angles = f.angles_of(pelvis_from_femur);
  imp.depth_at_contact_mm = std::max(0.0, -r.min_signed_distance_mm);
  // The same point pair is found through every triangle pair that shares it (a vertex of six
  // triangles touching a face): one contact each.
  std::vector<collision::Contact> unique;
  {
    std::set<std::array<long long, 6>> seen;
    auto key = [](const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
      auto q = [](double x) { return std::llround(x * 1e6); };  // nanometres
      return std::array<long long, 6>{q(a.x()), q(a.y()), q(a.z()), q(b.x()), q(b.y()), q(b.z())};
    };
    for (const auto& c : r.contacts) {
      if (seen.insert(key(c.point_on_pelvis, c.point_on_femur)).second) unique.push_back(c);
    }
  }
  imp.contact_count = unique.size();
  std::map<std::string, std::size_t> counts;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (const auto& c : unique) {
    const Eigen::Vector3d mid = 0.5 * (c.point_on_pelvis + c.point_on_femur);
    sum += pelvic_from_pelvis * mid;
    const ArticularSurfaces* art = model.articular.get();
    const bool articular = art && art->femur_articular(c.femur_triangle) && art->pelvis_articular(c.pelvis_triangle);
    if (articular) ++imp.articular_contact_count;
    std::string fs = model.femur_labels ? model.femur_labels->name_of(c.femur_triangle) : "";
    if (fs.empty() && art && art->femur_articular(c.femur_triangle)) fs = "femoral head";
    if (fs.empty()) fs = femur_structure(femoral_from_pelvis * c.point_on_femur, model.head_radius_mm);
    std::string ps = model.pelvis_labels ? model.pelvis_labels->name_of(c.pelvis_triangle) : "";
    if (ps.empty() && art) {
      // The socket's own geometry (anatomy/acetabulum.hpp), not a distance band.
      switch (art->pelvis_part(c.pelvis_triangle)) {
        case anatomy::PelvisPart::socket: ps = "acetabular socket"; break;
        case anatomy::PelvisPart::rim: ps = "acetabular rim"; break;
        case anatomy::PelvisPart::outside: ps = pelvis_region(pelvic_from_pelvis * c.point_on_pelvis, f.side); break;
      }
    }
    if (ps.empty()) ps = pelvis_structure(pelvic_from_pelvis * c.point_on_pelvis, f.side, model.acetabulum_radius_mm);
    ++counts[fs + " vs " + ps + (articular ? " (articular)" : "")];
    collision::Contact out = c;
    out.point_on_pelvis = pelvic_from_pelvis * c.point_on_pelvis;
    out.point_on_femur = pelvic_from_pelvis * c.point_on_femur;
    imp.contacts.push_back(out);
  }
  if (!unique.empty()) imp.centroid_mm = sum / static_cast<double>(unique.size());
  imp.clock_hours = clock_hours(imp.centroid_mm, f.side);
  imp.clock = clock_text(imp.clock_hours);
  std::vector<std::pair<std::string, std::size_t>> ordered(counts.begin(), counts.end());
  std::stable_sort(ordered.begin(), ordered.end(),
                   [](const auto& a, const auto& b) { return a.second > b.second; });
  for (const auto& [name, n] : ordered) imp.structures.push_back(name);
  return imp;
}

void check_neutral_pose(const JointModel& model, const RomOptions& options, const std::string& source) {
  collision::CollisionRequest req;
  req.mode = options.mode;
  req.touching_threshold_mm = options.search.threshold_mm;
  req.exclude_articular_pairs = !options.include_articular;
  const Eigen::Isometry3d neutral = model.frames.pelvis_from_femur({});
  if (!model.evaluator->evaluate(neutral, req).impinging) return;
  const Impingement imp = describe_impingement(model, neutral, options);
  const Eigen::Vector3d& c = imp.centroid_mm;
  throw InputError(source, fmt::format("the bones already {} in the neutral pose (depth {:.2f} mm, "
                                       "{} contacts centred at ({:.1f}, {:.1f}, {:.1f}) mm in the "
                                       "pelvic frame, {} o'clock{})",
                                       imp.depth_at_contact_mm > 0 ? "interpenetrate" : "touch",
                                       imp.depth_at_contact_mm, imp.contact_count, c.x(), c.y(),
                                       c.z(), imp.clock,
                                       imp.structures.empty() ? "" : ", " + imp.structures.front()));
}

MotionResult simulate_motion(const JointModel& model, const Motion& motion, const RomOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  MotionResult out;
  out.motion = motion;
  SearchOptions so = options.search;
  so.limit_deg = std::min(so.limit_deg, motion.limit_deg);
  out.search = search_rom(make_probe(model, motion, options), so);
  if (out.search.impinged) {
    Impingement imp = describe_impingement(
        model, model.frames.pelvis_from_femur(motion.at(out.search.first_contact_deg)), options);
    imp.angle_deg = out.search.first_contact_deg;
    // The dissertation reports the collision at the 1° step that detected it (§5.2, Fig. 5-16):
    // its penetration depth is the meaningful "how deep" at that resolution.
    collision::CollisionRequest req;
    req.mode = options.mode;
    req.touching_threshold_mm = options.search.threshold_mm;
    req.exclude_articular_pairs = !options.include_articular;
    req.want_penetration_depth = true;
    const double step_s = out.search.start_impinging ? 0.0 : out.search.first_impinging_step_deg;
    const auto at_step =
        model.evaluator->evaluate(model.frames.pelvis_from_femur(motion.at(step_s)), req);
    imp.depth_mm = std::max(0.0, -at_step.min_signed_distance_mm);
    out.impingement = std::move(imp);
  }
  out.time_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

}  // namespace orthosim::rom
