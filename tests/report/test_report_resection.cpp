// The resection section of the report (issue 22): a hand-written resection.json with the
// "metrics" object (resection/metrics.hpp), a target not reached and a depth map, and an older
// resection.json without any of them.
#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include <unistd.h>

#include <nlohmann/json.hpp>

#include "orthosim/core/atomic_file.hpp"
#include "orthosim/mesh/io.hpp"
#include "orthosim/mesh/primitives.hpp"
#include "orthosim/report/directory_report.hpp"
#include "orthosim/resection/metrics.hpp"

namespace orthosim::report {
namespace {

std::filesystem::path resection_report_dir(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() / ("orthosim-report-" + name + "-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

std::size_t resection_count(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (std::size_t p = text.find(what); p != std::string::npos; p = text.find(what, p + 1)) ++n;
  return n;
}

TEST(ResectionReport, ShowsTheMetricsTheDepthMapAndATargetNotReached) {
  const auto dir = resection_report_dir("metrics");
  nlohmann::json clocks = nlohmann::json::array();
  for (int c = 0; c < 24; ++c) {
    const double before = c >= 2 && c <= 7 ? 68.0 : 42.0;
    const double after = c == 3 || c == 4 ? 51.5 : before;
    clocks.push_back({{"clock_h", 0.5 * c}, {"alpha_deg", {{"before", before}, {"after", after}}}});
  }
  const nlohmann::json j = {
      {"schema", "orthosim.resection/1"},
      {"method", "volume"},
      {"total_volume_mm3", 321.5},
      {"reached", false},
      {"messages", {"ir90: the resected femur reaches 30.10°, short of the target 34.86°"}},
      {"regions", {{{"volume_mm3", 321.5}, {"max_depth_mm", 3.2}, {"clock", "1:30"}}}},
      {"closed_loop",
       {{{"motion", "ir90"}, {"target_deg", 34.86}, {"before_deg", 12.0}, {"after_deg", 30.1}, {"reached", false}},
        {{"motion", "flexion"}, {"target_deg", nullptr}, {"before_deg", 110.0}, {"after_deg", 111.0}}}},
      {"metrics",
       {{"alpha", {{"max_deg", {{"before", 69.9}, {"after", 55.2}}}, {"max_clock", {{"before", "2:15"}, {"after", "3:00"}}}}},
        {"clocks", clocks},
        {"anterior",
         {{"clock_h", 3.0},
          {"alpha_deg", {{"before", 68.0}, {"after", 68.0}}},
          {"offset_mm", {{"before", 8.81}, {"after", 9.75}}},
          {"offset_ratio", {{"before", 0.1835}, {"after", 0.2031}}}}},
        {"neck_sections",
         {{"at_junction", {{"distance_mm", 18.1}, {"area_mm2", {{"before", 1008.7}, {"after", 981.8}}}}},
          {"minimum_beyond_junction",
           {{"before", {{"distance_mm", 33.5}, {"area_mm2", {{"before", 761.2}, {"after", 761.2}}}}},
            {"after", {{"distance_mm", 33.5}, {"area_mm2", {{"before", 761.2}, {"after", 761.2}}}}}}},
          {"at_regions", {{{"distance_mm", 20.3}, {"area_mm2", {{"before", 861.3}, {"after", 837.5}}}}}}}},
        {"depth", {{"max_mm", 3.2}}},
        {"unchanged_by_construction", {"alpha angle at 4:30–12:30: no surface changed in those clock planes"}}}}};
  write_text_atomically(dir / "resection.json", j.dump(2));
  // The depth map and the meshes the section looks for next to resection.json.
  const mesh::TriangleMesh ball = mesh::make_icosphere(Eigen::Vector3d(20, -10, 10), 24.0, 3);
  std::vector<float> depth(ball.vertices.size(), 0.0f);
  for (std::size_t v = 0; v < depth.size(); ++v)
    if (ball.vertices[v].z() > 30.0) depth[v] = static_cast<float>(ball.vertices[v].z() - 30.0);
  resection::write_depth_ply(dir / "femur_resected_depth.ply", ball, depth);
  mesh::write_mesh(dir / "femur_resected.stl", ball);
  mesh::write_mesh(dir / "resection.stl", mesh::make_icosphere(Eigen::Vector3d(20, -10, 34), 3.0, 1));

  const DirectoryReport r = build_directory_report(dir);
  const std::string& h = r.html;
  EXPECT_NE(h.find("id=\"resection-not-reached\""), std::string::npos);
  EXPECT_NE(h.find("Target not reached"), std::string::npos);
  EXPECT_NE(h.find("Internal rotation"), std::string::npos);  // the short row, by its title
  EXPECT_NE(h.find("<td>NO</td>"), std::string::npos);         // the closed loop's reached column
  // Safety table from "metrics".
  EXPECT_NE(h.find("neck section at the junction, 18.1 mm"), std::string::npos);
  EXPECT_NE(h.find("<td>1008.7</td><td>981.8</td>"), std::string::npos);
  EXPECT_NE(h.find("smallest neck section beyond the junction"), std::string::npos);
  EXPECT_NE(h.find("neck section through region 1, 20.3 mm"), std::string::npos);
  EXPECT_NE(h.find("offset ratio at 3:00"), std::string::npos);
  EXPECT_NE(h.find("deepest cut below the original surface"), std::string::npos);
  // Alpha per clock: one line per series, 24 points each.
  EXPECT_NE(h.find("Alpha angle per clock position"), std::string::npos);
  EXPECT_EQ(resection_count(h, "<polyline"), 2u);
  EXPECT_NE(h.find("id=\"resection-unchanged\""), std::string::npos);
  EXPECT_NE(h.find("4:30–12:30"), std::string::npos);
  // The depth map in 3-D: per-vertex colours embedded.
  EXPECT_NE(h.find("Depth of the resection on the femur"), std::string::npos);
  EXPECT_NE(h.find("\"colors\":\""), std::string::npos);
  EXPECT_NE(h.find("id=\"resection-depth-legend\""), std::string::npos);
  std::filesystem::remove_all(dir);
}

TEST(ResectionReport, AnOlderResectionJsonWithoutMetricsStillRenders) {
  const auto dir = resection_report_dir("old");
  const nlohmann::json j = {{"schema", "orthosim.resection/1"},
                            {"method", "volume"},
                            {"total_volume_mm3", 324.0},
                            {"regions", nlohmann::json::array()},
                            {"closed_loop", {{{"motion", "ir90"}, {"target_deg", 34.86}, {"before_deg", 12.0}, {"after_deg", 35.4}}}},
                            {"alpha_deg", {{"before", 69.9}, {"after", 69.9}}},
                            {"neck_area_mm2", {{"before", 789.0}, {"after", 789.0}}}};
  write_text_atomically(dir / "resection.json", j.dump(2));
  mesh::write_mesh(dir / "femur_resected.stl", mesh::make_icosphere(Eigen::Vector3d::Zero(), 24.0, 2));
  mesh::write_mesh(dir / "resection.stl", mesh::make_icosphere(Eigen::Vector3d(0, 0, 24), 3.0, 1));
  const DirectoryReport r = build_directory_report(dir);
  const std::string& h = r.html;
  EXPECT_EQ(h.find("resection-not-reached"), std::string::npos);
  EXPECT_NE(h.find("minimum neck cross-section (mm²)"), std::string::npos);
  EXPECT_NE(h.find("<td>789</td><td>789</td>"), std::string::npos);
  EXPECT_EQ(h.find("Alpha angle per clock position"), std::string::npos);
  EXPECT_NE(h.find("Resection volume on the femur"), std::string::npos);  // the plain view
  EXPECT_EQ(h.find("\"colors\":\""), std::string::npos);
  EXPECT_EQ(h.find("target reached"), std::string::npos);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace orthosim::report
