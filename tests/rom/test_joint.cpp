// ROM simulation on an analytic joint: the femur is a set of points, the pelvis a set of
// spherical obstacles, so every contact angle, clock position and map cell is known in closed form.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>
#include <tbb/global_control.h>

#include "orthosim/core/error.hpp"
#include "orthosim/core/units.hpp"
#include "orthosim/rom/joint.hpp"
#include "orthosim/rom/playback.hpp"
#include "orthosim/rom/rom_map.hpp"
#include "orthosim/rom/rom_output.hpp"
#include "support/hip_landmarks.hpp"

namespace orthosim::rom {
namespace {

using anatomy::HipFrames;
using anatomy::Landmarks;
using anatomy::Side;

struct Obstacle {
  Eigen::Vector3d centre;  // pelvis coordinates
  double radius;
};

// Femur points against spherical obstacles: signed distance |p − c| − ρ, contacts below the
// threshold with the closest point on the sphere.
class AnalyticEvaluator final : public PoseEvaluator {
 public:
  std::vector<Eigen::Vector3d> femur_points;  // femur coordinates
  std::vector<Obstacle> obstacles;
  collision::CollisionResult evaluate(const Eigen::Isometry3d& pelvis_from_femur,
                                      const collision::CollisionRequest& req) const override {
    collision::CollisionResult r;
    r.min_signed_distance_mm = std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < femur_points.size(); ++i) {
      const Eigen::Vector3d p = pelvis_from_femur * femur_points[i];
      for (const auto& o : obstacles) {
        const double d = (p - o.centre).norm() - o.radius;
        r.min_signed_distance_mm = std::min(r.min_signed_distance_mm, d);
        if (d < req.touching_threshold_mm) {
          r.impinging = true;
          r.touching = true;
          r.penetrating = r.penetrating || d < 0;
          if (req.want_contacts) {
            collision::Contact c;
            c.point_on_femur = p;
            c.point_on_pelvis = o.centre + o.radius * (p - o.centre).normalized();
            c.signed_distance_mm = d;
            c.femur_triangle = static_cast<std::int32_t>(i);
            r.contacts.push_back(c);
          }
        }
      }
    }
    return r;
  }
};

using test::left_hip_landmarks;
using test::mirrored;

// The analytic hip: femur point P at femoral (0, 0, −L) (a "knee"); an obstacle of radius ρ at
// the knee's position at flexion f0. Flexion contact: f0 − 2·asin((ρ + thr) / 2L).
constexpr double kL = 100, kRho = 10, kF0 = 105;
double expected_flexion(double thr = 0.1) {
  return kF0 - 2 * rad_to_deg(std::asin((kRho + thr) / (2 * kL)));
}

struct Hip {
  HipFrames frames;
  AnalyticEvaluator evaluator;
  JointModel model;
};

std::unique_ptr<Hip> make_hip(const Landmarks& l, const Eigen::Isometry3d& world = Eigen::Isometry3d::Identity()) {
  auto h = std::make_unique<Hip>();
  Landmarks moved;
  moved.set_source(l.source());
  for (const auto& lm : l.all()) moved.add(lm.name, world * lm.position_mm);
  h->frames = anatomy::build_hip_frames(moved, {});
  const Eigen::Isometry3d femoral = h->frames.femur_from_femoral_frame;
  h->evaluator.femur_points = {femoral * Eigen::Vector3d(0, 0, -kL)};
  // Obstacle: where the knee is at flexion f0 (pelvic frame), placed in pelvis coordinates.
  const Eigen::Isometry3d at_f0 = h->frames.pelvis_from_femur({kF0, 0, 0});
  h->evaluator.obstacles = {{at_f0 * h->evaluator.femur_points[0], kRho}};
  h->model.evaluator = &h->evaluator;
  h->model.frames = h->frames;
  return h;
}

TEST(RomJoint, FlexionStopsAtTheAnalyticContact) {
  auto h = make_hip(left_hip_landmarks());
  RomOptions o;
  const MotionResult r = simulate_motion(h->model, builtin_motion("flexion"), o);
  ASSERT_TRUE(r.search.impinged);
  const double expected = expected_flexion();
  EXPECT_EQ(r.search.rom_deg_seed_steps, std::floor(expected));
  EXPECT_LE(r.search.rom_deg, expected);
  EXPECT_GE(r.search.rom_deg, expected - 0.01);
  ASSERT_TRUE(r.impingement);
  const Impingement& i = *r.impingement;
  EXPECT_EQ(i.contact_count, 1u);
  // Contact midpoint at the knee's flexed position: anterior L·sin f, superior −L·cos f, so the
  // clock reads (180° − f)/30° hours.
  EXPECT_NEAR(i.clock_hours, (180 - expected) / 30, 0.01);
  EXPECT_NEAR(i.centroid_mm.norm(), kL - 0.05, 0.1);
  EXPECT_GT(i.depth_mm, 0);  // the 1° step went past the contact
  EXPECT_NEAR(i.depth_mm, kRho - 2 * kL * std::sin(deg_to_rad(kF0 - std::ceil(expected)) / 2), 1e-9);
  EXPECT_FALSE(i.structures.empty());
}

TEST(RomJoint, MotionsThatDoNotReachTheObstacleSayTheLimit) {
  auto h = make_hip(left_hip_landmarks());
  RomOptions o;
  o.search.limit_deg = 60;
  const MotionResult r = simulate_motion(h->model, builtin_motion("abduction"), o);
  EXPECT_FALSE(r.search.impinged);
  EXPECT_EQ(r.search.rom_deg, 60);
  EXPECT_FALSE(r.impingement);
  const auto j = motion_json(r, true);
  EXPECT_EQ(j["note"], "no impingement within the limit");
}

TEST(RomJoint, RightHipMirrorsTheLeftAndRigidMotionChangesNothing) {
  auto left = make_hip(left_hip_landmarks());
  auto right = make_hip(mirrored(left_hip_landmarks()));
  EXPECT_EQ(right->frames.side, Side::right);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  Eigen::Isometry3d world = Eigen::Isometry3d::Identity();
  world.linear() = Eigen::AngleAxisd(2.1, Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized()).toRotationMatrix();
  world.translation() = Eigen::Vector3d(300 * u(rng), 300 * u(rng), 300 * u(rng));
  auto moved = make_hip(left_hip_landmarks(), world);
  RomOptions o;
  const double l = simulate_motion(left->model, builtin_motion("flexion"), o).search.rom_deg;
  const double r = simulate_motion(right->model, builtin_motion("flexion"), o).search.rom_deg;
  const double m = simulate_motion(moved->model, builtin_motion("flexion"), o).search.rom_deg;
  EXPECT_NEAR(l, r, 0.01);
  EXPECT_NEAR(l, m, 0.01);
  const auto ri = simulate_motion(right->model, builtin_motion("flexion"), o).impingement;
  EXPECT_NEAR(ri->clock_hours, (180 - expected_flexion()) / 30, 0.01);  // 3 o'clock anterior on both sides
}

TEST(RomJoint, NeutralContactIsAnInputErrorWithDepthAndLocation) {
  auto h = make_hip(left_hip_landmarks());
  h->evaluator.obstacles.push_back({h->frames.pelvis_from_femur({}) * h->evaluator.femur_points[0] +
                                        Eigen::Vector3d(0, 0, -9.5), 10});
  try {
    check_neutral_pose(h->model, {}, "pelvis.stl + femur.stl");
    FAIL();
  } catch (const InputError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("pelvis.stl + femur.stl: the bones already interpenetrate in the neutral pose (depth 0.50 mm"),
              std::string::npos) << msg;
    EXPECT_NE(msg.find("o'clock"), std::string::npos) << msg;
  }
  auto ok = make_hip(left_hip_landmarks());
  EXPECT_NO_THROW(check_neutral_pose(ok->model, {}, "x"));
}

