// `orthosim phantom verify`: writes the verification phantom of §5.2 (Fig. 5-9): the shaft in
// its own frame, the base with the spike in the phantom frame, and phantom.json with the tip.
#include <iostream>
#include <string>

#include "command.hpp"
#include "orthosim/core/atomic_file.hpp"
#include "orthosim/core/provenance.hpp"
#include "orthosim/core/transform.hpp"
#include "orthosim/mesh/io.hpp"
#include "orthosim/phantom/verification_phantom.hpp"

namespace orthosim::cli {
namespace {

struct PhantomVerifyOptions {
  std::string out;
  double shaft_radius = 6.0;
};

void run(const PhantomVerifyOptions& o) {
  ensure_output_directory(o.out);
  phantom::VerificationPhantomOptions po;
  po.shaft_radius_mm = o.shaft_radius;
  const auto ph = phantom::make_verification_phantom(po);
  const std::filesystem::path dir(o.out);
  mesh::write_mesh(dir / "shaft.stl", ph.shaft);
  mesh::write_mesh(dir / "base.stl", ph.base);
  nlohmann::json doc = make_output_document("orthosim.verification_phantom/1");
  doc["parameters"] = {{"tip_mm", {po.tip.x(), po.tip.y(), po.tip.z()}},
                       {"shaft_radius_mm", po.shaft_radius_mm},
                       {"shaft_length_mm", po.shaft_length_mm},
                       {"spike_length_mm", po.spike_length_mm},
                       {"spike_half_angle_deg", po.spike_half_angle_deg},
                       {"segments", po.segments}};
  doc["frames"] = {{"base.stl", "phantom frame: origin at the shaft's rotation centre, z superior"},
                   {"shaft.stl", "shaft frame: origin at the rotation centre, axis +z"}};
  doc["tip_mm"] = {ph.tip.x(), ph.tip.y(), ph.tip.z()};
  doc["tip_angle_from_z_deg"] = ph.tip_angle_deg();
  doc["spike_apex_direction"] = {ph.approach.x(), ph.approach.y(), ph.approach.z()};
  doc["phantom_from_shaft_touching"] = matrix4_to_json(ph.shaft_pose(0.0));
  doc["facets"] = {{"shaft", ph.shaft.triangle_count()}, {"base", ph.base.triangle_count()}};
  write_json_atomically(dir / "phantom.json", doc);
  std::cout << "written: " << (dir / "shaft.stl").string() << ", base.stl, phantom.json (tip "
            << ph.tip.transpose() << " mm, " << ph.tip_angle_deg() << " deg from z)\n";
}

void register_phantom_verify(CLI::App& root) {
  CLI::App& ph = group(root, "phantom", "Built-in phantoms with known truth");
  auto opts = std::make_shared<PhantomVerifyOptions>();
  CLI::App* cmd = ph.add_subcommand("verify", "The impingement verification phantom of §5.2 (shaft and spiked base)");
  cmd->add_option("--out", opts->out, "output directory")->required();
  cmd->add_option("--shaft-radius", opts->shaft_radius, "shaft radius, mm (default 6)");
  cmd->callback([opts] { run(*opts); });
}

}  // namespace
ORTHOSIM_REGISTER_COMMAND(register_phantom_verify);
}  // namespace orthosim::cli
