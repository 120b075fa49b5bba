#include "orthosim/core/random.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace orthosim {
namespace {

TEST(StreamRng, SameSeedAndStreamGiveSameSequence) {
  auto a = make_stream_rng(42, 7);
  auto b = make_stream_rng(42, 7);
  for (int i = 0; i < 100; ++i) EXPECT_EQ(a(), b());
}

TEST(StreamRng, DifferentStreamsDiffer) {
  auto a = make_stream_rng(42, 0);
  auto b = make_stream_rng(42, 1);
  auto c = make_stream_rng(43, 0);
  const auto first = a();
  EXPECT_NE(first, b());
  EXPECT_NE(first, c());
}

TEST(StandardNormal, MomentsMatch) {
  auto rng = make_stream_rng(1, 0);
  const int n = 200000;
  double sum = 0, sum2 = 0;
  for (int i = 0; i < n; ++i) {
    const double x = standard_normal(rng);
    ASSERT_TRUE(std::isfinite(x));
    sum += x;
    sum2 += x * x;
  }
  const double mean = sum / n;
  EXPECT_NEAR(mean, 0.0, 0.01);
  EXPECT_NEAR(sum2 / n - mean * mean, 1.0, 0.01);
}

}  // namespace
}  // namespace orthosim