TEST(RomJoint, MapIsTheAnalyticRegionAndDeterministic) {
  auto h = make_hip(left_hip_landmarks());
  RomOptions o;
  const auto [a, b] = parse_map_spec("flexion:80:120:2,abduction:-10:10:1");
  const RomMap map = compute_rom_map(h->model, a, b, o);
  ASSERT_EQ(map.a_values.size(), 21u);
  ASSERT_EQ(map.b_values.size(), 21u);
  // Knee positions on the unit sphere of radius L: cell free iff the knee is farther than ρ+thr
  // from the obstacle; recompute independently from the frames.
  for (std::size_t i = 0; i < map.a_values.size(); ++i) {
    for (std::size_t j = 0; j < map.b_values.size(); ++j) {
      const Eigen::Vector3d knee = h->frames.pelvis_from_femur({map.a_values[i], map.b_values[j], 0}) *
                                   h->evaluator.femur_points[0];
      const bool free = (knee - h->evaluator.obstacles[0].centre).norm() - kRho >= 0.1;
      EXPECT_EQ(map.free[i * map.b_values.size() + j] != 0, free);
    }
  }
  tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
  const RomMap serial = compute_rom_map(h->model, a, b, o);
  EXPECT_EQ(serial.free, map.free);
  EXPECT_LT(map.free_count(), map.free.size());
  EXPECT_GT(map.free_count(), 0u);
  const std::string csv = rom_map_csv(map);
  EXPECT_EQ(csv.rfind("flexion_deg,abduction_deg,free\n80,-10,", 0), 0u);
  EXPECT_NE(rom_map_svg(map, "t").find("<svg"), std::string::npos);
  EXPECT_THROW(parse_map_spec("flexion:0:10"), InputError);
  EXPECT_THROW(parse_map_spec("twist:0:10:1,flexion:0:1:1"), InputError);
  EXPECT_THROW(parse_map_spec("flexion:0:10:0,abduction:0:1:1"), InputError);
}

