// `orthosim phantom hip`: the parametric hip phantom (issue 3; dissertation §2.2, §5.2) —
// healthy / cam / pincer / mixed, left or right — written as STL meshes, landmarks, per-triangle
// region labels and phantom.json with every parameter and the measured truth.
#include <chrono>
#include <iostream>
#include <optional>
#include <string>

#include <fmt/format.h>

#include "command.hpp"
#include "orthosim/anatomy/side.hpp"
#include "orthosim/core/atomic_file.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/phantom/hip_phantom.hpp"

namespace orthosim::cli {
namespace {

struct PhantomHipOptions {
  std::string side = "left";
  std::string variant = "healthy";
  std::optional<double> alpha;
  std::string cam_clock = "2:30";
  double cam_arc = phantom::HipPhantomParameters{}.cam_arc_deg;
  std::optional<double> cam_height;
  std::optional<double> ce;
  std::string pincer_clock = "1:30";
  double head_radius = 24.0;
  double neck_shaft = 130.0;
  double anteversion = 12.0;
  double joint_space = 3.0;
  double inclination = 45.0;
  double acetabular_anteversion = 18.0;
  std::size_t facets = 65000;
  std::optional<std::size_t> pelvis_facets;
  std::uint64_t seed = 0;
  std::string out;
};

void run(const PhantomHipOptions& o) {
  phantom::HipPhantomParameters p;
  // The phantom takes the full words only (no "l"/"r" as elsewhere), as it always has.
  if (o.side != "left" && o.side != "right") throw InputError("--side", "side must be left or right, not '" + o.side + "'");
  p.side = anatomy::parse_side(o.side);
  p.variant = phantom::parse_hip_variant(o.variant);
  p.alpha_deg = o.alpha;
  p.cam_clock_h = phantom::parse_clock(o.cam_clock, "--cam-clock");
  p.cam_arc_deg = o.cam_arc;
  p.cam_height_mm = o.cam_height;
  p.ce_angle_deg = o.ce;
  p.pincer_clock_h = phantom::parse_clock(o.pincer_clock, "--pincer-clock");
  p.head_radius_mm = o.head_radius;
  p.neck_shaft_angle_deg = o.neck_shaft;
  p.femoral_anteversion_deg = o.anteversion;
  p.joint_space_mm = o.joint_space;
  p.acetabular_inclination_deg = o.inclination;
  p.acetabular_anteversion_deg = o.acetabular_anteversion;
  p.femur_facets = o.facets;
  // The dissertation's models: pelvis 81 200, femur 67 224 facets (Table 5-1); keep that ratio.
  p.pelvis_facets = o.pelvis_facets.value_or(static_cast<std::size_t>(o.facets * 80.0 / 65.0 + 0.5));
  p.seed = o.seed;
  p.validate();
  ensure_output_directory(o.out);
  const auto t0 = std::chrono::steady_clock::now();
  const phantom::HipPhantom ph = phantom::make_hip_phantom(p);
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  phantom::write_hip_phantom(ph, o.out);
  std::cout << fmt::format("phantom hip ({} {}): pelvis {} facets, femur {} facets, generated in {:.0f} ms\n",
                           anatomy::to_string(p.side), phantom::to_string(p.variant),
                           ph.pelvis.triangle_count(), ph.femur.triangle_count(), ms);
  std::cout << fmt::format("  alpha angle (measured on femur.stl): max {:.1f} deg at {}; CE angle {:.1f} deg\n",
                           ph.truth.alpha_max_deg, phantom::format_clock(ph.truth.alpha_max_clock_h),
                           ph.truth.ce_angle_deg);
  std::cout << "  wrote " << o.out << "/{pelvis.stl, femur.stl, landmarks.mrk.json, landmarks.csv, "
            << "pelvis_regions.csv, femur_regions.csv, phantom.json}\n";
}

void register_phantom_hip(CLI::App& root) {
  CLI::App& phantom_group = group(root, "phantom", "Built-in synthetic data: hip phantom, verification phantom");
  auto o = std::make_shared<PhantomHipOptions>();
  CLI::App* cmd = phantom_group.add_subcommand(
      "hip", "Parametric hip phantom (hemipelvis + proximal femur, neutral pose, pelvic frame)");
  cmd->add_option("--side", o->side, "left | right (right = exact mirror of left)")->capture_default_str();
  cmd->add_option("--variant", o->variant, "healthy | cam | pincer | mixed")->capture_default_str();
  cmd->add_option("--alpha-deg", o->alpha, "cam/mixed: alpha angle to produce (default 70)");
  cmd->add_option("--cam-clock", o->cam_clock, "cam/mixed: lesion centre on the neck clock (12 superior, 3 anterior)")->capture_default_str();
  cmd->add_option("--cam-arc-deg", o->cam_arc, "cam/mixed: full arc width of the lesion (degrees)")->capture_default_str();
  cmd->add_option("--cam-height-mm", o->cam_height, "cam/mixed: lesion prominence (default grows with alpha)");
  cmd->add_option("--ce-deg", o->ce, "lateral centre-edge angle (default 30; pincer/mixed 40)");
  cmd->add_option("--pincer-clock", o->pincer_clock, "pincer/mixed: centre of the rim over-coverage (acetabular clock)")->capture_default_str();
  cmd->add_option("--head-radius-mm", o->head_radius, "femoral head radius")->capture_default_str();
  cmd->add_option("--neck-shaft-deg", o->neck_shaft, "neck-shaft angle")->capture_default_str();
  cmd->add_option("--anteversion-deg", o->anteversion, "femoral anteversion")->capture_default_str();
  cmd->add_option("--joint-space-mm", o->joint_space, "gap between head and acetabulum")->capture_default_str();
  cmd->add_option("--inclination-deg", o->inclination, "acetabular inclination (radiographic)")->capture_default_str();
  cmd->add_option("--acetabular-anteversion-deg", o->acetabular_anteversion, "acetabular anteversion (radiographic)")->capture_default_str();
  cmd->add_option("--facets", o->facets, "femur facet target (the pelvis gets 80/65 of it)")->capture_default_str();
  cmd->add_option("--pelvis-facets", o->pelvis_facets, "pelvis facet target (overrides the ratio)");
  cmd->add_option("--seed", o->seed, "recorded in phantom.json (the generator has no random element)")->capture_default_str();
  cmd->add_option("--out", o->out, "output directory (created)")->required();
  cmd->callback([o] { run(*o); });
}

}  // namespace

ORTHOSIM_REGISTER_COMMAND(register_phantom_hip);

}  // namespace orthosim::cli
