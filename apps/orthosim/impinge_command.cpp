// `orthosim impinge`: one impingement query between two bone models (§5.2) — are they touching
// (closer than the threshold) or penetrating at the given pose, where, and how deep.
#include <chrono>
#include <cmath>
#include <iostream>
#include <memory>
#include <optional>
#include <string>

#include <fmt/format.h>

#include "command.hpp"
#include "hip_options.hpp"
#include "json_values.hpp"
#include "orthosim/core/json_input.hpp"
#include "orthosim/anatomy/frames.hpp"
#include "orthosim/anatomy/landmarks.hpp"
#include "orthosim/collision/collision.hpp"
#include "orthosim/core/atomic_file.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/core/provenance.hpp"
#include "orthosim/core/transform.hpp"
#include "orthosim/mesh/checks.hpp"
#include "orthosim/mesh/io.hpp"
#include "orthosim/rom/articular.hpp"

namespace orthosim::cli {
namespace {

struct ImpingeOptions {
  std::string pelvis;
  std::string femur;
  std::string pose;
  std::string mode = "exact";
  double threshold = 0.1;
  std::string contacts;
  bool json = false;
  double d0 = 10.0;
  // Anatomical pose (Fig. 5-10): landmarks and joint angles instead of a pose file.
  std::string landmarks;
  HipFrameArgs frame;
  std::string units = "mm";
  double flexion = 0, abduction = 0, rotation = 0;
  bool include_articular = false;
};

/// POSE.json: {"pelvis_from_femur": [[4 numbers] x 4]} (row-major, mm).
Eigen::Isometry3d read_pose(const std::string& path) {
  const nlohmann::json doc = parse_json_input(read_file(path), path);
  if (!doc.is_object() || !doc.contains("pelvis_from_femur"))
    throw InputError(path, "missing \"pelvis_from_femur\" (a 4x4 row-major matrix, mm)");
  return parse_matrix4_json(doc["pelvis_from_femur"], path);
}

void run(const ImpingeOptions& o) {
  collision::CollisionRequest rq;
  if (o.mode == "exact") {
    rq.mode = collision::NarrowPhase::exact;
  } else if (o.mode == "seed") {
    rq.mode = collision::NarrowPhase::seed;
  } else {
    throw InputError("--mode", "must be exact or seed, got '" + o.mode + "'");
  }
  if (!(o.threshold >= 0) || !std::isfinite(o.threshold))
    throw InputError("--threshold", fmt::format("must be a finite distance ≥ 0 mm, got {}", o.threshold));
  if (!(o.d0 > 0)) throw InputError("--d0", fmt::format("must be positive, got {}", o.d0));
  rq.touching_threshold_mm = o.threshold;
  rq.want_contacts = !o.contacts.empty();
  rq.want_distance = true;
  rq.want_penetration_depth = true;

  const LengthUnit unit = parse_length_unit(o.units);
  const mesh::TriangleMesh pelvis_mesh = mesh::read_mesh(o.pelvis, unit);
  const mesh::TriangleMesh femur_mesh = mesh::read_mesh(o.femur, unit);
  for (const auto& [m, name] : {std::pair{&pelvis_mesh, &o.pelvis}, std::pair{&femur_mesh, &o.femur}}) {
    const mesh::ScaleFinding scale = mesh::bone_scale_finding(*m, unit);
    // Any two models may meet here (test bodies, the verification phantom): only a size no bone
    // can have in this unit is refused; an unusual one is not worth a note.
    if (scale.implausible) throw InputError(*name, scale.message);
  }
  if (o.landmarks.empty() && (!o.frame.side.empty() || !o.frame.left_axis.empty() || !o.frame.pelvic_frame.empty() ||
                              !o.frame.femoral_frame.empty())) {
    throw InputError("--side/--left-axis/--pelvic-frame/--femoral-frame", "need --landmarks (a pose by joint angles)");
  }
  Eigen::Isometry3d pose = o.pose.empty() ? Eigen::Isometry3d::Identity() : read_pose(o.pose);
  collision::BodyOptions pelvis_options, femur_options;
  pelvis_options.d0_mm = femur_options.d0_mm = o.d0;
  nlohmann::json anatomical;
  std::shared_ptr<const rom::ArticularSurfaces> articular;
  if (!o.landmarks.empty()) {
    // Femur posed by joint angles about the hip centre: FHC on HC (§5.2, neutral = frames
    // superimposed); the centres also enable radial-interval pruning.
    const anatomy::HipFrameOptions fo = hip_frame_options(o.frame);
    anatomy::Landmarks landmarks = anatomy::read_landmarks(o.landmarks);
    if (unit != LengthUnit::millimetre) landmarks.scale(to_mm_factor(unit));
    const auto frames = anatomy::build_hip_frames(landmarks, fo, &pelvis_mesh, &femur_mesh);
    pose = frames.pelvis_from_femur({o.flexion, o.abduction, o.rotation});
    pelvis_options.rotation_centre = frames.joint_centre_mm;
    femur_options.rotation_centre = frames.head_centre_mm;
    for (const auto& w : frames.warnings) std::cerr << "orthosim: warning: " << w << "\n";
    for (const auto& n : frames.notes) std::cerr << "orthosim: note: " << n << "\n";
    // The head's and the socket's articular surfaces: a contact between them is the joint, not
    // an impingement (as `orthosim rom`; rom/articular.hpp).
    const rom::ArticularSearch search = rom::find_articular_surfaces(pelvis_mesh, femur_mesh, frames, o.pelvis);
    articular = search.surfaces;
    if (articular) {
      pelvis_options.articular_triangles = articular->acetabulum.articular_triangles;
      femur_options.articular_triangles = articular->femur_triangles;
    } else {
      std::cerr << "orthosim: warning: articular surfaces not found (" << search.why_not
                << "): every contact counts as impingement\n";
    }
    anatomical = {{"side", anatomy::to_string(frames.side)},
                  {"flexion_deg", o.flexion},
                  {"abduction_deg", o.abduction},
                  {"rotation_deg", o.rotation},
                  {"centre", anatomy::to_string(frames.centre)},
                  {"pelvic_frame", anatomy::to_string(frames.pelvic_method)},
                  {"femoral_frame", anatomy::to_string(frames.femoral_method)},
                  {"hip_centre_estimated", frames.hip_centre_estimated},
                  {"head_centre_estimated", frames.head_centre_estimated}};
  }

  const auto t0 = std::chrono::steady_clock::now();
  const collision::BodyPair bodies = collision::make_bodies(pelvis_mesh, pelvis_options, femur_mesh, femur_options);
  const auto& pelvis = bodies.pelvis;
  const auto& femur = bodies.femur;
  const auto t1 = std::chrono::steady_clock::now();
  rq.exclude_articular_pairs = !o.include_articular;
  const auto r = collision::collide(*pelvis, *femur, pose, rq);
  const auto t2 = std::chrono::steady_clock::now();
  // What the exclusion left out: the head against the socket (counted, never an impingement).
  std::optional<std::size_t> articular_contacts;
  if (articular && !o.include_articular) {
    collision::CollisionRequest all = rq;
    all.exclude_articular_pairs = false;
    all.want_contacts = false;
    all.want_distance = false;
    all.want_penetration_depth = false;
    articular_contacts = collision::collide(*pelvis, *femur, pose, all).contact_count - r.contact_count;
  } else if (articular) {
    std::size_t n = 0;
    for (const auto& c : r.contacts)
      n += articular->femur_articular(c.femur_triangle) && articular->pelvis_articular(c.pelvis_triangle) ? 1 : 0;
    articular_contacts = n;
  }
  const double build_ms = std::chrono::duration<double, std::milli>(t1 - t0).count();
  const double query_ms = std::chrono::duration<double, std::milli>(t2 - t1).count();

  if (!o.contacts.empty()) {
    write_file_atomically(o.contacts, [&](std::ostream& out) {
      // With the articular surfaces known: whether the contact is articular (head on socket)
      // and which part of the pelvis it lies on (socket, rim, outside).
      out << "pelvis_x,pelvis_y,pelvis_z,femur_x,femur_y,femur_z,signed_distance_mm,pelvis_triangle,femur_triangle"
          << (articular ? ",articular,pelvis_part,femur_on_head" : "") << "\n";
      for (const auto& c : r.contacts) {
        out << fmt::format("{},{},{},{},{},{},{},{},{}", c.point_on_pelvis.x(), c.point_on_pelvis.y(),
                           c.point_on_pelvis.z(), c.point_on_femur.x(), c.point_on_femur.y(), c.point_on_femur.z(),
                           c.signed_distance_mm, c.pelvis_triangle, c.femur_triangle);
        if (articular) {
          const bool on_head = articular->femur_articular(c.femur_triangle);
          out << fmt::format(",{},{},{}", on_head && articular->pelvis_articular(c.pelvis_triangle) ? 1 : 0,
                             anatomy::to_string(articular->pelvis_part(c.pelvis_triangle)), on_head ? 1 : 0);
        }
        out << "\n";
      }
    });
  }

  if (o.json) {
    nlohmann::json doc = make_output_document("orthosim.impinge/1");
    doc["inputs"] = nlohmann::json::array({describe_input(o.pelvis), describe_input(o.femur)});
    if (!o.pose.empty()) doc["inputs"].push_back(describe_input(o.pose));
    if (!o.landmarks.empty()) doc["inputs"].push_back(describe_input(o.landmarks));
    doc["parameters"] = {{"mode", o.mode}, {"touching_threshold_mm", o.threshold}, {"d0_mm", o.d0}, {"units", o.units},
                         {"pelvis_from_femur", matrix4_to_json(pose)}};
    if (!anatomical.is_null()) doc["parameters"]["anatomical_pose"] = anatomical;
    doc["impinging"] = r.impinging;
    doc["touching"] = r.touching;
    doc["penetrating"] = r.penetrating;
    doc["min_signed_distance_mm"] = finite_or_null(r.min_signed_distance_mm);
    doc["contact_count"] = r.contact_count;
    doc["articular_surfaces"] = articular != nullptr;
    doc["include_articular"] = o.include_articular;
    doc["articular_contact_count"] = articular_contacts ? nlohmann::json(*articular_contacts) : nlohmann::json(nullptr);
    doc["penetration_depth_mm"] = r.penetration.depth_mm;
    if (r.penetrating) {
      doc["penetration_point"] = {r.penetration.point.x(), r.penetration.point.y(), r.penetration.point.z()};
      doc["penetration_vertex_of"] = r.penetration.vertex_of_pelvis ? "pelvis" : "femur";
    }
    doc["time_ms"] = query_ms;
    doc["build_ms"] = build_ms;
    doc["stats"] = {{"node_pairs_tested", r.stats.node_pairs_tested}, {"leaf_pairs", r.stats.leaf_pairs},
                    {"radial_prunes", r.stats.radial_prunes}, {"slab_prunes", r.stats.slab_prunes},
                    {"pelvis_facets", pelvis_mesh.triangle_count()}, {"femur_facets", femur_mesh.triangle_count()},
                    {"pelvis_nodes_per_level", pelvis->tree().nodes_per_level()},
                    {"femur_nodes_per_level", femur->tree().nodes_per_level()}};
    if (!o.contacts.empty()) doc["contacts_csv"] = o.contacts;
    std::cout << doc.dump(2) << "\n";
    return;
  }
  std::cout << fmt::format("impinging              {}\n", r.impinging ? "yes" : "no");
  std::cout << fmt::format("touching               {} (threshold {} mm)\n", r.touching ? "yes" : "no", o.threshold);
  std::cout << fmt::format("penetrating            {}\n", r.penetrating ? "yes" : "no");
  std::cout << fmt::format("min signed distance    {:.6g} mm\n", r.min_signed_distance_mm);
  if (r.penetrating) std::cout << fmt::format("penetration depth      {:.6g} mm\n", r.penetration.depth_mm);
  std::cout << fmt::format("contacts               {}\n", r.contact_count);
  if (articular_contacts)
    std::cout << fmt::format("articular contacts     {} ({})\n", *articular_contacts,
                             o.include_articular ? "counted above" : "head on socket, not counted as impingement");
  std::cout << fmt::format("query time             {:.3f} ms (hierarchies built in {:.1f} ms)\n", query_ms, build_ms);
}

void register_impinge(CLI::App& root) {
  auto opts = std::make_shared<ImpingeOptions>();
  CLI::App* cmd = root.add_subcommand(
      "impinge", "Impingement between two bone models at a pose (§5.2): touching, penetrating, distance, contacts");
  cmd->add_option("--pelvis", opts->pelvis, "pelvis surface model (STL, OBJ, PLY, VTP; mm)")->required();
  cmd->add_option("--femur", opts->femur, "femur surface model (mm)")->required();
  auto* pose_opt = cmd->add_option("--pelvis-from-femur", opts->pose,
                                   "POSE.json {\"pelvis_from_femur\": 4x4 row-major, mm}; default: the meshes as they lie");
  auto* lm = cmd->add_option("--landmarks", opts->landmarks,
                             "landmarks (.mrk.json or CSV; see orthosim rom --help): pose by joint angles");
  lm->excludes(pose_opt);
  add_hip_frame_options(*cmd, opts->frame);
  add_units_option(*cmd, opts->units);
  cmd->add_option("--flexion", opts->flexion, "flexion, degrees (with --landmarks)")->needs(lm);
  cmd->add_option("--abduction", opts->abduction, "abduction, degrees (with --landmarks)")->needs(lm);
  cmd->add_option("--rotation", opts->rotation, "internal rotation, degrees (with --landmarks)")->needs(lm);
  cmd->add_flag("--include-articular", opts->include_articular,
                "with --landmarks: count contacts of the femoral head with the socket's articular surface as "
                "impingement too (default: they are the joint, counted apart)")
      ->needs(lm);
  cmd->add_option("--mode", opts->mode, "narrow phase: exact (default) or seed (the dissertation's Fig. 5-8)");
  cmd->add_option("--threshold", opts->threshold, "touching threshold in mm (default 0.1, §5.2)");
  cmd->add_option("--d0", opts->d0, "eq. 5-1 merging distance d0 in mm (default 10)");
  cmd->add_option("--contacts", opts->contacts, "write the contacts as CSV (pelvis coordinates)");
  cmd->add_flag("--json", opts->json, "print JSON");
  cmd->callback([opts] { run(*opts); });
}

}  // namespace
ORTHOSIM_REGISTER_COMMAND(register_impinge);
}  // namespace orthosim::cli
