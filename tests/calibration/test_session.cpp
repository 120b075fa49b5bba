#include "orthosim/calibration/session.hpp"

#include <cmath>
#include <functional>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "orthosim/core/error.hpp"
#include "orthosim/phantom/us_session.hpp"
#include "support/cli.hpp"

namespace orthosim::calibration {
namespace {

using nlohmann::json;

const Eigen::Vector3d kSessionTruth = phantom::UsSessionSimulation().true_offset_mm;  // Table 3-3 mean

phantom::UsSessionSimulation default_sim(std::uint64_t seed) {
  phantom::UsSessionSimulation sim;  // 30 frames, 0.25 mm, CMM (−27, 0, −202), A-lines
  sim.seed = seed;
  return sim;
}

TEST(UsSession, CalibrationRecoversTheOffsetOverFiveSessions) {
  // The in-silico Tables 3-2 and 3-3: five sessions, true offset (−27.34, −0.03, −201.36).
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  double before = 0.0, after = 0.0;
  const double floor = 0.25 / std::sqrt(3.0);  // radial component of the tracking noise
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    const auto sim = default_sim(seed);
    const SessionCalibration c = calibrate_session(phantom::simulate_us_session(sim));
    EXPECT_EQ(c.frames_used, 30u);
    EXPECT_TRUE(c.calibration.converged);
    EXPECT_TRUE(c.calibration.warnings.empty());
    EXPECT_LT(c.calibration.rms_after_mm, c.calibration.rms_before_mm);
    EXPECT_LT(c.rms_after_refit_mm, c.rms_before_refit_mm);
    // Each session within 4 of its own standard errors (plus the centre's uncertainty).
    for (int k = 0; k < 3; ++k) {
      EXPECT_LT(std::abs(c.calibration.offset_mm(k) - kSessionTruth(k)), 4.0 * c.calibration.offset_std_mm(k) + 0.1);
    }
    // Table 3-1 analogue: the mechanical points' sphere fit RMS ≈ the radial noise.
    ASSERT_TRUE(c.centre_fit.has_value());
    EXPECT_NEAR(c.centre_fit->rms, floor, 0.06);
    mean += c.calibration.offset_mm / 5.0;
    before += c.calibration.rms_before_mm / 5.0;
    after += c.calibration.rms_after_mm / 5.0;
  }
  EXPECT_LT((mean - kSessionTruth).norm(), 0.15);
  EXPECT_GT(before, 3.0 * after);
  EXPECT_GT(after, 0.75 * floor);
  EXPECT_LT(after, 1.25 * floor);
}

TEST(UsSession, FramesWithoutAnEchoAreRejected) {
  const UsSession s = phantom::simulate_us_session(default_sim(11));
  ASSERT_EQ(s.frames.size(), 32u);
  const SessionCalibration c = calibrate_session(s);
  EXPECT_EQ(c.frames_rejected, 2u);
  for (const auto& m : c.frames) {
    const bool expected = s.truth["frames"][m.index]["echo_expected"].get<bool>();
    EXPECT_EQ(m.used, expected) << "frame " << m.index;
    if (!m.used) {
      EXPECT_EQ(m.reason, "below_threshold");
      ASSERT_TRUE(m.echo.has_value());
      EXPECT_LT(m.echo->amplitude, s.detection.threshold);
    } else {
      // eq. 3-1 on the detected echo reproduces the true distance to a few µm.
      EXPECT_NEAR(m.distance_mm, s.truth["frames"][m.index]["distance_mm"].get<double>(), 0.01);
    }
  }
}

TEST(UsSession, TooFewUsableFramesAreRefused) {
  auto sim = default_sim(12);
  sim.frames = 5;
  sim.missed_frames = 6;
  UsSession s = phantom::simulate_us_session(sim);
  s.source = "few.json";
  try {
    calibrate_session(s);
    FAIL();
  } catch (const InputError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("few.json: only 5 usable frames of 11 (rejected: 6 below_threshold); at least 8 needed"),
              std::string::npos)
        << what;
  }
}

