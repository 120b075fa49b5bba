#include "orthosim/rom/motion.hpp"

#include <gtest/gtest.h>

#include "orthosim/core/error.hpp"

namespace orthosim::rom {
namespace {

TEST(RomMotion, BuiltinsFollowSection52) {
  const auto fl = builtin_motion("flexion").at(30);
  EXPECT_DOUBLE_EQ(fl.flexion_deg, 30);
  EXPECT_DOUBLE_EQ(builtin_motion("extension").at(10).flexion_deg, -10);
  EXPECT_DOUBLE_EQ(builtin_motion("abduction").at(10).abduction_deg, 10);
  EXPECT_DOUBLE_EQ(builtin_motion("adduction").at(10).abduction_deg, -10);
  const auto ir = builtin_motion("ir90").at(12);
  EXPECT_DOUBLE_EQ(ir.flexion_deg, 90);
  EXPECT_DOUBLE_EQ(ir.rotation_deg, 12);
  EXPECT_DOUBLE_EQ(builtin_motion("er90").at(12).rotation_deg, -12);
  const auto fadir = builtin_motion("fadir").at(5);
  EXPECT_DOUBLE_EQ(fadir.flexion_deg, 90);
  EXPECT_LT(fadir.abduction_deg, 0);
  EXPECT_DOUBLE_EQ(fadir.rotation_deg, 5);
  EXPECT_EQ(six_movement_names().size(), 6u);
  EXPECT_THROW(builtin_motion("twist"), InputError);
}

TEST(RomMotion, KeyframePathIsArcLengthParametrised) {
  const Motion m = parse_keyframe_path_json(
      R"({"name":"p","keyframes":[{"flexion":0},{"flexion":30},{"flexion":30,"rotation":40}]})", "p.json");
  EXPECT_EQ(m.name, "p");
  EXPECT_DOUBLE_EQ(m.limit_deg, 70);
  EXPECT_DOUBLE_EQ(m.at(15).flexion_deg, 15);
  const auto a = m.at(50);
  EXPECT_DOUBLE_EQ(a.flexion_deg, 30);
  EXPECT_DOUBLE_EQ(a.rotation_deg, 20);
  EXPECT_DOUBLE_EQ(m.at(1000).rotation_deg, 40);
  const Motion arrays = parse_keyframe_path_json("[[0,0,0],[3,4,0]]", "q.json");
  EXPECT_DOUBLE_EQ(arrays.limit_deg, 5);
}

TEST(RomMotion, BadKeyframesNameTheFile) {
  for (const char* text : {R"([[0,0,0],[NaN,0,0]])", R"([[0,0,0],["NaN",0,0]])", R"([[0,0,0]])",
                           R"({"keyframes":[[0,0,0],[null,1,1]]})", R"([[0,0],[1,1]])"}) {
    try {
      parse_keyframe_path_json(text, "path.json");
      FAIL() << text;
    } catch (const InputError& e) {
      EXPECT_EQ(std::string(e.what()).rfind("path.json: ", 0), 0u) << e.what();
    }
  }
}

}  // namespace
}  // namespace orthosim::rom
