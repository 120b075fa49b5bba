// Issue 10, hostile-input corpus for `orthosim playback`'s inputs — the tracking CSV (two
// tracker poses per frame) and the registration JSON — and for `orthosim rom --path` keyframes. Each hand-made input must end in an
// InputError whose one-line message names the file and the defect.
#include <gtest/gtest.h>

#include <string>

#include "orthosim/core/error.hpp"
#include "orthosim/rom/motion.hpp"
#include "orthosim/rom/playback.hpp"
#include "support/input_error.hpp"

namespace orthosim::rom {
namespace {

const std::string kHeader =
    "frame,pelvis_qw,pelvis_qx,pelvis_qy,pelvis_qz,pelvis_tx,pelvis_ty,pelvis_tz,"
    "femur_qw,femur_qx,femur_qy,femur_qz,femur_tx,femur_ty,femur_tz\n";
const std::string kRow = "0,1,0,0,0,0,0,-1000,0.7071,0.7071,0,0,5,-20,-1100\n";
const char* kPose = "[[0,-1,0,10.5],[1,0,0,-3],[0,0,1,-1200],[0,0,0,1]]";

using test::input_error_of;

void expect_error(const std::string& message, const std::string& source, const std::string& defect) {
  test::expect_input_error(message, source + ": ", defect);
}

std::string tracking_error(const std::string& text) {
  return input_error_of([&] { (void)parse_tracking_csv(text, "track.csv"); });
}

TEST(HostileTracking, AValidFileParses) {
  const auto frames = parse_tracking_csv(kHeader + kRow + "# note\n" + kRow, "track.csv");
  ASSERT_EQ(frames.size(), 2u);
  EXPECT_NEAR(frames[0].camera_from_femur_tracker.linear().determinant(), 1.0, 1e-12);  // normalised
  EXPECT_DOUBLE_EQ(frames[0].camera_from_pelvis_tracker.translation().z(), -1000.0);
}

TEST(HostileTracking, EachDefectNamed) {
  expect_error(tracking_error(""), "track.csv", "empty tracking file (no header)");
  expect_error(tracking_error(kHeader), "track.csv", "no tracked frames");
  expect_error(tracking_error("frame,pelvis_qw\n1,1\n"), "track.csv", "missing column 'pelvis_qx'");
  expect_error(tracking_error("frame,pelvis_qw,pelvis_qw\n1,1,1\n"), "track.csv", "line 1: column 'pelvis_qw' appears twice");
  expect_error(tracking_error(kHeader + "0,1,0\n"), "track.csv", "line 2: too few columns");
  expect_error(tracking_error(kHeader + "0,nan,0,0,0,0,0,0,1,0,0,0,0,0,0\n"), "track.csv",
               "line 2: pelvis_qw 'nan' is not a finite number");
  expect_error(tracking_error(kHeader + "0,1,0,0,0,1e400,0,0,1,0,0,0,0,0,0\n"), "track.csv",
               "line 2: pelvis_tx '1e400' is not a finite number");
  expect_error(tracking_error(kHeader + "0,1,0,0,0,0,0,0,1,0,0,0,0,0,12mm\n"), "track.csv",
               "line 2: femur_tz '12mm' is not a finite number");
  expect_error(tracking_error(kHeader + "0,0,0,0,0,0,0,0,1,0,0,0,0,0,0\n"), "track.csv",
               "line 2: the pelvis quaternion is zero");
  expect_error(tracking_error(kHeader + "0,1,0,0,0,0,0,0,1e-200,0,0,0,0,0,0\n"), "track.csv",
               "line 2: the femur quaternion is zero");
}

TEST(HostileTracking, HugeCoordinatesStayFinite) {
  // 1e30 mm is finite: the reader keeps it (the poses stay rigid and finite).
  const auto frames = parse_tracking_csv(kHeader + "0,1e30,0,0,1e30,1e30,0,0,1,0,0,0,0,0,0\n", "track.csv");
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_TRUE(frames[0].camera_from_pelvis_tracker.matrix().allFinite());
  EXPECT_NEAR(frames[0].camera_from_pelvis_tracker.linear().determinant(), 1.0, 1e-12);
}

std::string registration_error(const std::string& text) {
  return input_error_of([&] { (void)parse_registration_json(text, "reg.json"); });
}

TEST(HostileRegistration, EachDefectNamed) {
  const std::string ok = std::string("{\"pelvis_tracker_from_pelvis\":") + kPose + ",\"femur_from_femur_tracker\":" + kPose + "}";
  EXPECT_NO_THROW((void)parse_registration_json(ok, "reg.json"));
  expect_error(registration_error("[1]"), "reg.json", "expected a JSON object");
  expect_error(registration_error("{"), "reg.json", "not valid JSON");
  expect_error(registration_error(std::string("{\"pelvis_tracker_from_pelvis\":") + kPose + "}"), "reg.json",
               "missing \"femur_tracker_from_femur\" (or \"femur_from_femur_tracker\")");
  expect_error(registration_error("{\"pelvis_tracker_from_pelvis\":\"I\",\"femur_tracker_from_femur\":[]}"),
               "reg.json", "pelvis_tracker_from_pelvis");
  // A number beyond double threw json::out_of_range past the parse_error handler.
  expect_error(registration_error("{\"pelvis_tracker_from_pelvis\":[[1e400]]}"), "reg.json", "number overflow");
  // Two registrations of one bone in one file: refused, not the last one taken.
  expect_error(registration_error(std::string("{\"femur_tracker_from_femur\":") + kPose +
                                  ",\"femur_tracker_from_femur\":" + kPose + "}"),
               "reg.json", "duplicate key \"femur_tracker_from_femur\"");
}

std::string path_error(const std::string& text) {
  return input_error_of([&] { (void)parse_keyframe_path_json(text, "path.json"); });
}

TEST(HostileKeyframePath, EachDefectNamed) {
  const Motion m = parse_keyframe_path_json("{\"name\":\"p\",\"keyframes\":[[0,0,0],[3,4,0]]}", "path.json");
  EXPECT_DOUBLE_EQ(m.limit_deg, 5.0);
  // Beyond double: json::out_of_range escaped the parse_error handler as an internal error.
  expect_error(path_error("[[0,0,0],[1e400,0,0]]"), "path.json", "number overflow");
  // Finite but absurd: the path length is the search limit, walked in 1° steps.
  expect_error(path_error("[[0,0,0],[1e300,0,0]]"), "path.json", "keyframe 1: flexion 1e+300 is beyond ±360 degrees");
  expect_error(path_error("{\"keyframes\":[[0,0,0],[0,-400,0]]}"), "path.json", "keyframe 1: abduction");
  expect_error(path_error("[[0,0,0]]"), "path.json", "at least 2 keyframes, got 1");
  expect_error(path_error("[]"), "path.json", "at least 2 keyframes, got 0");
  expect_error(path_error("{\"keyframes\":5}"), "path.json", "\"keyframes\" is not an array");
  expect_error(path_error("{\"keyframes\":[[0,0,0],[1,0,0]],\"keyframes\":[[0,0,0],[0,0,0]]}"), "path.json",
               "duplicate key \"keyframes\" in the top-level object");
}

}  // namespace
}  // namespace orthosim::rom