TEST(UsSession, JsonAndCsvRoundTrips) {
  const UsSession s = phantom::simulate_us_session(default_sim(13));
  const UsSession back = parse_us_session_json(json::parse(us_session_to_json(s).dump()), "s.json");
  ASSERT_EQ(back.frames.size(), s.frames.size());
  for (std::size_t i = 0; i < s.frames.size(); ++i) {
    EXPECT_TRUE(back.frames[i].camera_from_marker.matrix().isApprox(s.frames[i].camera_from_marker.matrix(), 1e-15));
    EXPECT_EQ(back.frames[i].samples, s.frames[i].samples);
  }
  EXPECT_EQ(back.mechanical_points_mm, s.mechanical_points_mm);
  const SessionCalibration a = calibrate_session(s);
  const SessionCalibration b = calibrate_session(back);
  EXPECT_LT((a.calibration.offset_mm - b.calibration.offset_mm).norm(), 1e-9);

  // CSV: pose + detected distance per usable frame; the centre comes from outside.
  const UsSession csv = parse_us_session_csv(us_session_to_csv(s), "s.csv");
  EXPECT_EQ(csv.frames.size(), 30u);
  SessionCalibrationOptions options;
  options.sphere_centre_mm = a.centre_mm;
  options.initial_offset_mm = *s.cmm_offset_mm;
  const SessionCalibration c = calibrate_session(csv, options);
  EXPECT_LT((a.calibration.offset_mm - c.calibration.offset_mm).norm(), 1e-9);
  EXPECT_NEAR(a.calibration.rms_after_mm, c.calibration.rms_after_mm, 1e-9);
}

// Each mutation of a valid document must fail with the file and the field in the message.
TEST(UsSession, MalformedJsonNamesTheField) {
  auto sim = default_sim(14);
  sim.frames = 3;
  sim.missed_frames = 0;
  sim.mechanical_points = 4;
  const json good = us_session_to_json(phantom::simulate_us_session(sim));
  EXPECT_NO_THROW(parse_us_session_json(good, "s.json"));
  const std::vector<std::pair<std::function<void(json&)>, std::string>> cases = {
      {[](json& d) { d.erase("speed_of_sound_m_per_s"); }, "s.json: speed_of_sound_m_per_s: missing"},
      {[](json& d) { d["speed_of_sound_m_per_s"] = -1450; }, "s.json: speed_of_sound_m_per_s: must be positive"},
      {[](json& d) { d["sphere_radius_mm"] = "25.35"; }, "s.json: sphere_radius_mm: must be a number"},
      {[](json& d) { d["schema"] = "orthosim.other/1"; }, "s.json: schema: must be"},
      {[](json& d) { d["cmm_offset_mm"] = {1, 2}; }, "s.json: cmm_offset_mm: must be an array of 3 numbers"},
      {[](json& d) { d["mechanical_points_mm"][2] = {1, "x", 3}; }, "s.json: mechanical_points_mm[2][1]: must be a number"},
      {[](json& d) { d["a_line"].erase("window_start"); }, "s.json: a_line.window_start: missing"},
      {[](json& d) { d["a_line"]["bits"] = 0; }, "s.json: a_line.bits: must be between 1 and 24"},
      {[](json& d) { d["a_line"]["bits"] = 7.5; }, "s.json: a_line.bits: must be a non-negative integer"},
      {[](json& d) { d["a_line"]["baseline"] = 300; }, "s.json: a_line.baseline: must lie within"},
      {[](json& d) { d["a_line"]["carrier_mhz"] = 30; }, "s.json: a_line.carrier_mhz: must be below half"},
      {[](json& d) { d["a_line"]["envelope"] = "magic"; }, "s.json: a_line.envelope: must be"},
      {[](json& d) { d["frames"] = json::object(); }, "s.json: frames: must be an array"},
      {[](json& d) { d["frames"][1].erase("camera_from_marker"); }, "s.json: frames[1].camera_from_marker: missing"},
      {[](json& d) { d["frames"][1]["camera_from_marker"][3][0] = 1.0; }, "s.json: frames[1].camera_from_marker: "},
      {[](json& d) { d["frames"][2]["camera_from_marker"][0][0] = 2.0; }, "s.json: frames[2].camera_from_marker: "},
      {[](json& d) { d["frames"][0]["samples"][5] = 300; }, "s.json: frames[0].samples[5]: exceeds the 8-bit range"},
      {[](json& d) { d["frames"][0]["samples"][3] = -1; }, "s.json: frames[0].samples[3]: must be a non-negative integer"},
      {[](json& d) { d["frames"][0]["samples"][3] = 1.5; }, "s.json: frames[0].samples[3]: must be a non-negative integer"},
      {[](json& d) { d["frames"][0]["samples"] = "abc"; }, "s.json: frames[0].samples: must be an array"},
      {[](json& d) { d["frames"][0]["distance_mm"] = 20.0; }, "s.json: frames[0]: has both samples and distance_mm"},
      {[](json& d) { d["frames"][2].erase("samples"); }, "s.json: frames[2]: needs samples"},
      {[](json& d) { d["frames"][1]["window_width"] = "wide"; }, "s.json: frames[1].window_width: must be a number"},
      {[](json& d) { d.erase("a_line"); }, "s.json: a_line: missing"},
  };
  for (const auto& [mutate, message] : cases) {
    json doc = good;
    mutate(doc);
    try {
      parse_us_session_json(doc, "s.json");
      ADD_FAILURE() << "accepted: " << message;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(message), std::string::npos) << e.what() << " vs " << message;
    }
  }
}

