// Issue 10, hostile-input corpus for the ultrasound session (JSON and CSV, read by
// `orthosim calibrate us`) and the pivot poses (`orthosim calibrate pivot`): each hand-made input
// must end in an InputError whose one-line message names the file and the defect — never in
// another exception, a crash, or a silently different reading.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <fstream>
#include <new>
#include <string>

#include <nlohmann/json.hpp>

#include "orthosim/calibration/pivot.hpp"
#include "orthosim/calibration/session.hpp"
#include "orthosim/core/error.hpp"
#include "support/cli.hpp"
#include "support/input_error.hpp"

// Allocation probe for HugeDeclaredCountsAllocateNothing: the global operator new of this test
// binary, replaced to count bytes while a probe is open. AddressSanitizer brings its own operator
// new, so the sanitizer suite leaves the measurement to the Release suite.
#if !defined(__SANITIZE_ADDRESS__)
#define ORTHOSIM_HOSTILE_SESSION_COUNTS_ALLOCATIONS 1
namespace {
std::atomic<bool> g_hostile_session_counting{false};
std::atomic<std::size_t> g_hostile_session_bytes{0};
std::atomic<std::size_t> g_hostile_session_largest{0};
}  // namespace

// The default operator new[] and the nothrow and sized forms call these. Not inlined: GCC would
// otherwise see free() of what operator new returned and warn of a mismatch.
__attribute__((noinline)) void* operator new(std::size_t size) {
  if (g_hostile_session_counting.load(std::memory_order_relaxed)) {
    g_hostile_session_bytes.fetch_add(size, std::memory_order_relaxed);
    std::size_t largest = g_hostile_session_largest.load(std::memory_order_relaxed);
    while (largest < size && !g_hostile_session_largest.compare_exchange_weak(largest, size)) {
    }
  }
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
__attribute__((noinline)) void operator delete(void* p) noexcept { std::free(p); }
__attribute__((noinline)) void operator delete(void* p, std::size_t) noexcept { std::free(p); }
#endif

namespace orthosim::calibration {
namespace {

#if defined(ORTHOSIM_HOSTILE_SESSION_COUNTS_ALLOCATIONS)
// Counts what operator new hands out (every thread) from construction to stop().
class AllocationProbe {
 public:
  AllocationProbe() {
    g_hostile_session_bytes = 0;
    g_hostile_session_largest = 0;
    g_hostile_session_counting = true;
  }
  ~AllocationProbe() { stop(); }
  void stop() { g_hostile_session_counting = false; }
  std::size_t bytes() const { return g_hostile_session_bytes; }
  std::size_t largest() const { return g_hostile_session_largest; }
};
#endif

using nlohmann::json;

const char* kPose = "[[0,-1,0,10.5],[1,0,0,-3],[0,0,1,-1200],[0,0,0,1]]";
const std::string kRow = "0,-1,0,10.5,1,0,0,-3,0,0,1,-1200,0,0,0,1";

// A valid distance-only session with `frames` frames around a sphere at the origin.
json session_doc(int frames = 10) {
  json doc = {{"schema", kUsSessionSchema},
              {"speed_of_sound_m_per_s", 1450.0},
              {"sphere_radius_mm", 25.35},
              {"cmm_offset_mm", {-27, 0, -202}},
              {"sphere_centre_mm", {0, 0, 0}}};
  json list = json::array();
  for (int i = 0; i < frames; ++i) list.push_back({{"camera_from_marker", json::parse(kPose)}, {"distance_mm", 10.0 + i}});
  doc["frames"] = list;
  return doc;
}

json aline_block() {
  return {{"sampling_rate_mhz", 50}, {"bits", 8},           {"baseline", 128},     {"carrier_mhz", 10},
          {"threshold", 20},         {"window_start", 2}, {"window_width", 20}};
}

// The message of the InputError that parsing `text` as `source` throws ("" if none).
std::string session_error(const std::string& text, const std::string& source = "hostile.json") {
  return test::input_error_of([&] { (void)parse_us_session(text, source); });
}

void expect_error(const std::string& message, const std::string& source, const std::string& defect) {
  test::expect_input_error(message, source + ": ", defect);
}

TEST(HostileSession, AValidDocumentParses) {
  const UsSession s = parse_us_session(session_doc().dump(), "ok.json");
  EXPECT_EQ(s.frames.size(), 10u);
  EXPECT_DOUBLE_EQ(*s.frames[3].distance_mm, 13.0);
}

TEST(HostileSession, MissingFields) {
  for (const char* key : {"speed_of_sound_m_per_s", "sphere_radius_mm", "frames"}) {
    json doc = session_doc();
    doc.erase(key);
    expect_error(session_error(doc.dump()), "hostile.json", std::string(key) + ": missing");
  }
  json doc = session_doc();
  doc["frames"][4].erase("camera_from_marker");
  expect_error(session_error(doc.dump()), "hostile.json", "frames[4].camera_from_marker: missing");
  doc = session_doc();
  doc["frames"][2].erase("distance_mm");
  expect_error(session_error(doc.dump()), "hostile.json", "frames[2]: needs samples (an A-line) or distance_mm");
  doc = session_doc();
  doc["frames"][0] = {{"camera_from_marker", json::parse(kPose)}, {"samples", {128, 128, 128}}};
  expect_error(session_error(doc.dump()), "hostile.json", "a_line: missing (frames carry samples)");
  doc = session_doc();
  doc["a_line"] = aline_block();
  doc["a_line"].erase("threshold");
  expect_error(session_error(doc.dump()), "hostile.json", "a_line.threshold: missing");
}

TEST(HostileSession, WrongTypes) {
  json doc = session_doc();
  doc["speed_of_sound_m_per_s"] = "1450";
  expect_error(session_error(doc.dump()), "hostile.json", "speed_of_sound_m_per_s: must be a number, got \"1450\"");
  doc = session_doc();
  doc["frames"] = json::object();
  expect_error(session_error(doc.dump()), "hostile.json", "frames: must be an array");
  doc = session_doc();
  doc["cmm_offset_mm"] = {1, 2};
  expect_error(session_error(doc.dump()), "hostile.json", "cmm_offset_mm: must be an array of 3 numbers");
  doc = session_doc();
  doc["a_line"] = aline_block();
  doc["a_line"]["envelope"] = 3;
  expect_error(session_error(doc.dump()), "hostile.json", "a_line.envelope: must be \"rectify_lowpass\" or \"analytic\"");
  doc = session_doc();
  doc["a_line"] = aline_block();
  doc["frames"][1] = {{"camera_from_marker", json::parse(kPose)}, {"samples", {128, "x", 128}}};
  expect_error(session_error(doc.dump()), "hostile.json", "frames[1].samples[1]: must be a number");
  expect_error(session_error("[1, 2, 3]"), "hostile.json", "document: must be a JSON object");
  expect_error(session_error(""), "hostile.json", "not valid JSON");
}

TEST(HostileSession, NanAndHugeNumbers) {
  // JSON has no NaN: the literal is a syntax error, named as such.
  std::string text = session_doc().dump();
  text.replace(text.find("1450.0"), 6, "NaN");
  expect_error(session_error(text), "hostile.json", "not valid JSON");
  // Beyond double: nlohmann throws json::out_of_range (406), which used to escape the
  // parse_error handler of read_us_session as an internal error (exit 1, no file named).
  text = session_doc().dump();
  text.replace(text.find("1450.0"), 6, "1e400");
  expect_error(session_error(text), "hostile.json", "number overflow");
  text = session_doc().dump();
  text.replace(text.find("10.5"), 4, "-1e999");
  expect_error(session_error(text), "hostile.json", "number overflow");
  // 1e30 is a finite double: a pose with it is still rigid, but a distance and a radius of
  // 1e30 are refused only where a bound exists; a bit depth of 1e30 is refused as a count.
  json doc = session_doc();
  doc["a_line"] = aline_block();
  doc["a_line"]["bits"] = 1e30;
  expect_error(session_error(doc.dump()), "hostile.json", "a_line.bits: must be a non-negative integer");
  doc = session_doc();
  doc["a_line"] = aline_block();
  doc["a_line"]["carrier_mhz"] = 1e30;
  expect_error(session_error(doc.dump()), "hostile.json", "a_line.carrier_mhz: must be below half the sampling rate");
  doc = session_doc();
  doc["frames"][0]["distance_mm"] = -1e30;
  expect_error(session_error(doc.dump()), "hostile.json", "frames[0].distance_mm: must be positive");
  doc = session_doc();
  doc["frames"][0]["camera_from_marker"][0][0] = 1e30;
  expect_error(session_error(doc.dump()), "hostile.json", "frames[0].camera_from_marker");
}

TEST(HostileSession, HugeDeclaredCountsAllocateNothing) {
  // A processing window of 10^12 samples is a count the reader accepts (it allocates nothing
  // for it: measured below); the A-line is 24 samples, so echo detection rejects every frame and
  // the calibration refuses the session, naming the file and the rejection reason.
  json doc = session_doc(0);
  doc["a_line"] = aline_block();
  doc["a_line"]["window_start"] = 1e12;
  doc["a_line"]["window_width"] = 1e12;
  for (int i = 0; i < 10; ++i) {
    json samples = json::array();
    for (int k = 0; k < 24; ++k) samples.push_back(k == 10 ? 250 : 128);
    doc["frames"].push_back({{"camera_from_marker", json::parse(kPose)}, {"samples", samples}});
  }
  const std::string text = doc.dump();
  {
#if defined(ORTHOSIM_HOSTILE_SESSION_COUNTS_ALLOCATIONS)
    AllocationProbe probe;
#endif
    const UsSession s = parse_us_session(text, "huge.json");
    try {
      (void)calibrate_session(s);
      ADD_FAILURE() << "calibrated a session without usable frames";
    } catch (const InputError& e) {
      expect_error(e.what(), "huge.json", "only 0 usable frames of 10 (rejected: 10 window_out_of_range)");
    }
#if defined(ORTHOSIM_HOSTILE_SESSION_COUNTS_ALLOCATIONS)
    probe.stop();
    // Ten frames of 24 samples in a 2 kB document: kilobytes. A buffer for the declared window
    // would be 10^12 samples (terabytes); even a 1 MiB block means a count was trusted.
    EXPECT_GT(probe.bytes(), 0u) << "the probe saw no allocation at all: operator new is not the counted one";
    EXPECT_LT(probe.largest(), std::size_t{1} << 20);
    EXPECT_LT(probe.bytes(), std::size_t{16} << 20);
#endif
  }
  doc["a_line"]["window_width"] = 1e13;
  expect_error(session_error(doc.dump()), "hostile.json", "a_line.window_width: must be a non-negative integer");
}

TEST(HostileSession, EmptyArrays) {
  json doc = session_doc();
  doc["frames"] = json::array();
  const UsSession s = parse_us_session(doc.dump(), "empty.json");
  try {
    (void)calibrate_session(s);
    ADD_FAILURE() << "calibrated a session without frames";
  } catch (const InputError& e) {
    expect_error(e.what(), "empty.json", "only 0 usable frames of 0");
  }
  doc = session_doc();
  doc.erase("sphere_centre_mm");
  doc["mechanical_points_mm"] = json::array();
  expect_error(session_error(doc.dump()), "hostile.json", "mechanical_points_mm: is empty and no sphere_centre_mm is given");
  doc = session_doc();
  doc["frames"][0]["camera_from_marker"] = json::array();
  expect_error(session_error(doc.dump()), "hostile.json", "frames[0].camera_from_marker");
}

TEST(HostileSession, DuplicateKeysAreRefusedNotResolvedSilently) {
  // nlohmann keeps the last of two equal keys; a session that says two things is refused.
  std::string text = session_doc().dump();
  text.replace(text.find("\"speed_of_sound_m_per_s\""), 0, "\"speed_of_sound_m_per_s\":1500,");
  expect_error(session_error(text), "hostile.json", "duplicate key \"speed_of_sound_m_per_s\" in the top-level object");
  json doc = session_doc();
  doc["a_line"] = aline_block();
  text = doc.dump();
  text.replace(text.find("\"bits\""), 0, "\"bits\":12,");
  expect_error(session_error(text), "hostile.json", "duplicate key \"bits\" in \"a_line\"");
  text = session_doc().dump();
  text.replace(text.find("\"distance_mm\""), 0, "\"distance_mm\":99,");
  expect_error(session_error(text), "hostile.json", "duplicate key \"distance_mm\" in \"frames[]\"");
}

TEST(HostileSession, CsvForm) {
  expect_error(session_error(kRow + ",nan\n", "s.csv"), "s.csv", "line 1: distance_mm must be positive and finite");
  expect_error(session_error(kRow + ",1e400\n", "s.csv"), "s.csv", "line 1: distance_mm must be positive and finite");
  expect_error(session_error("# only a comment\n" + kRow + "\n", "s.csv"), "s.csv", "line 2: expected 17 numbers");
  expect_error(session_error("m00,m01\n", "s.csv"), "s.csv", "no frames");
  expect_error(session_error("", "s.csv"), "s.csv", "no frames");
  expect_error(session_error("m00\n" + kRow + ",x\n", "s.csv"), "s.csv", "line 2: non-numeric entry 'x'");
  std::string sheared = kRow;
  sheared.replace(0, 1, "0.5");
  expect_error(session_error(sheared + ",10\n", "s.csv"), "s.csv", "line 1: camera_from_marker: transform's rotation");
  EXPECT_EQ(parse_us_session("m\n" + kRow + ",12.5\n" + kRow + ",13\n", "s.csv").frames.size(), 2u);
}

TEST(HostileSession, CliNamesTheFileAndExitsTwo) {
  test::TempDir dir;
  const auto path = dir / "overflow.json";
  std::string text = session_doc().dump();
  text.replace(text.find("1450.0"), 6, "1e400");
  std::ofstream(path) << text;
  const auto r = test::run_cli("calibrate us --session " + path.string() + " --out " + (dir / "o.json").string());
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("orthosim: error: " + path.string() + ": not valid JSON"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir / "o.json"));
}

// --- pivot poses (`orthosim calibrate pivot --poses`) -------------------------------------------

std::string pivot_error(const std::string& text) {
  try {
    const auto poses = parse_pivot_poses_csv(text, "poses.csv");
    PivotCalibrationOptions options;
    options.source = "poses.csv";
    (void)calibrate_pivot(poses, options);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(HostilePivotPoses, EachDefectNamed) {
  expect_error(pivot_error(""), "poses.csv", "no poses");
  expect_error(pivot_error("m00,m01\n# nothing\n"), "poses.csv", "no poses");
  std::string nan_row = kRow;
  nan_row.replace(nan_row.find("10.5"), 4, "nan");
  expect_error(pivot_error("m00\n" + nan_row + "\n"), "poses.csv", "line 2");
  expect_error(pivot_error("1,0,0,0,0,1,0,0\n"), "poses.csv", "line 1");
  // Five copies of one pose cannot determine the tip.
  std::string same;
  for (int i = 0; i < 5; ++i) same += kRow + "\n";
  expect_error(pivot_error(same), "poses.csv", "");
  std::string huge = kRow;
  huge.replace(huge.find("10.5"), 4, "1e400");
  expect_error(pivot_error(huge + "\n"), "poses.csv", "line 1");
}

}  // namespace
}  // namespace orthosim::calibration
