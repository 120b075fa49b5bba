#include "orthosim/anatomy/landmarks.hpp"

#include <gtest/gtest.h>

#include "orthosim/core/error.hpp"
#include "support/cli.hpp"

namespace orthosim::anatomy {
namespace {

Landmarks sample() {
  Landmarks l;
  l.add("ASIS_L", {1.5, -2.25, 3.125});
  l.add("HC", {0.1, 0.2, 0.3});
  return l;
}

TEST(Landmarks, MarkupsJsonRoundTrip) {
  test::TempDir dir;
  write_markups_json(dir / "l.mrk.json", sample());
  const Landmarks back = read_landmarks(dir / "l.mrk.json");
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back.all()[0].name, "ASIS_L");
  EXPECT_EQ(back.at("ASIS_L"), Eigen::Vector3d(1.5, -2.25, 3.125));
  EXPECT_EQ(back.at("HC"), Eigen::Vector3d(0.1, 0.2, 0.3));
}

TEST(Landmarks, CsvRoundTripIsExact) {
  test::TempDir dir;
  write_landmarks_csv(dir / "l.csv", sample());
  const Landmarks back = read_landmarks(dir / "l.csv");
  EXPECT_EQ(back.at("HC"), Eigen::Vector3d(0.1, 0.2, 0.3));
}

TEST(Landmarks, RasIsConvertedWithANote) {
  const std::string text =
      R"({"markups":[{"type":"Fiducial","coordinateSystem":"RAS","controlPoints":[{"label":"HC","position":[1,2,3]}]}]})";
  LandmarkReadNotes notes;
  const Landmarks l = parse_markups_json(text, "x.mrk.json", &notes);
  EXPECT_EQ(l.at("HC"), Eigen::Vector3d(-1, -2, 3));
  ASSERT_EQ(notes.notes.size(), 1u);
}

TEST(Landmarks, DefectsAreInputErrorsNamingTheFile) {
  const auto expect_error = [](const std::string& text, const std::string& needle) {
    try {
      parse_markups_json(text, "bad.mrk.json");
      ADD_FAILURE() << "no error for " << text;
    } catch (const InputError& e) {
      const std::string what = e.what();
      EXPECT_EQ(what.rfind("bad.mrk.json", 0), 0u) << what;
      EXPECT_NE(what.find(needle), std::string::npos) << what;
    }
  };
  expect_error("{", "not valid JSON");
  expect_error(R"({"markups":[{"controlPoints":[{"position":[1,2,3]}]}]})", "no label");
  expect_error(R"({"markups":[{"controlPoints":[{"label":"A","position":[1,2,3]},{"label":"A","position":[1,2,3]}]}]})",
               "duplicate landmark 'A'");
  expect_error(R"({"markups":[{"controlPoints":[{"label":"A","position":[1,"x",3]}]}]})", "not numeric");
  EXPECT_THROW(parse_landmarks_csv("HC,1,2,nan\n", "l.csv"), InputError);
  EXPECT_THROW(parse_landmarks_csv("HC,1,2\n", "l.csv"), InputError);
  EXPECT_THROW(sample().at("FHC"), InputError);
}

}  // namespace
}  // namespace orthosim::anatomy
