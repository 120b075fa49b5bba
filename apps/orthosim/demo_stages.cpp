// The demo's stages (issue "The main job"), each a sequence of the public subcommands.
#include <cmath>

#include <fmt/format.h>

#include "demo_stages.hpp"
#include "embedded_examples.hpp"
#include "orthosim/core/atomic_file.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/core/provenance.hpp"

namespace orthosim::cli {
namespace {

nlohmann::json stage_phantoms(DemoRun& run) {
  nlohmann::json result = nlohmann::json::object();
  for (const std::string variant : {"healthy", "cam"}) {
    const std::string dir = "phantoms/" + variant;
    std::vector<std::string> args = {"phantom", "hip", "--side", "left", "--variant", variant, "--seed", run.seed(),
                                     "--out", run.path(dir)};
    if (run.quick()) args.insert(args.end(), {"--facets", "30000"});
    run.run(args);
    for (const std::string bone : {"pelvis", "femur"}) {
      run.run({"mesh", "prepare", run.path(dir + "/" + bone + ".stl"), "--max-edge", "4", "--out",
               run.path(dir + "/" + bone + "_prepared.stl"), "--json"});
    }
    result[variant] = run.read_json(dir + "/phantom.json");
  }
  return result;
}

// ROM of both hips on their prepared meshes (Table 5-5 side by side) and a ROM map of the cam hip.
nlohmann::json stage_rom(DemoRun& run) {
  nlohmann::json result = nlohmann::json::object();
  for (const std::string variant : {"healthy", "cam"}) {
    const std::string dir = "phantoms/" + variant;
    std::vector<std::string> args = {"rom", "--pelvis", run.path(dir + "/pelvis_prepared.stl"), "--femur",
                                     run.path(dir + "/femur_prepared.stl"), "--landmarks",
                                     run.path(dir + "/landmarks.mrk.json"), "--out", run.path("rom/" + variant)};
    if (variant == "cam") {
      args.insert(args.end(), {"--map", run.quick() ? "flexion:0:120:8,rotation:-60:60:8" : "flexion:0:120:2,rotation:-60:60:2"});
    }
    run.run(args);
    result[variant] = run.read_json("rom/" + variant + "/rom.json");
  }
  return result;
}

// The surgical plan (§5.2, Figs. 5-14..5-17): the bone to remove from the cam femur so that it
// reaches the healthy femur's ir90, verified by re-simulating all six movements. The full demo
// also runs the dissertation's seed method on the same target for comparison.
nlohmann::json stage_resection(DemoRun& run) {
  const nlohmann::json healthy = run.read_json("rom/healthy/rom.json");
  double target = 0;
  for (const auto& m : healthy["motions"])
    if (m["name"] == "ir90") target = m["rom_deg"].get<double>();
  if (!(target > 0)) throw ComputationError("demo: the healthy hip's ir90 is missing from rom/healthy/rom.json");
  const std::string dir = "phantoms/cam";
  const std::string target_arg = fmt::format("ir90:{:.2f}", std::floor(target * 100) / 100);
  nlohmann::json result = nlohmann::json::object();
  std::vector<std::string> methods = {"volume"};
  if (!run.quick()) methods.push_back("seed");
  for (const auto& method : methods) {
    const std::string out = method == "volume" ? "resection" : "resection/seed_method";
    run.run({"resect", "--pelvis", run.path(dir + "/pelvis_prepared.stl"), "--femur", run.path(dir + "/femur_prepared.stl"),
             "--landmarks", run.path(dir + "/landmarks.mrk.json"), "--target", target_arg, "--method", method, "--out",
             run.path(out), "--quiet"},
            {0, 3});  // 3: planned but short of the target — shown in the summary and the report
    const nlohmann::json plan = run.read_json(out + "/resection.json");
    result[method] = {{"target", target_arg}, {"reached", plan.value("reached", false)},
                      {"total_volume_mm3", plan["total_volume_mm3"]},
                      {"regions", plan["regions"].size()}, {"closed_loop", plan["closed_loop"]},
                      {"alpha_deg", plan["alpha_deg"]}, {"neck_area_mm2", plan["neck_area_mm2"]},
                      {"timing_ms", plan["timing_ms"]}};
  }
  result["healthy_ir90_deg"] = target;
  return result;
}

// The chapter-4 study of examples/chapter4.json on the demo's healthy femur; --quick reduces
// the Monte-Carlo count (stated in the summary).
nlohmann::json stage_registration(DemoRun& run) {
  nlohmann::json config = nlohmann::json::parse(kChapter4StudyJson);
  // Paths in a study config are relative to the config file.
  config["model"] = "../phantoms/healthy/femur_prepared.stl";
  config["landmarks"] = "../phantoms/healthy/landmarks.mrk.json";
  const int mc = run.quick() ? 20 : config["defaults"].value("mc", 100);
  config["defaults"]["mc"] = mc;
  config["defaults"]["seed"] = std::stoull(run.seed());
  ensure_output_directory(run.local("registration"));
  write_json_atomically(run.local("registration/study_config.json"), config);
  run.run({"register", "study", "--config", run.path("registration/study_config.json"), "--out",
           run.path("registration")});
  nlohmann::json result = run.read_json("registration/study.json");
  result["monte_carlo_iterations"] = mc;
  if (run.quick()) result["note"] = fmt::format("--quick: {} Monte-Carlo iterations instead of 100", mc);
  return result;
}

// Five simulated sessions with the dissertation's true and CMM offsets (§3.3), calibrated
// together so the output carries the Table 3-2 / 3-3 analogues.
nlohmann::json stage_calibration(DemoRun& run) {
  ensure_output_directory(run.local("calibration"));
  std::vector<std::string> calibrate = {"calibrate", "us", "--out", run.path("calibration/calibration.json")};
  for (int i = 1; i <= 5; ++i) {
    const std::string session = run.path(fmt::format("calibration/session_{}.json", i));
    run.run({"simulate", "us-session", "--true-offset=-27.34,-0.03,-201.36", "--cmm-offset=-27,0,-202",
             "--points", "30", "--tracking-noise", "0.25", "--radius", "25.35", "--seed",
             std::to_string(std::stoull(run.seed()) * 100 + static_cast<unsigned>(i)), "--out", session});
    calibrate.insert(calibrate.end(), {"--session", session});
  }
  run.run(calibrate);
  const nlohmann::json cal = run.read_json("calibration/calibration.json");
  return {{"offset_mm", cal["offset_mm"]}, {"offset_std_mm", cal["offset_std_mm"]},
          {"rms_before_mm", cal["rms_before_mm"]}, {"rms_after_mm", cal["rms_after_mm"]},
          {"repeatability", cal["repeatability"]}, {"true_offset_mm", {-27.34, -0.03, -201.36}}};
}

nlohmann::json stage_verification(DemoRun& run) {
  run.run({"verify", "impingement", "--seed", run.seed(), "--out", run.path("verification")});
  return {{"precision", run.read_json("verification/precision.json")},
          {"accuracy", run.read_json("verification/accuracy.json")}};
}

}  // namespace

void run_demo_stages(DemoRun& run) {
  run.stage("phantoms", "generate healthy and cam left hips, prepare them (weld, remesh, checks)",
            [&] { return stage_phantoms(run); });
  run.stage("rom", "range of motion of the healthy and cam hips (Table 5-5), ROM map of the cam hip",
            [&] { return stage_rom(run); });
  run.stage("resection", "resect the cam femur to the healthy hip's ir90 and verify by re-simulation (Figs. 5-14..5-17)",
            [&] { return stage_resection(run); });
  run.stage("registration", "chapter-4 registration study on the healthy femur",
            [&] { return stage_registration(run); });
  run.stage("calibration", "simulated A-mode ultrasound calibration: 5 sessions (Tables 3-2, 3-3)",
            [&] { return stage_calibration(run); });
  run.stage("verification", "in-silico impingement verification (Tables 5-2, 5-3)",
            [&] { return stage_verification(run); });
}

std::string format_demo_summary(const nlohmann::json& summary) {
  std::string text = "orthosim demo summary\n";
  for (const auto& t : summary["timing_s"]) {
    text += fmt::format("  {:<14} {:7.1f} s  {}\n", t["stage"].get<std::string>(), t["seconds"].get<double>(),
                        t["description"].get<std::string>());
  }
  text += fmt::format("  {:<14} {:7.1f} s\n", "total", summary["total_s"].get<double>());
  return text;
}

}  // namespace orthosim::cli
