// The demo's six stages (issue "The main job"), each a sequence of the public subcommands.
#include <fmt/format.h>

#include "demo_stages.hpp"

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

}  // namespace

void run_demo_stages(DemoRun& run) {
  run.stage("phantoms", "generate healthy and cam left hips, prepare them (weld, remesh, checks)",
            [&] { return stage_phantoms(run); });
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
