#include "orthosim/calibration/repeatability.hpp"

#include <gtest/gtest.h>

#include "orthosim/core/error.hpp"

namespace orthosim::calibration {
namespace {

TEST(Repeatability, ReproducesTheDissertationsSummaryRows) {
  // Tables 3-1 to 3-3, calibrations 1 to 5; their Mean and SD rows (sample SD, n − 1).
  const double fit[] = {0.15, 0.21, 0.09, 0.14, 0.10};
  const double before[] = {0.71, 0.76, 0.69, 0.83, 0.75};
  const double after[] = {0.33, 0.36, 0.40, 0.35, 0.58};
  const Eigen::Vector3d t[] = {{-27.07, 0.09, -201.38}, {-27.62, 0.14, -201.29}, {-27.38, -0.17, -201.41},
                               {-27.49, -0.17, -201.23}, {-27.12, -0.02, -201.51}};
  std::vector<SessionSummary> sessions;
  for (int i = 0; i < 5; ++i) sessions.push_back({"calibration " + std::to_string(i + 1), t[i], before[i], after[i], fit[i]});
  const Repeatability r = summarize_sessions(sessions);
  ASSERT_TRUE(r.centre_fit_rms_mm.has_value());
  EXPECT_NEAR(r.centre_fit_rms_mm->mean, 0.14, 0.005);
  EXPECT_NEAR(r.centre_fit_rms_mm->sd, 0.05, 0.005);
  EXPECT_NEAR(r.rms_before_mm.mean, 0.75, 0.005);
  EXPECT_NEAR(r.rms_before_mm.sd, 0.05, 0.005);
  EXPECT_NEAR(r.rms_after_mm.mean, 0.40, 0.005);
  EXPECT_NEAR(r.rms_after_mm.sd, 0.10, 0.005);
  EXPECT_NEAR(r.offset_mean_mm.x(), -27.34, 0.005);
  EXPECT_NEAR(r.offset_mean_mm.y(), -0.03, 0.005);
  EXPECT_NEAR(r.offset_mean_mm.z(), -201.36, 0.005);
}

TEST(Repeatability, EdgeCases) {
  EXPECT_THROW(summarize_sessions({}), InputError);
  const Repeatability one = summarize_sessions({{"a", {1, 2, 3}, 0.5, 0.2, std::nullopt}});
  EXPECT_EQ(one.offset_sd_mm, Eigen::Vector3d::Zero());
  EXPECT_FALSE(one.centre_fit_rms_mm.has_value());
  EXPECT_DOUBLE_EQ(mean_sd({2.0, 4.0}).sd, std::sqrt(2.0));
}

}  // namespace
}  // namespace orthosim::calibration
