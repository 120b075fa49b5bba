#pragma once
// The demo's stages (demo_stages.cpp) and the runner they use (demo_command.cpp).
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <initializer_list>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace orthosim::cli {

class DemoRun {
 public:
  DemoRun(std::filesystem::path staging, bool quick, std::uint64_t seed);
  /// Runs one stage: a progress line on stderr at start and end; its JSON goes into the summary.
  void stage(const std::string& name, const std::string& description, const std::function<nlohmann::json()>& body);
  /// Runs `orthosim args…` as a child in the output directory (so that every path the outputs
  /// record is relative to it and stays valid when it is renamed); returns its stdout; throws
  /// with the child's last error line.
  /// Runs `orthosim args…` in the staging directory; an exit code outside `accepted` fails the stage.
  std::string run(const std::vector<std::string>& args, std::initializer_list<int> accepted = {0}) const;
  void progress(const std::string& what) const;
  nlohmann::json read_json(const std::filesystem::path& relative) const;
  /// `relative` as the child commands see it (they run inside the output directory).
  std::string path(const std::string& relative) const { return relative; }
  /// `relative` for this process's own file operations.
  std::filesystem::path local(const std::string& relative) const { return staging_ / relative; }
  bool quick() const { return quick_; }
  std::string seed() const { return std::to_string(seed_); }
  double elapsed_s() const;
  const nlohmann::json& summary() const { return summary_; }
  const nlohmann::json& timings() const { return timings_; }

 private:
  std::filesystem::path staging_;
  bool quick_;
  std::uint64_t seed_;
  std::chrono::steady_clock::time_point start_;
  std::string stage_ = "demo";
  nlohmann::json summary_ = nlohmann::json::object();
  nlohmann::json timings_ = nlohmann::json::array();
};

/// All stages, in order.
void run_demo_stages(DemoRun& run);

/// The final summary printed on stdout (plain text tables).
std::string format_demo_summary(const nlohmann::json& summary);

}  // namespace orthosim::cli
