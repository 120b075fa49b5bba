// The main job as a person sees it: `orthosim demo --quick`, then report.html opened in headless
// Chromium — the 3-D canvas must have drawn bone pixels and the tables must show the numbers of
// summary.json. The screenshot is kept in build/demo-e2e/ for a human to look at.
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <regex>

#include "orthosim/report/json_tables.hpp"
#include "support/browser.hpp"
#include "support/cli.hpp"

namespace orthosim {
namespace {
namespace fs = std::filesystem;

// One demo run serves both checks: ctest starts every test in a process of its own, so two tests
// over a shared run would run the demo twice (7 minutes each under AddressSanitizer).
void expect_every_stage_and_a_clean_output(const fs::path& parent, const test::CliResult& result) {
  const fs::path dir = parent / "demo";
  const auto summary = nlohmann::json::parse(test::slurp(dir / "summary.json"));
  EXPECT_EQ(summary["schema"], "orthosim.summary/1");
  std::vector<std::string> stages;
  for (const auto& t : summary["timing_s"]) stages.push_back(t["stage"]);
  for (const char* expected : {"phantoms", "rom", "resection", "registration", "calibration", "verification"}) {
    EXPECT_NE(std::find(stages.begin(), stages.end(), expected), stages.end()) << "missing stage " << expected;
  }
  EXPECT_TRUE(fs::exists(dir / "report.html"));
  // The resection restores the healthy hip's ir90 on the cam hip (closed loop, issue 6).
  const auto& resection = summary["stages"]["resection"]["volume"];
  ASSERT_TRUE(resection.is_object()) << summary["stages"]["resection"].dump();
  EXPECT_GT(resection["total_volume_mm3"].get<double>(), 10.0);
  const auto& ir90 = resection["closed_loop"][0];
  EXPECT_EQ(ir90["motion"], "ir90");
  EXPECT_GE(ir90["after_deg"].get<double>(), ir90["target_deg"].get<double>() - 0.5);
  EXPECT_LT(ir90["before_deg"].get<double>(), ir90["target_deg"].get<double>() - 5.0);
  // One progress line per stage start and end on stderr.
  for (const auto& s : stages) EXPECT_NE(result.err.find("] " + s + ":"), std::string::npos) << s;
  // Nothing of the staging directory is left beside the output.
  for (const auto& entry : fs::directory_iterator(parent)) {
    EXPECT_EQ(entry.path().filename(), "demo") << entry.path();
  }
}

void expect_the_report_in_chromium_to_show_the_summary(const fs::path& dir, const std::string& chromium) {
  const fs::path page = dir / "report.html";
  const std::string dom = test::dump_dom(chromium, page);
  ASSERT_FALSE(dom.empty()) << "chromium --dump-dom produced nothing";
  // Every WebGL view drew something other than background.
  const std::regex drawn(R"re(data-status="drawn" data-nonbg-pixels="(\d+)")re");
  std::size_t views = 0;
  for (auto it = std::sregex_iterator(dom.begin(), dom.end(), drawn); it != std::sregex_iterator(); ++it) {
    EXPECT_GT(std::stoul((*it)[1].str()), 1000u) << "a 3-D view drew almost nothing";
    ++views;
  }
  EXPECT_GE(views, 1u) << "no 3-D view was drawn";
  // The tables show the numbers of summary.json, formatted as the report formats them.
  const auto summary = nlohmann::json::parse(test::slurp(dir / "summary.json"));
  for (const auto& motion : summary["stages"]["rom"]["healthy"]["motions"]) {
    const std::string shown = report::format_number(motion["rom_deg"].get<double>());
    EXPECT_NE(dom.find("<td>" + shown + "</td>"), std::string::npos) << motion["name"] << " " << shown;
  }
  const std::string volume =
      report::format_number(summary["stages"]["resection"]["volume"]["total_volume_mm3"].get<double>());
  EXPECT_NE(dom.find(volume + " mm³"), std::string::npos) << "resection volume " << volume;
  // Generated inputs are one section, not one per file.
  EXPECT_NE(dom.find("Generated inputs"), std::string::npos);
  EXPECT_EQ(dom.find("session_1.json (orthosim.us_session"), std::string::npos);
  const std::string rms_after = report::format_number(summary["stages"]["calibration"]["rms_after_mm"].get<double>());
  EXPECT_NE(dom.find(rms_after), std::string::npos) << rms_after;
  // A screenshot for people, kept beside the build.
  const fs::path keep = fs::path(ORTHOSIM_BINARY_DIR) / "demo-e2e";
  fs::create_directories(keep);
  fs::copy_file(page, keep / "report.html", fs::copy_options::overwrite_existing);
  EXPECT_TRUE(test::screenshot(chromium, keep / "report.html", keep / "report.png"));
}

TEST(DemoEndToEnd, RunsEveryStageAndItsReportShowsTheSummaryInChromium) {
  const test::TempDir out;
  const test::CliResult result = test::run_cli("demo --quick --out " + (out.path() / "demo").string());
  ASSERT_EQ(result.exit_code, 0) << result.err;
  {
    SCOPED_TRACE("summary.json and the output directory");
    expect_every_stage_and_a_clean_output(out.path(), result);
  }
  const auto chromium = test::find_chromium();
  if (!chromium) GTEST_SKIP() << "chromium is not installed (scripts/install-deps.sh installs it)";
  SCOPED_TRACE("report.html in headless Chromium");
  expect_the_report_in_chromium_to_show_the_summary(out.path() / "demo", *chromium);
}

}  // namespace
}  // namespace orthosim