TEST(RomJoint, SetAngleSetsTheNamedAngleAndLeavesTheOthers) {
  const anatomy::JointAngles base{25.0, -7.0, 12.0};
  struct Case {
    const char* name;
    double value;
    anatomy::JointAngles expected;
  };
  for (const Case& c : {Case{"flexion", 40.0, {40.0, -7.0, 12.0}}, Case{"extension", 10.0, {-10.0, -7.0, 12.0}},
                        Case{"abduction", 15.0, {25.0, 15.0, 12.0}}, Case{"adduction", 15.0, {25.0, -15.0, 12.0}},
                        Case{"rotation", -30.0, {25.0, -7.0, -30.0}}, Case{"ir", 30.0, {25.0, -7.0, 30.0}},
                        Case{"er", 30.0, {25.0, -7.0, -30.0}}}) {
    SCOPED_TRACE(c.name);
    anatomy::JointAngles angles = base;
    set_angle(angles, c.name, c.value);
    EXPECT_EQ(angles.flexion_deg, c.expected.flexion_deg);
    EXPECT_EQ(angles.abduction_deg, c.expected.abduction_deg);
    EXPECT_EQ(angles.rotation_deg, c.expected.rotation_deg);
    set_angle(angles, c.name, c.value);  // setting twice is setting once
    EXPECT_EQ(angles.flexion_deg, c.expected.flexion_deg);
    EXPECT_EQ(angles.abduction_deg, c.expected.abduction_deg);
    EXPECT_EQ(angles.rotation_deg, c.expected.rotation_deg);
  }
  anatomy::JointAngles angles = base;
  EXPECT_THROW(set_angle(angles, "twist", 1.0), InputError);
}

// A map cell is the base pose with the two mapped angles set: with a base that already flexes,
// the map must equal the one computed from explicit cell angles (not base + cell).
TEST(RomJoint, MapCellsSetTheirAnglesOverTheBase) {
  auto h = make_hip(left_hip_landmarks());
  RomOptions o;
  const auto [a, b] = parse_map_spec("flexion:80:120:4,abduction:-10:10:2");
  const RomMap over_zero = compute_rom_map(h->model, a, b, o);
  const RomMap over_base = compute_rom_map(h->model, a, b, o, anatomy::JointAngles{60.0, 20.0, 0.0});
  EXPECT_EQ(over_base.free, over_zero.free);
  EXPECT_LT(over_zero.free_count(), over_zero.free.size());
  EXPECT_GT(over_zero.free_count(), 0u);
  for (const char* spec : {"flexion:0:10:1,extension:0:10:1", "abduction:0:1:1,adduction:0:1:1", "ir:0:1:1,er:0:1:1",
                           "rotation:0:1:1,ir:0:1:1", "flexion:0:1:1,flexion:0:1:1"}) {
    SCOPED_TRACE(spec);
    EXPECT_THROW(parse_map_spec(spec), InputError);
  }
}

