// Issue 10, determinism: every randomised (or parallel) command gives the same output for the
// same seed with 1 and with 2 worker threads (`orthosim --threads N`). JSON outputs must be
// byte-identical once the wall-clock fields (keys ending in "_ms", "timing_ms", "seconds") are
// removed, CSV files once such columns are removed, and every other output (STL) as written.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "support/cli.hpp"
#include "support/sanitizer.hpp"

namespace orthosim {
namespace {

namespace fs = std::filesystem;

bool is_wall_clock_key(const std::string& k) {
  auto ends_with = [&](const std::string& s) { return k.size() >= s.size() && k.compare(k.size() - s.size(), s.size(), s) == 0; };
  return k == "timing_ms" || k == "timing_s" || ends_with("_ms") || ends_with("seconds") || k == "total_s";
}

nlohmann::json without_wall_clock(nlohmann::json j) {
  if (j.is_object()) {
    nlohmann::json out = nlohmann::json::object();
    for (auto it = j.begin(); it != j.end(); ++it)
      if (!is_wall_clock_key(it.key())) out[it.key()] = without_wall_clock(it.value());
    return out;
  }
  if (j.is_array()) {
    for (auto& e : j) e = without_wall_clock(e);
  }
  return j;
}

/// A CSV without its wall-clock columns (the registration study reports seconds per row).
std::string csv_without_wall_clock(const std::string& text) {
  std::istringstream in(text);
  std::string line, out;
  std::vector<bool> keep;
  while (std::getline(in, line)) {
    std::vector<std::string> cells;
    std::stringstream ls(line);
    for (std::string c; std::getline(ls, c, ',');) cells.push_back(c);
    if (keep.empty())
      for (const auto& c : cells) keep.push_back(!is_wall_clock_key(c));
    for (std::size_t i = 0; i < cells.size(); ++i)
      if (i >= keep.size() || keep[i]) out += cells[i] + ",";
    out += "\n";
  }
  return out;
}

/// Every regular file under `dir`, by relative path.
std::vector<fs::path> files_under(const fs::path& dir) {
  std::vector<fs::path> out;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) out.push_back(fs::relative(e.path(), dir));
  std::sort(out.begin(), out.end());
  return out;
}

/// Runs `command` (with OUT replaced by an output directory) with 1 and 2 threads and compares
/// every file the two runs wrote.
void expect_thread_independent(const std::string& command) {
  test::TempDir root;
  std::vector<fs::path> dirs;
  for (int threads : {1, 2}) {
    const fs::path out = root / ("t" + std::to_string(threads));
    fs::create_directories(out);
    std::string c = command;
    for (std::size_t at; (at = c.find("OUT")) != std::string::npos;) c.replace(at, 3, out.string());
    const auto r = test::run_cli("--threads " + std::to_string(threads) + " " + c);
    ASSERT_EQ(r.exit_code, 0) << c << "\n" << r.err;
    dirs.push_back(out);
  }
  const auto files = files_under(dirs[0]);
  ASSERT_FALSE(files.empty()) << command;
  EXPECT_EQ(files, files_under(dirs[1])) << command;
  for (const auto& f : files) {
    const std::string a = test::slurp(dirs[0] / f), b = test::slurp(dirs[1] / f);
    if (f.extension() == ".json") {
      const auto ja = without_wall_clock(nlohmann::json::parse(a));
      const auto jb = without_wall_clock(nlohmann::json::parse(b));
      EXPECT_EQ(ja.dump(), jb.dump()) << command << ": " << f << " differs between 1 and 2 threads";
    } else if (f.extension() == ".csv") {
      EXPECT_EQ(csv_without_wall_clock(a), csv_without_wall_clock(b)) << command << ": " << f;
    } else {
      EXPECT_TRUE(a == b) << command << ": " << f << " differs between 1 and 2 threads";
    }
  }
}

TEST(Determinism, ThreadsOptionIsValidated) {
  const auto r = test::run_cli("--threads 0 mesh info nothing.stl");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--threads"), std::string::npos) << r.err;
}

TEST(Determinism, UltrasoundSessionSimulationAndCalibration) {
  expect_thread_independent("simulate us-session --seed 11 --points 20 --csv OUT/session.csv --out OUT/session.json");
  test::TempDir d;
  ASSERT_EQ(test::run_cli("simulate us-session --seed 5 --points 20 --out " + (d / "s.json").string()).exit_code, 0);
  expect_thread_independent("calibrate us --session " + (d / "s.json").string() + " --out OUT/calibration.json");
}

TEST(Determinism, PivotPosesAndPivotCalibration) {
  expect_thread_independent("simulate pivot-poses --seed 4 --out OUT/poses.csv");
  test::TempDir d;
  ASSERT_EQ(test::run_cli("simulate pivot-poses --seed 4 --out " + (d / "p.csv").string()).exit_code, 0);
  expect_thread_independent("calibrate pivot --poses " + (d / "p.csv").string() + " --out OUT/pivot.json");
}

TEST(Determinism, RegistrationPatternMonteCarloAndStudy) {
  ORTHOSIM_RELEASE_SUITE_ONLY("3 min; thread independence does not depend on the sanitizer, and "
                              "test_registration runs the same code");
  expect_thread_independent("register pattern --points 30 --seed 9 --out OUT/pattern.csv");
  test::TempDir d;
  const auto pattern = d / "pattern.csv";
  ASSERT_EQ(test::run_cli("register pattern --points 30 --seed 9 --out " + pattern.string()).exit_code, 0);
  expect_thread_independent("register simulate --pattern " + pattern.string() +
                            " --mc 12 --seed 21 --trials --out OUT/simulation.json");
  // A two-experiment study (the Monte-Carlo loops run in parallel inside each experiment).
  nlohmann::json config = {
      {"model", "builtin:femur"},
      {"defaults", {{"mc", 8}, {"seed", 77}, {"pattern_seed", 3}}},
      {"experiments",
       {{{"group", "access"}, {"name", "direct"}, {"regions", {"direct"}}, {"points", 20}},
        {{"group", "access"}, {"name", "all"}, {"regions", {"direct", "intermediate", "lateral"}}, {"points", 20}}}}};
  std::ofstream(d / "study.json") << config.dump(2);
  expect_thread_independent("register study --config " + (d / "study.json").string() + " --out OUT/study");
}

TEST(Determinism, ImpingementVerification) {
  expect_thread_independent("verify impingement --seed 3 --poses 10 --out OUT/verification");
}

TEST(Determinism, PhantomRomAndResection) {
  ORTHOSIM_RELEASE_SUITE_ONLY("7 min (the resection's level set); thread independence does not "
                              "depend on the sanitizer");
  test::TempDir d;
  ASSERT_EQ(test::run_cli("phantom hip --variant cam --facets 12000 --out " + (d / "cam").string()).exit_code, 0);
  expect_thread_independent("phantom hip --variant cam --facets 12000 --out OUT/phantom");
  const std::string bones = " --pelvis " + (d / "cam/pelvis.stl").string() + " --femur " + (d / "cam/femur.stl").string() +
                            " --landmarks " + (d / "cam/landmarks.mrk.json").string();
  expect_thread_independent("rom" + bones + " --out OUT/rom");
  expect_thread_independent("resect" + bones + " --target ir90:30 --voxel 0.5 --quiet --out OUT/resection");
}

}  // namespace
}  // namespace orthosim
