// `orthosim verify impingement`: the in-silico precision and accuracy verification of the
// impingement detection (§5.2, Tables 5-2 and 5-3) on the verification phantom with simulated
// tracking noise.
#include <iostream>
#include <string>

#include <fmt/format.h>

#include "command.hpp"
#include "orthosim/core/atomic_file.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/core/provenance.hpp"
#include "orthosim/phantom/verification_phantom.hpp"

namespace orthosim::cli {
namespace {

struct VerifyImpingementOptions {
  std::uint64_t seed = 1;
  std::string out;
  std::string mode = "exact";
  double noise = 0.25;
  double press = 0.25;
  double threshold = 0.1;
  int poses = 100;
};

const char* kCategory[3] = {"far", "close", "contact"};

nlohmann::json vec(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

void run(const VerifyImpingementOptions& o) {
  if (o.mode != "exact" && o.mode != "seed") throw InputError("--mode", "must be exact or seed, got '" + o.mode + "'");
  if (!(o.noise >= 0)) throw InputError("--noise", "must be ≥ 0 mm");
  if (!(o.press >= 0)) throw InputError("--press", "must be ≥ 0 mm");
  if (o.poses < 1) throw InputError("--poses", "must be at least 1");
  ensure_output_directory(o.out);
  const auto ph = phantom::make_verification_phantom();
  phantom::ImpingementVerificationOptions vo;
  vo.seed = o.seed;
  vo.tracking_rms_mm = o.noise;
  vo.press_mm = o.press;
  vo.threshold_mm = o.threshold;
  vo.precision_poses = o.poses;
  vo.seed_mode = o.mode == "seed";
  const auto v = phantom::run_impingement_verification(ph, vo);

  nlohmann::json params = {{"mode", o.mode},
                           {"tracking_rms_mm", vo.tracking_rms_mm},
                           {"marker_lever_mm", vo.marker_lever_mm},
                           {"press_mm", vo.press_mm},
                           {"touching_threshold_mm", vo.threshold_mm},
                           {"precision_tests", vo.precision_tests},
                           {"precision_poses", vo.precision_poses},
                           {"accuracy_tests", vo.accuracy_tests},
                           {"accuracy_poses_per_category", vo.accuracy_poses},
                           {"shaft_radius_mm", ph.options.shaft_radius_mm},
                           {"spike_half_angle_deg", ph.options.spike_half_angle_deg}};

  // Table 5-2.
  nlohmann::json prec = make_output_document("orthosim.verify_impingement_precision/1");
  prec["seed"] = o.seed;
  prec["parameters"] = params;
  prec["measured"] = {{"location_mm", vec(v.true_tip)}, {"angle_deg", v.true_angle_deg}};
  prec["tests"] = nlohmann::json::array();
  std::string csv = "category,x_mm,y_mm,z_mm,distance_error_mm,angle_deg,angular_error_deg,detected_poses\n";
  csv += fmt::format("measured,{},{},{},,{},,\n", v.true_tip.x(), v.true_tip.y(), v.true_tip.z(), v.true_angle_deg);
  auto row_json = [&](const phantom::PrecisionRow& r) {
    return nlohmann::json{{"location_mm", vec(r.mean_location)}, {"distance_error_mm", r.distance_error_mm},
                          {"angle_deg", r.angle_deg}, {"angular_error_deg", r.angular_error_deg},
                          {"detected_poses", r.detected}};
  };
  auto row_csv = [&](const std::string& name, const phantom::PrecisionRow& r) {
    return fmt::format("{},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f},{}\n", name, r.mean_location.x(), r.mean_location.y(),
                       r.mean_location.z(), r.distance_error_mm, r.angle_deg, r.angular_error_deg, r.detected);
  };
  for (std::size_t i = 0; i < v.precision.size(); ++i) {
    prec["tests"].push_back(row_json(v.precision[i]));
    csv += row_csv("test " + std::to_string(i + 1), v.precision[i]);
  }
  prec["mean"] = row_json(v.precision_mean);
  prec["sd"] = row_json(v.precision_sd);
  prec["dissertation"] = {{"distance_error_mm", {0.53, 0.06}}, {"angular_error_deg", {0.28, 0.03}}};
  csv += row_csv("mean", v.precision_mean) + row_csv("sd", v.precision_sd);

  // Table 5-3.
  nlohmann::json acc = make_output_document("orthosim.verify_impingement_accuracy/1");
  acc["seed"] = o.seed;
  acc["parameters"] = params;
  acc["tests"] = nlohmann::json::array();
  std::string acsv = "test,category,TP,TN,FP,FN\n";
  for (std::size_t i = 0; i < v.accuracy.size(); ++i) {
    nlohmann::json t;
    for (int c = 0; c < 3; ++c) {
      const auto& r = v.accuracy[i];
      t[kCategory[c]] = {{"TP", r.tp[c]}, {"TN", r.tn[c]}, {"FP", r.fp[c]}, {"FN", r.fn[c]}};
      acsv += fmt::format("{},{},{},{},{},{}\n", i + 1, kCategory[c], r.tp[c], r.tn[c], r.fp[c], r.fn[c]);
    }
    acc["tests"].push_back(t);
  }
  for (int c = 0; c < 3; ++c) acc["accuracy_percent"][kCategory[c]] = v.accuracy_percent[c];
  acc["dissertation_accuracy_percent"] = {{"far", 100}, {"close", 100}, {"contact", 96}};
  for (int c = 0; c < 3; ++c) acsv += fmt::format("accuracy,{},{:.1f}%,,,\n", kCategory[c], v.accuracy_percent[c]);

  const std::filesystem::path dir(o.out);
  write_json_atomically(dir / "precision.json", prec);
  write_text_atomically(dir / "precision.csv", csv);
  write_json_atomically(dir / "accuracy.json", acc);
  write_text_atomically(dir / "accuracy.csv", acsv);

  std::cout << fmt::format("precision (Table 5-2, {} tests x {} poses): distance error {:.3f} ± {:.3f} mm, "
                           "angular error {:.3f} ± {:.3f} deg (dissertation 0.53 ± 0.06 mm, 0.28 ± 0.03 deg)\n",
                           vo.precision_tests, vo.precision_poses, v.precision_mean.distance_error_mm,
                           v.precision_sd.distance_error_mm, v.precision_mean.angular_error_deg,
                           v.precision_sd.angular_error_deg);
  std::cout << fmt::format("accuracy (Table 5-3, {} tests x {} poses): far {:.1f}%, close {:.1f}%, contact {:.1f}% "
                           "(dissertation 100%, 100%, 96%)\n",
                           vo.accuracy_tests, vo.accuracy_poses, v.accuracy_percent[0], v.accuracy_percent[1],
                           v.accuracy_percent[2]);
  std::cout << "written: " << (dir / "precision.json").string() << ", precision.csv, accuracy.json, accuracy.csv\n";
}

void register_verify_impingement(CLI::App& root) {
  CLI::App& verify = group(root, "verify", "In-silico verification experiments of the dissertation");
  auto opts = std::make_shared<VerifyImpingementOptions>();
  CLI::App* cmd = verify.add_subcommand(
      "impingement", "Precision and accuracy of impingement detection on the verification phantom (Tables 5-2, 5-3)");
  cmd->add_option("--seed", opts->seed, "random seed (default 1)");
  cmd->add_option("--out", opts->out, "output directory")->required();
  cmd->add_option("--mode", opts->mode, "narrow phase: exact (default) or seed");
  cmd->add_option("--noise", opts->noise, "tracking noise, mm RMS (default 0.25)");
  cmd->add_option("--press", opts->press, "precision test: shaft pressed onto the tip by this many mm (default 0.25)");
  cmd->add_option("--threshold", opts->threshold, "touching threshold, mm (default 0.1)");
  cmd->add_option("--poses", opts->poses, "tracked poses per precision test (default 100)");
  cmd->callback([opts] { run(*opts); });
}

}  // namespace
ORTHOSIM_REGISTER_COMMAND(register_verify_impingement);
}  // namespace orthosim::cli