TEST(UsSession, MalformedCsvNamesTheLine) {
  const std::string row = "1,0,0,10, 0,1,0,20, 0,0,1,30, 0,0,0,1, 25.0\n";
  EXPECT_EQ(parse_us_session_csv("# comment\nm00,m01\n" + row + row, "s.csv").frames.size(), 2u);
  auto message = [](const std::string& text) {
    try {
      parse_us_session_csv(text, "s.csv");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_NE(message(row + "1,0,0,10,0,1,0,20,0,0,1,30,0,0,0,1\n").find("s.csv: line 2: expected 17 numbers"),
            std::string::npos);
  EXPECT_NE(message(row + row + "1,0,0,x,0,1,0,20,0,0,1,30,0,0,0,1,3\n").find("s.csv: line 3: non-numeric entry 'x'"),
            std::string::npos);
  EXPECT_NE(message("1,0,0,10,0,1,0,20,0,0,1,30,0,0,0,1,-3\n").find("s.csv: line 1: distance_mm must be positive"),
            std::string::npos);
  EXPECT_NE(message("2,0,0,10,0,1,0,20,0,0,1,30,0,0,0,1,3\n").find("s.csv: line 1: camera_from_marker:"),
            std::string::npos);
  EXPECT_NE(message("# nothing\n").find("s.csv: no frames"), std::string::npos);
}

// --- end to end through the CLI ------------------------------------------------------------

TEST(UsSessionCli, SimulateThenCalibrate) {
  test::TempDir dir;
  const auto session = dir / "session.json";
  const auto cal = dir / "cal.json";
  auto r = test::run_cli("simulate us-session --true-offset -27.34,-0.03,-201.36 --cmm-offset -27,0,-202 "
                         "--points 30 --tracking-noise 0.25 --radius 25.35 --seed 21 --out " + session.string() +
                         " --csv " + (dir / "session.csv").string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json s = json::parse(test::slurp(session));
  EXPECT_EQ(s["schema"], "orthosim.us_session/1");
  EXPECT_EQ(s["seed"], 21);
  EXPECT_TRUE(s.contains("truth"));
  EXPECT_EQ(s["frames"].size(), 32u);

  r = test::run_cli("calibrate us --session " + session.string() + " --out " + cal.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json c = json::parse(test::slurp(cal));
  for (const char* key : {"orthosim_version", "schema", "inputs", "seed", "parameters", "offset_mm",
                          "rms_before_mm", "rms_after_mm", "iterations", "offset_std_mm", "frames_used",
                          "frames_rejected", "condition_number", "warnings", "sphere_fit"}) {
    EXPECT_TRUE(c.contains(key)) << key;
  }
  EXPECT_EQ(c["schema"], "orthosim.us_calibration/1");
  EXPECT_EQ(c["inputs"][0]["path"], session.string());
  EXPECT_EQ(c["inputs"][0]["fnv1a64"].get<std::string>().size(), 16u);
  EXPECT_EQ(c["frames_used"], 30);
  EXPECT_EQ(c["frames_rejected"], 2);
  EXPECT_LT(c["rms_after_mm"].get<double>(), c["rms_before_mm"].get<double>());
  EXPECT_LT(c["offset_error_norm_mm"].get<double>(), 0.6);

  // The CSV form with the centre from the JSON result gives the same offset.
  const auto& centre = c["centre_mm"];
  const std::string centre_arg = std::to_string(centre[0].get<double>()) + "," +
                                 std::to_string(centre[1].get<double>()) + "," + std::to_string(centre[2].get<double>());
  r = test::run_cli("calibrate us --session " + (dir / "session.csv").string() + " --initial -27,0,-202 --centre=" +
                    centre_arg + " --out " + (dir / "cal_csv.json").string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json cc = json::parse(test::slurp(dir / "cal_csv.json"));
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(cc["offset_mm"][k].get<double>(), c["offset_mm"][k].get<double>(), 1e-4);

  // Joint estimation options.
  r = test::run_cli("calibrate us --session " + session.string() + " --estimate centre,sos --out " +
                    (dir / "joint.json").string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(test::slurp(dir / "joint.json"));
  EXPECT_TRUE(j.contains("centre_std_mm"));
  EXPECT_NEAR(j["speed_of_sound_m_per_s"].get<double>(), 1450.0, 15.0);
}

TEST(UsSessionCli, SeveralSessionsGiveTheRepeatabilityTables) {
  test::TempDir dir;
  std::string sessions;
  for (int seed = 1; seed <= 3; ++seed) {
    const auto path = dir / ("s" + std::to_string(seed) + ".json");
    ASSERT_EQ(test::run_cli("simulate us-session --seed " + std::to_string(seed) + " --out " + path.string()).exit_code, 0);
    sessions += " --session " + path.string();
  }
  const auto r = test::run_cli("calibrate us" + sessions + " --out " + (dir / "rep.json").string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json c = json::parse(test::slurp(dir / "rep.json"));
  EXPECT_EQ(c["sessions"].size(), 3u);
  EXPECT_EQ(c["inputs"].size(), 3u);
  EXPECT_EQ(c["repeatability"]["table_3_3"]["sessions"].size(), 3u);
  EXPECT_TRUE(c["repeatability"]["table_3_2"].contains("rms_after_sd_mm"));
  EXPECT_TRUE(c["repeatability"].contains("table_3_1"));
  double mean_x = 0.0;
  for (const auto& s : c["sessions"]) mean_x += s["offset_mm"][0].get<double>() / 3.0;
  EXPECT_NEAR(c["offset_mm"][0].get<double>(), mean_x, 1e-12);
  EXPECT_EQ(c["frames_used"], 90);
}

TEST(UsSessionCli, BadInputExitsWithTwoAndNamesTheField) {
  test::TempDir dir;
  const auto session = dir / "session.json";
  ASSERT_EQ(test::run_cli("simulate us-session --points 10 --missed 0 --no-a-lines --out " + session.string()).exit_code, 0);
  json doc = json::parse(test::slurp(session));
  doc["frames"][4]["distance_mm"] = "far";
  const auto bad = dir / "bad.json";
  std::ofstream(bad) << doc.dump();
  auto r = test::run_cli("calibrate us --session " + bad.string() + " --out " + (dir / "c.json").string());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("orthosim: error: " + bad.string() + ": frames[4].distance_mm: must be a number"),
            std::string::npos)
      << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir / "c.json"));

  std::ofstream(dir / "broken.json") << "{\"frames\": [";
  r = test::run_cli("calibrate us --session " + (dir / "broken.json").string() + " --out " + (dir / "c.json").string());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("broken.json: not valid JSON"), std::string::npos) << r.err;

  r = test::run_cli("calibrate us --session " + session.string() + " --estimate radius --out " + (dir / "c.json").string());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--estimate: unknown parameter 'radius'"), std::string::npos) << r.err;
  r = test::run_cli("calibrate us --session " + session.string() + " --initial 1,2 --out " + (dir / "c.json").string());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--initial: expected three numbers"), std::string::npos) << r.err;

  // Simulator parameters are checked too.
  r = test::run_cli("simulate us-session --max-incidence 70 --out " + (dir / "x.json").string());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("us-session: --max-incidence must lie in [0, 50) degrees"), std::string::npos) << r.err;
  r = test::run_cli("simulate us-session --true-offset 1,2,x --out " + (dir / "x.json").string());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_FALSE(std::filesystem::exists(dir / "x.json"));

  // A CSV session needs a centre.
  {
    std::ofstream csv(dir / "s.csv");
    for (int i = 0; i < 10; ++i) csv << "1,0,0," << i << ",0,1,0,20,0,0,1,30,0,0,0,1,25\n";
  }
  r = test::run_cli("calibrate us --session " + (dir / "s.csv").string() + " --initial 0,0,0 --out " + (dir / "c.json").string());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("no sphere centre"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace orthosim::calibration
