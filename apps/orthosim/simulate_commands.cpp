// `orthosim simulate us-session` and `orthosim simulate pivot-poses`: the in-silico sphere-phantom
// calibration sessions of dissertation chapter 3 (docs/calibration.md).
#include <cmath>
#include <iostream>
#include <sstream>

#include "command.hpp"
#include "option_parsing.hpp"
#include "orthosim/calibration/pivot.hpp"
#include "orthosim/core/atomic_file.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/core/provenance.hpp"
#include "orthosim/phantom/us_session.hpp"

namespace orthosim::cli {
namespace {

using nlohmann::json;

struct SessionArgs {
  std::string true_offset = "-27.34,-0.03,-201.36";
  std::string cmm_offset = "-27,0,-202";
  std::string centre = "40,-25,-1150";
  phantom::UsSessionSimulation sim;
  bool no_a_lines = false;
  std::string out;
  std::string csv;
};

void run_us_session(SessionArgs a) {
  a.sim.true_offset_mm = parse_xyz(a.true_offset, "--true-offset");
  a.sim.cmm_offset_mm = parse_xyz(a.cmm_offset, "--cmm-offset");
  a.sim.centre_mm = parse_xyz(a.centre, "--centre");
  a.sim.a_lines = !a.no_a_lines;
  const calibration::UsSession session = phantom::simulate_us_session(a.sim);
  json doc = make_output_document(calibration::kUsSessionSchema);
  doc["inputs"] = json::array();
  doc["seed"] = a.sim.seed;
  doc["parameters"] = phantom::us_session_parameters_json(a.sim);
  const json body = calibration::us_session_to_json(session);
  for (auto it = body.begin(); it != body.end(); ++it) doc[it.key()] = it.value();
  // Write the CSV first: a failure there must not leave the JSON behind either.
  if (!a.csv.empty()) write_text_atomically(a.csv, calibration::us_session_to_csv(session));
  // Compact: a session holds ~10⁵ samples, one per line when indented.
  write_text_atomically(a.out, doc.dump() + "\n");
  std::cout << "us-session: " << session.frames.size() << " frames, "
            << session.mechanical_points_mm.size() << " mechanical points, written to " << a.out << "\n";
}

struct PivotArgs {
  std::string tip = "2,-1,180";
  std::string pivot = "20,-10,-1100";
  std::size_t poses = 40;
  double max_tilt = 30.0;
  double noise = 0.25;
  std::uint64_t seed = 1;
  std::string out;
};

void run_pivot_poses(const PivotArgs& a) {
  if (a.poses < 4) throw InputError("--poses", "must be at least 4");
  if (!(a.max_tilt > 0.0 && a.max_tilt <= 90.0)) throw InputError("--max-tilt", "must lie in (0, 90] degrees");
  if (!(a.noise >= 0.0)) throw InputError("--tracking-noise", "must be non-negative");
  const auto poses = phantom::simulate_pivot_poses(parse_xyz(a.tip, "--tip"), parse_xyz(a.pivot, "--pivot"),
                                                   a.poses, a.max_tilt, a.noise, a.seed);
  std::ostringstream head;
  head << "# orthosim simulate pivot-poses: tip " << a.tip << " mm (marker), pivot " << a.pivot
       << " mm (camera), max tilt " << a.max_tilt << " deg, tracking noise " << a.noise
       << " mm RMS, seed " << a.seed << "\n";
  write_text_atomically(a.out, head.str() + calibration::pivot_poses_to_csv(poses));
  std::cout << "pivot-poses: " << poses.size() << " poses written to " << a.out << "\n";
}

void register_simulate_calibration_commands(CLI::App& root) {
  CLI::App& simulate = group(root, "simulate", "Simulators that write phantom data sets");

  auto s = std::make_shared<SessionArgs>();
  CLI::App* us = simulate.add_subcommand(
      "us-session", "Simulate an A-mode calibration session on the sphere phantom (chapter 3)");
  us->add_option("--true-offset", s->true_offset, "True transducer offset x,y,z in mm (marker frame)")
      ->capture_default_str();
  us->add_option("--cmm-offset", s->cmm_offset, "CMM-measured offset x,y,z in mm (the LM's start)")
      ->capture_default_str();
  us->add_option("--points", s->sim.frames, "Frames with an echo (US points)")->capture_default_str();
  us->add_option("--missed", s->sim.missed_frames, "Extra frames at grazing incidence (no echo)")
      ->capture_default_str();
  us->add_option("--mechanical-points", s->sim.mechanical_points, "Mechanical-probe points on the sphere")
      ->capture_default_str();
  us->add_option("--tracking-noise", s->sim.tracking_noise_mm, "Tracking error, 3-D RMS in mm")
      ->capture_default_str();
  us->add_option("--rotation-noise", s->sim.rotation_noise_deg, "Marker orientation error per axis, degrees")
      ->capture_default_str();
  us->add_option("--radius", s->sim.radius_mm, "Sphere radius in mm")->capture_default_str();
  us->add_option("--centre", s->centre, "Sphere centre x,y,z in camera space, mm")->capture_default_str();
  us->add_option("--speed-of-sound", s->sim.speed_of_sound_m_per_s, "Speed of sound in m/s")
      ->capture_default_str();
  us->add_option("--view-cone", s->sim.view_cone_deg, "Cone (deg) of surface normals the camera allows")
      ->capture_default_str();
  us->add_option("--max-incidence", s->sim.max_incidence_deg, "Largest beam incidence on the sphere, deg")
      ->capture_default_str();
  us->add_option("--noise-counts", s->sim.noise_counts, "A-line noise SD in ADC counts")->capture_default_str();
  us->add_option("--clutter", s->sim.clutter_echoes, "Clutter echoes per A-line")->capture_default_str();
  us->add_flag("--no-a-lines", s->no_a_lines, "Write exact distances (distance_mm) instead of A-lines");
  us->add_option("--seed", s->sim.seed, "Random seed")->capture_default_str();
  us->add_option("--csv", s->csv, "Also write the CSV form (16 pose numbers + detected distance per line)");
  us->add_option("--out", s->out, "Output session JSON")->required();
  us->callback([s] { run_us_session(*s); });

  auto p = std::make_shared<PivotArgs>();
  CLI::App* pivot = simulate.add_subcommand("pivot-poses", "Simulate pivoting poses of a mechanical probe");
  pivot->add_option("--tip", p->tip, "Tip x,y,z in the marker frame, mm")->capture_default_str();
  pivot->add_option("--pivot", p->pivot, "Pivot point x,y,z in camera space, mm")->capture_default_str();
  pivot->add_option("--poses", p->poses, "Number of poses")->capture_default_str();
  pivot->add_option("--max-tilt", p->max_tilt, "Largest tilt from the camera direction, deg")->capture_default_str();
  pivot->add_option("--tracking-noise", p->noise, "Tracking error, 3-D RMS in mm")->capture_default_str();
  pivot->add_option("--seed", p->seed, "Random seed")->capture_default_str();
  pivot->add_option("--out", p->out, "Output CSV")->required();
  pivot->callback([p] { run_pivot_poses(*p); });
}

}  // namespace

ORTHOSIM_REGISTER_COMMAND(register_simulate_calibration_commands);

}  // namespace orthosim::cli
