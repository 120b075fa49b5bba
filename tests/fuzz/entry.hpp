#pragma once
// The fuzzing entry points (issue 10), shared by the libFuzzer targets (tests/fuzz/<target>.cpp → fuzz_<target>,
// built with -DORTHOSIM_FUZZ=ON) and the corpus replay test (tests/mesh/test_fuzz_corpus.cpp):
// bytes go through the parser the CLI uses; the only acceptable outcomes are a parsed result or
// an orthosim::Error. Anything else (another exception, a crash, a sanitizer report, a broken
// invariant below, which aborts) is a bug.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "orthosim/anatomy/landmarks.hpp"
#include "orthosim/calibration/pivot.hpp"
#include "orthosim/calibration/session.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/core/json_input.hpp"
#include "orthosim/core/transform.hpp"
#include "orthosim/mesh/checks.hpp"
#include "orthosim/mesh/io.hpp"
#include "orthosim/mesh/measures.hpp"
#include "orthosim/mesh/weld.hpp"
#include "orthosim/registration/study.hpp"
#include "orthosim/rom/motion.hpp"
#include "orthosim/rom/playback.hpp"

namespace orthosim::fuzz {

/// The targets, named as their corpus folders tests/fuzz/corpus/<name>/.
inline const std::vector<std::string>& target_names() {
  static const std::vector<std::string> names = {"stl",   "obj",           "ply",        "vtp",
                                                  "markups", "landmarks_csv", "pose",       "us_session",
                                                  "us_session_csv", "study",  "pivot_poses", "tracking_csv",
                                                  "playback_registration", "keyframe_path"};
  return names;
}

[[noreturn]] inline void invariant_broken(const char* what) {
  std::fprintf(stderr, "fuzz invariant broken: %s\n", what);
  std::abort();
}

/// After a successful parse: the downstream steps of `mesh info` / `mesh prepare` (weld,
/// checks, orientation) must not fail other than by orthosim::Error, and writing then reading
/// in the same format must give the same mesh (exactly for the double-precision formats).
inline void exercise_mesh(const mesh::TriangleMesh& m, mesh::MeshFormat format) {
  using namespace orthosim::mesh;
  const MeshEncoding encoding = format == MeshFormat::stl   ? MeshEncoding::stl_binary
                                : format == MeshFormat::obj ? MeshEncoding::obj
                                : format == MeshFormat::ply ? MeshEncoding::ply_binary
                                                            : MeshEncoding::vtp_ascii;
  try {
    const TriangleMesh back = parse_mesh(encode_mesh(m, encoding), format, "roundtrip");
    if (back.triangle_count() != m.triangle_count()) invariant_broken("round trip changed the triangle count");
    if (format != MeshFormat::stl && (back.vertices != m.vertices || back.triangles != m.triangles)) {
      invariant_broken("double-precision round trip changed the mesh");
    }
  } catch (const Error&) {
    // STL stores float32: a valid double mesh may not survive (out of float range, or corners
    // that collapse); refusing it is correct.
    if (format != MeshFormat::stl) invariant_broken("a parsed mesh could not be read back");
  }
  TriangleMesh welded = m;
  const WeldReport r = weld(welded);
  if (r.vertices_after > r.vertices_before || r.triangles_after > r.triangles_before) {
    invariant_broken("weld grew the mesh");
  }
  const MeshCheck check = check_mesh(welded);
  (void)check;
  (void)edge_length_stats(welded);
  try {
    orient(welded, "fuzz");
  } catch (const Error&) {
  }
}

/// After a successful session parse: what `orthosim calibrate us` does next (echo detection on
/// every A-line, eq. 3-1, the LM calibration) must end in a result or an orthosim::Error, a
/// calibrated offset must be finite, and the session must survive its own JSON form.
inline void exercise_us_session(const calibration::UsSession& s) {
  using namespace orthosim::calibration;
  const std::vector<FrameMeasurement> measured = measure_frames(s, s.speed_of_sound_m_per_s);
  if (measured.size() != s.frames.size()) invariant_broken("measure_frames lost frames");
  const std::string text = us_session_to_json(s).dump();
  const UsSession back = parse_us_session_json(parse_json_input(text, "roundtrip.json"), "roundtrip.json");
  if (back.frames.size() != s.frames.size()) invariant_broken("session JSON round trip changed the frame count");
  SessionCalibrationOptions options;
  options.max_iterations = 50;  // the fuzzer's time goes to parsing, not to LM iterations
  try {
    const SessionCalibration c = calibrate_session(s, options);
    if (!c.calibration.offset_mm.allFinite()) invariant_broken("calibrated offset is not finite");
  } catch (const Error&) {
  }
}

/// Feeds `bytes` to the parser of `target`. Returns on success or orthosim::Error.
inline void run_target(std::string_view target, std::string_view bytes) {
  try {
    if (target == "stl" || target == "obj" || target == "ply" || target == "vtp") {
      const mesh::MeshFormat format = target == "stl"   ? mesh::MeshFormat::stl
                                      : target == "obj" ? mesh::MeshFormat::obj
                                      : target == "ply" ? mesh::MeshFormat::ply
                                                        : mesh::MeshFormat::vtp;
      exercise_mesh(mesh::parse_mesh(bytes, format, "fuzz." + std::string(target)), format);
    } else if (target == "markups") {
      anatomy::LandmarkReadNotes notes;
      const auto lm = anatomy::parse_markups_json(std::string(bytes), "fuzz.mrk.json", &notes);
      if (lm.size() == 0) invariant_broken("markups parsed to no landmarks");
    } else if (target == "landmarks_csv") {
      const auto lm = anatomy::parse_landmarks_csv(std::string(bytes), "fuzz.csv");
      if (lm.size() == 0) invariant_broken("CSV parsed to no landmarks");
    } else if (target == "pose") {
      // As read_transform_file does: JSON when it parses as JSON, else the CSV row form.
      nlohmann::json j;
      bool is_json = true;
      try {
        j = nlohmann::json::parse(bytes);
      } catch (const nlohmann::json::exception&) {
        is_json = false;
      }
      if (is_json) {
        (void)parse_matrix4_json(j, "fuzz.json");
      } else {
        (void)parse_matrix4_csv_row(std::string(bytes), "fuzz.csv");
      }
    } else if (target == "us_session" || target == "us_session_csv") {
      // The source's extension chooses the form, as for `orthosim calibrate us --session`.
      const bool csv = target == "us_session_csv";
      const auto s = calibration::parse_us_session(std::string(bytes), csv ? "fuzz.csv" : "fuzz.json");
      if (csv && s.frames.empty()) invariant_broken("CSV session parsed to no frames");
      exercise_us_session(s);
    } else if (target == "study") {
      const auto c = registration::parse_study_config_text(std::string(bytes), "/fuzz", "fuzz.json");
      if (c.experiments.empty()) invariant_broken("study parsed to no experiments");
      for (const auto& e : c.experiments) {
        if (e.parameters.monte_carlo < 1) invariant_broken("study experiment with mc < 1");
        if (!e.pattern_file && (e.points < 3 || e.regions.empty())) invariant_broken("study pattern without points");
      }
    } else if (target == "pivot_poses") {
      // As `orthosim calibrate pivot`: read the poses, then calibrate.
      const auto poses = calibration::parse_pivot_poses_csv(std::string(bytes), "fuzz.csv");
      if (poses.empty()) invariant_broken("pivot poses parsed to none");
      calibration::PivotCalibrationOptions options;
      options.source = "fuzz.csv";
      const auto r = calibration::calibrate_pivot(poses, options);
      if (!r.tip_marker_mm.allFinite() || !r.pivot_camera_mm.allFinite()) invariant_broken("pivot result is not finite");
    } else if (target == "tracking_csv") {
      const auto frames = rom::parse_tracking_csv(std::string(bytes), "fuzz.csv");
      if (frames.empty()) invariant_broken("tracking CSV parsed to no frames");
      for (const auto& f : frames) {
        if (!f.camera_from_pelvis_tracker.matrix().allFinite() || !f.camera_from_femur_tracker.matrix().allFinite()) {
          invariant_broken("tracked pose is not finite");
        }
      }
    } else if (target == "playback_registration") {
      (void)rom::parse_registration_json(std::string(bytes), "fuzz.json");
    } else if (target == "keyframe_path") {
      // `orthosim rom --path`: the search walks the path in 1° steps up to its length.
      const auto m = rom::parse_keyframe_path_json(std::string(bytes), "fuzz.json");
      if (!(m.limit_deg > 0.0) || !std::isfinite(m.limit_deg) || m.keyframes.size() < 2) {
        invariant_broken("keyframe path without a finite positive length");
      }
    } else {
      invariant_broken("unknown fuzz target");
    }
  } catch (const Error& e) {
    if (std::string_view(e.what()).empty()) invariant_broken("an error without a message");
  }
}

}  // namespace orthosim::fuzz