TEST(RomJoint, PlaybackRecoversTheSimulatedAnglesEq53) {
  auto h = make_hip(left_hip_landmarks());
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  auto random_pose = [&]() {
    Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
    t.linear() = Eigen::AngleAxisd(3 * u(rng), Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized()).toRotationMatrix();
    t.translation() = Eigen::Vector3d(500 * u(rng), 500 * u(rng), 1500 + 200 * u(rng));
    return t;
  };
  Registration reg;
  reg.pelvis_tracker_from_pelvis = random_pose();
  reg.femur_tracker_from_femur = random_pose();
  std::vector<TrackedFrame> frames;
  std::vector<JointAngles> truth;
  for (int k = 0; k <= 41; ++k) {
    // The last frame sits the knee on the obstacle: impinging, distance −ρ.
    const JointAngles a = k == 41 ? JointAngles{kF0, 0, 0}
                                  : JointAngles{k * 2.8, 5 * std::sin(k * 0.3), 10 * std::cos(k * 0.2)};
    truth.push_back(a);
    TrackedFrame f;
    f.id = std::to_string(k);
    f.camera_from_pelvis_tracker = random_pose();
    // camera_from_femur_tracker = camera_from_pelvis_tracker · pelvis_tracker_from_pelvis
    //                             · pelvis_from_femur · femur_from_femur_tracker
    f.camera_from_femur_tracker = f.camera_from_pelvis_tracker * reg.pelvis_tracker_from_pelvis *
                                  h->frames.pelvis_from_femur(a) * reg.femur_tracker_from_femur.inverse();
    frames.push_back(f);
  }
  // Through the file formats, as the CLI reads them.
  const auto parsed = parse_tracking_csv(tracking_csv(frames), "frames.csv");
  const Registration reg2 = parse_registration_json(registration_json(reg), "reg.json");
  const auto out = play_back(h->model, parsed, reg2, {});
  ASSERT_EQ(out.size(), truth.size());
  const double contact = expected_flexion();
  for (std::size_t k = 0; k < out.size(); ++k) {
    EXPECT_NEAR(out[k].angles.flexion_deg, truth[k].flexion_deg, 1e-6);
    EXPECT_NEAR(out[k].angles.abduction_deg, truth[k].abduction_deg, 1e-6);
    EXPECT_NEAR(out[k].angles.rotation_deg, truth[k].rotation_deg, 1e-6);
    EXPECT_NEAR(out[k].centre_translation_mm.norm(), 0, 1e-6);
    const bool clear = truth[k].flexion_deg < contact - 3;  // only flexion brings the knee near
    if (clear) {
      EXPECT_FALSE(out[k].impinging) << k;
    }
  }
  EXPECT_TRUE(out.back().impinging);
  EXPECT_NEAR(out.back().min_distance_mm, -kRho, 1e-6);
  EXPECT_NE(playback_csv(out).find("frame,flexion_deg"), std::string::npos);
  EXPECT_THROW(parse_tracking_csv("frame,pelvis_qw\n1,1\n", "t.csv"), InputError);
  EXPECT_THROW(parse_registration_json("{}", "r.json"), InputError);
}

TEST(RomJoint, ClockText) {
  EXPECT_EQ(clock_text(12.0), "12:00");
  EXPECT_EQ(clock_text(1.5), "1:30");
  EXPECT_EQ(clock_text(11.999), "12:00");
  EXPECT_NEAR(clock_hours({0, 0, 1}, Side::left), 12, 1e-12);
  EXPECT_NEAR(clock_hours({0, -1, 0}, Side::left), 3, 1e-12);   // anterior, left: −Y
  EXPECT_NEAR(clock_hours({0, 1, 0}, Side::right), 3, 1e-12);   // anterior, right: +Y
  EXPECT_NEAR(clock_hours({0, 0, -1}, Side::right), 6, 1e-12);
}

TEST(RomJoint, TableComparesTwoRuns) {
  std::vector<TableRow> cam{{"ir90", 3.2, 3, true, "1:30", "head-neck junction vs acetabular rim"}};
  std::vector<TableRow> healthy{{"ir90", 18.5, 18, true, "1:00", "femoral neck vs acetabular rim"}};
  const std::string csv = rom_csv(cam, &healthy, "cam", "healthy");
  EXPECT_NE(csv.find("ir90,3.20,3,1,1:30,head-neck junction vs acetabular rim,,,18.50,18,-15.30"), std::string::npos) << csv;
  EXPECT_NE(rom_table_text(cam, &healthy, "cam", "healthy").find("Internal rotation in 90° of flexion"), std::string::npos);
}

}  // namespace
}  // namespace orthosim::rom

namespace orthosim::rom {
namespace {

TEST(RomJoint, RegionLabelsCsv) {
  const RegionLabels l = parse_region_labels_csv("triangle,region\n0,rim\n2,aiis\n1,rim\n", 4, "r.csv");
  EXPECT_EQ(l.name_of(0), "acetabular rim");
  EXPECT_EQ(l.name_of(1), "acetabular rim");
  EXPECT_EQ(l.name_of(2), "AIIS");
  EXPECT_EQ(l.name_of(3), "");
  EXPECT_EQ(l.name_of(-1), "");
  EXPECT_EQ(structure_name("head_neck_junction"), "head-neck junction");
  try {
    parse_region_labels_csv("triangle,region\n9,rim\n", 4, "r.csv");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("r.csv: line 2: triangle 9 is beyond"), std::string::npos) << e.what();
  }
  EXPECT_THROW(parse_region_labels_csv("x,rim\n", 4, "r.csv"), InputError);
}

}  // namespace
}  // namespace orthosim::rom
