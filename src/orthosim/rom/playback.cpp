#include "orthosim/rom/playback.hpp"

#include <cmath>
#include <fmt/format.h>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <tbb/parallel_for.h>

#include "orthosim/core/error.hpp"
#include "orthosim/core/parse_number.hpp"
#include "orthosim/core/json_input.hpp"
#include "orthosim/core/transform.hpp"

namespace orthosim::rom {

namespace {

std::vector<std::string> split_csv(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  std::string f;
  while (std::getline(ss, f, ',')) {
    const auto b = f.find_first_not_of(" \t\r");
    const auto e = f.find_last_not_of(" \t\r");
    out.push_back(b == std::string::npos ? "" : f.substr(b, e - b + 1));
  }
  return out;
}

const char* kBones[2] = {"pelvis", "femur"};
const char* kParts[7] = {"qw", "qx", "qy", "qz", "tx", "ty", "tz"};

}  // namespace

std::vector<TrackedFrame> parse_tracking_csv(const std::string& text, const std::string& source) {
  std::istringstream in(text);
  std::string line;
  std::size_t number = 0;
  std::map<std::string, std::size_t> column;
  std::vector<TrackedFrame> frames;
  while (std::getline(in, line)) {
    ++number;
    if (line.find_first_not_of(" \t\r") == std::string::npos || line[0] == '#') continue;
    const auto fields = split_csv(line);
    if (column.empty()) {
      for (std::size_t i = 0; i < fields.size(); ++i) {
        // Two columns of one name: which one holds the pose is anybody's guess.
        if (!column.emplace(fields[i], i).second)
          throw InputError(source, "line " + std::to_string(number) + ": column '" + fields[i] + "' appears twice");
      }
      for (const char* bone : kBones) {
        for (const char* part : kParts) {
          const std::string name = fmt::format("{}_{}", bone, part);
          if (!column.count(name)) throw InputError(source, "missing column '" + name + "'");
        }
      }
      continue;
    }
    TrackedFrame f;
    f.id = column.count("frame") && column["frame"] < fields.size() ? fields[column["frame"]]
                                                                    : std::to_string(frames.size());
    for (int b = 0; b < 2; ++b) {
      double v[7];
      for (int p = 0; p < 7; ++p) {
        const std::size_t c = column[fmt::format("{}_{}", kBones[b], kParts[p])];
        if (c >= fields.size()) throw InputError(source, fmt::format("line {}: too few columns", number));
        const auto value = parse_double(skip_leading_space(fields[c]));
        v[p] = value.value_or(0.0);
        if (!value) {
          throw InputError(source, fmt::format("line {}: {}_{} '{}' is not a finite number", number,
                                               kBones[b], kParts[p], fields[c]));
        }
      }
      Eigen::Quaterniond q(v[0], v[1], v[2], v[3]);
      if (!(q.norm() > 1e-9)) {
        throw InputError(source, fmt::format("line {}: the {} quaternion is zero", number, kBones[b]));
      }
      q.normalize();
      Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
      t.linear() = q.toRotationMatrix();
      t.translation() = Eigen::Vector3d(v[4], v[5], v[6]);
      (b == 0 ? f.camera_from_pelvis_tracker : f.camera_from_femur_tracker) = t;
    }
    frames.push_back(f);
  }
  if (column.empty()) throw InputError(source, "empty tracking file (no header)");
  if (frames.empty()) throw InputError(source, "no tracked frames");
  return frames;
}

std::string tracking_csv(const std::vector<TrackedFrame>& frames) {
  std::string out = "frame";
  for (const char* bone : kBones)
    for (const char* part : kParts) out += fmt::format(",{}_{}", bone, part);
  out += "\n";
  for (const auto& f : frames) {
    out += f.id;
    for (const Eigen::Isometry3d* t : {&f.camera_from_pelvis_tracker, &f.camera_from_femur_tracker}) {
      const Eigen::Quaterniond q(t->linear());
      out += fmt::format(",{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g}", q.w(), q.x(), q.y(),
                         q.z(), t->translation().x(), t->translation().y(), t->translation().z());
    }
    out += "\n";
  }
  return out;
}

Registration parse_registration_json(const std::string& text, const std::string& source) {
  // parse_json_input, not json::parse: a number beyond double threw json::out_of_range past the
  // parse_error handler, and a bone registered twice silently took the last matrix (issue 10).
  nlohmann::json doc = parse_json_input(text, source);
  if (!doc.is_object()) throw InputError(source, "expected a JSON object");
  Registration r;
  auto get = [&](const char* forward, const char* inverse) {
    if (doc.contains(forward)) return parse_matrix4_json(doc[forward], source + ": " + forward);
    if (doc.contains(inverse)) return parse_matrix4_json(doc[inverse], source + ": " + inverse).inverse();
    throw InputError(source, fmt::format("missing \"{}\" (or \"{}\")", forward, inverse));
  };
  r.pelvis_tracker_from_pelvis = get("pelvis_tracker_from_pelvis", "pelvis_from_pelvis_tracker");
  r.femur_tracker_from_femur = get("femur_tracker_from_femur", "femur_from_femur_tracker");
  return r;
}

std::string registration_json(const Registration& r) {
  nlohmann::json doc;
  doc["pelvis_tracker_from_pelvis"] = matrix4_to_json(r.pelvis_tracker_from_pelvis);
  doc["femur_tracker_from_femur"] = matrix4_to_json(r.femur_tracker_from_femur);
  return doc.dump(2) + "\n";
}

Eigen::Isometry3d pelvis_from_femur(const TrackedFrame& f, const Registration& r) {
  // eq. 5-3, T_FemurModel-To-PelvisModel = T_FemurModel-To-FemurTracker × T_FemurTracker-To-Camera
  //   × T_Camera-To-PelvisTracker × T_PelvisTracker-To-PelvisModel, in column-vector order.
  return r.pelvis_tracker_from_pelvis.inverse() * f.camera_from_pelvis_tracker.inverse() *
         f.camera_from_femur_tracker * r.femur_tracker_from_femur;
}

std::vector<PlaybackFrame> play_back(const JointModel& model, const std::vector<TrackedFrame>& frames,
                                     const Registration& registration, const RomOptions& options) {
  std::vector<PlaybackFrame> out(frames.size());
  collision::CollisionRequest req;
  req.mode = options.mode;
  req.touching_threshold_mm = options.search.threshold_mm;
  req.exclude_articular_pairs = !options.include_articular;
  req.want_distance = true;
  tbb::parallel_for(std::size_t{0}, frames.size(), [&](std::size_t i) {
    const Eigen::Isometry3d pf = pelvis_from_femur(frames[i], registration);
    PlaybackFrame& o = out[i];
    o.id = frames[i].id;
    o.angles = model.frames.angles_of(pf);
    o.centre_translation_mm = model.frames.centre_translation(pf);
    const collision::CollisionResult r = model.evaluator->evaluate(pf, req);
    o.impinging = r.impinging;
    o.min_distance_mm = r.min_signed_distance_mm;
  });
  return out;
}

std::string playback_csv(const std::vector<PlaybackFrame>& frames) {
  std::string out =
      "frame,flexion_deg,abduction_deg,rotation_deg,fhc_minus_hc_x_mm,fhc_minus_hc_y_mm,"
      "fhc_minus_hc_z_mm,impinging,min_distance_mm\n";
  for (const auto& f : frames) {
    out += fmt::format("{},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f},{},{:.4f}\n", f.id,
                       f.angles.flexion_deg, f.angles.abduction_deg, f.angles.rotation_deg,
                       f.centre_translation_mm.x(), f.centre_translation_mm.y(),
                       f.centre_translation_mm.z(), f.impinging ? 1 : 0, f.min_distance_mm);
  }
  return out;
}

}  // namespace orthosim::rom
