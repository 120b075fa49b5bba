// `orthosim anatomy alpha`: the alpha angle of the femoral head–neck junction (Nötzli; §2.2,
// Fig. 2-8) measured on a femur mesh, per clock position and the maximum.
#include <cmath>
#include <iostream>
#include <optional>
#include <string>

#include <fmt/format.h>

#include "command.hpp"
#include "json_values.hpp"
#include "orthosim/anatomy/alpha_angle.hpp"
#include "orthosim/anatomy/landmarks.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/core/provenance.hpp"
#include "orthosim/mesh/io.hpp"
#include "orthosim/phantom/hip_phantom.hpp"

namespace orthosim::cli {
namespace {

struct AlphaOptions {
  std::string femur;
  std::string landmarks;
  std::string clock = "all";
  std::string side;
  double tolerance = 0.5;
  bool json = false;
  std::string out;
};

void run_alpha(const AlphaOptions& o) {
  const mesh::TriangleMesh femur = mesh::read_mesh(o.femur);
  const anatomy::Landmarks lm = anatomy::read_landmarks(o.landmarks);
  const Eigen::Vector3d fhc = lm.at("FHC");
  const Eigen::Vector3d med = lm.at("FE_MED");
  const Eigen::Vector3d lat = lm.at("FE_LAT");
  const Eigen::Vector3d superior = fhc - 0.5 * (med + lat);
  if (superior.norm() < 1e-6) throw InputError(o.landmarks, "FHC coincides with the epicondyle midpoint");
  const Eigen::Vector3d lateral = lat - med;
  const Eigen::Vector3d cross = lateral.cross(superior);
  if (cross.norm() < 1e-9 * lateral.norm() * superior.norm()) {
    throw InputError(o.landmarks, "FHC, FE_MED and FE_LAT are collinear");
  }
  // lateral × superior points anterior for a left femur and posterior for a right one
  // (X lateral, Z superior, Y posterior: X × Z = −Y).
  std::string side = o.side;
  std::string side_source = "--side";
  if (side.empty()) {
    if (lm.has("ASIS_L") && lm.has("ASIS_R")) {
      side = (fhc - lm.at("ASIS_L")).norm() < (fhc - lm.at("ASIS_R")).norm() ? "left" : "right";
      side_source = "nearest ASIS landmark";
    } else {
      throw InputError(o.landmarks, "no ASIS_L/ASIS_R to tell the side: pass --side left|right");
    }
  }
  if (side != "left" && side != "right") throw InputError("--side", "must be left or right, not '" + side + "'");
  const Eigen::Vector3d anterior = (side == "left" ? 1.0 : -1.0) * cross.normalized();

  std::optional<double> only;
  if (o.clock != "all") only = phantom::parse_clock(o.clock, "--clock");
  anatomy::AlphaAngleOptions ao;
  if (!(o.tolerance > 0.0) || o.tolerance > 3.0) throw InputError("--tolerance-mm", "must be in (0, 3] mm");
  ao.tolerance_mm = o.tolerance;
  ao.source = o.femur;
  const anatomy::AlphaAngleResult r = anatomy::measure_alpha_angle(femur, fhc, superior.normalized(), anterior, ao, only);

  nlohmann::json doc = make_output_document("orthosim.anatomy.alpha/1");
  doc["inputs"] = {{"femur", describe_input(o.femur)}, {"landmarks", describe_input(o.landmarks)}};
  doc["parameters"] = {{"clock", o.clock}, {"side", side}, {"side_source", side_source},
                       {"tolerance_mm", o.tolerance},
                       {"clock_convention", "12 superior, 3 anterior (both sides)"}};
  doc["head"] = {{"centre_mm", {r.head_centre.x(), r.head_centre.y(), r.head_centre.z()}},
                 {"radius_mm", r.head_radius},
                 {"fit_rms_mm", r.head_fit_rms},
                 {"fit_points", r.head_fit_points}};
  doc["neck"] = {{"centre_mm", {r.neck_centre.x(), r.neck_centre.y(), r.neck_centre.z()}},
                 {"axis", {r.neck_axis.x(), r.neck_axis.y(), r.neck_axis.z()}}};
  nlohmann::json clocks = nlohmann::json::array();
  for (const auto& c : r.clocks) {
    clocks.push_back({{"clock", phantom::format_clock(c.clock_h)}, {"alpha_deg", finite_or_null(c.alpha_deg)}});
  }
  doc["clocks"] = clocks;
  doc["max_alpha_deg"] = finite_or_null(r.max_alpha_deg);
  doc["max_clock"] = phantom::format_clock(r.max_clock_h);
  if (!o.out.empty()) write_json_atomically(o.out, doc);
  if (o.json) {
    std::cout << doc.dump(2) << "\n";
    return;
  }
  std::cout << fmt::format("head: centre ({:.2f}, {:.2f}, {:.2f}) mm, radius {:.2f} mm (rms {:.3f} mm)\n",
                           r.head_centre.x(), r.head_centre.y(), r.head_centre.z(), r.head_radius,
                           r.head_fit_rms);
  for (const auto& c : r.clocks) {
    std::cout << fmt::format("  {:>5}  alpha {}\n", phantom::format_clock(c.clock_h),
                             std::isfinite(c.alpha_deg) ? fmt::format("{:.1f} deg", c.alpha_deg) : "not exceeded");
  }
  std::cout << fmt::format("max alpha {:.1f} deg at {}\n", r.max_alpha_deg, phantom::format_clock(r.max_clock_h));
}

void register_anatomy_commands(CLI::App& root) {
  CLI::App& anatomy = group(root, "anatomy", "Anatomical measurements on bone models");
  auto o = std::make_shared<AlphaOptions>();
  CLI::App* cmd = anatomy.add_subcommand("alpha", "Alpha angle of the head-neck junction (Notzli, Fig. 2-8)");
  cmd->add_option("--femur", o->femur, "femur mesh (STL, OBJ, PLY, VTP), mm")->required();
  cmd->add_option("--landmarks", o->landmarks, "landmarks with FHC, FE_MED, FE_LAT (.mrk.json or .csv)")->required();
  cmd->add_option("--clock", o->clock, "all (12 positions + maximum) or one position like 3:00")->capture_default_str();
  cmd->add_option("--side", o->side, "left | right (default: from the nearest ASIS landmark)");
  cmd->add_option("--tolerance-mm", o->tolerance, "contour exceeds the circle when beyond radius + this")->capture_default_str();
  cmd->add_flag("--json", o->json, "print the JSON document instead of the table");
  cmd->add_option("--out", o->out, "also write the JSON document to this file");
  cmd->callback([o] { run_alpha(*o); });
}

}  // namespace

ORTHOSIM_REGISTER_COMMAND(register_anatomy_commands);

}  // namespace orthosim::cli
