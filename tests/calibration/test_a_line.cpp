#include "orthosim/calibration/a_line.hpp"

#include <cmath>
#include <numbers>
#include <vector>

#include <gtest/gtest.h>

#include "orthosim/core/random.hpp"

namespace orthosim::calibration {
namespace {

const ALineFormat kFormat;  // 50 MHz, 8 bit, baseline 128

// A Gaussian-enveloped 10 MHz pulse of `amplitude` counts centred at `centre` (samples).
std::vector<double> pulse_line(std::size_t n, double centre, double amplitude, double phase = 0.3,
                               double sigma_samples = 4.0) {
  std::vector<double> line(n, kFormat.baseline);
  for (std::size_t k = 0; k < n; ++k) {
    const double u = (static_cast<double>(k) - centre);
    line[k] += amplitude * std::exp(-0.5 * u * u / (sigma_samples * sigma_samples)) *
               std::cos(2.0 * std::numbers::pi * 0.2 * u + phase);
  }
  return line;
}

TEST(ALine, Equation3_1) {
  // 25 mm in water at 1450 m/s: t = 2·25 mm / 1.45 mm/µs = 34.48 µs; d = v·t/2.
  EXPECT_NEAR(distance_to_time_of_flight_us(1450.0, 25.0), 50.0 / 1.45, 1e-12);
  EXPECT_NEAR(time_of_flight_distance_mm(1450.0, 50.0 / 1.45), 25.0, 1e-12);
  EXPECT_NEAR(time_of_flight_distance_mm(1540.0, 10.0), 7.7, 1e-12);
}

TEST(ALine, EnvelopeOfACarrierIsItsAmplitude) {
  // A steady 10 MHz carrier of amplitude 50: both envelopes estimate 50 away from the ends.
  std::vector<double> line(400);
  for (std::size_t k = 0; k < line.size(); ++k) {
    line[k] = kFormat.baseline + 50.0 * std::sin(2.0 * std::numbers::pi * 0.2 * static_cast<double>(k) + 0.7);
  }
  for (Envelope e : {Envelope::rectify_lowpass, Envelope::analytic}) {
    EchoDetectionOptions options;
    options.envelope = e;
    std::vector<double> env;
    envelope(line, 100, 300, kFormat, options, env);
    for (double v : env) EXPECT_NEAR(v, 50.0, e == Envelope::analytic ? 0.5 : 2.0);
  }
}

TEST(ALine, SubSamplePeakOfACleanPulse) {
  for (Envelope e : {Envelope::rectify_lowpass, Envelope::analytic}) {
    EchoDetectionOptions options;
    options.envelope = e;
    for (double centre : {1200.0, 1200.25, 1200.5, 1200.8, 1731.37}) {
      const auto line = pulse_line(3000, centre, 100.0);
      const Echo echo = detect_echo(line, {900, 1600}, kFormat, options);
      ASSERT_TRUE(echo.found());
      // The analytic envelope of a Gaussian pulse is the Gaussian itself; the rectified one
      // keeps a little of the carrier's phase (≈ 0.2 sample = 3 µm in water).
      const bool analytic = e == Envelope::analytic;
      EXPECT_NEAR(echo.peak_sample, centre, analytic ? 0.05 : 0.25);
      EXPECT_NEAR(echo.time_of_flight_us, echo.peak_sample / 50.0, 1e-12);
      EXPECT_NEAR(echo.amplitude, 100.0, analytic ? 8.0 : 20.0);  // smoothing lowers a short peak
    }
  }
}

TEST(ALine, QuantisedNoisyPulseStaysWithinAFractionOfASample) {
  for (Envelope e : {Envelope::rectify_lowpass, Envelope::analytic}) {
    EchoDetectionOptions options;
    options.envelope = e;
    auto rng = make_stream_rng(7, 0);
    double worst = 0.0;
    for (int trial = 0; trial < 50; ++trial) {
      const double centre = 1000.0 + 1000.0 * uniform01(rng);
      auto line = pulse_line(3000, centre, 60.0, 6.28 * uniform01(rng));
      for (double& v : line) v = std::clamp(std::round(v + 2.0 * standard_normal(rng)), 0.0, 255.0);
      const Echo echo = detect_echo(line, {900, 1600}, kFormat, options);
      ASSERT_TRUE(echo.found());
      worst = std::max(worst, std::abs(echo.peak_sample - centre));
    }
    // 0.5 sample = 7 µm in water: far below the tracking noise.
    EXPECT_LT(worst, e == Envelope::analytic ? 0.4 : 0.5);
  }
}

TEST(ALine, StrongestEchoInsideTheWindowWins) {
  auto line = pulse_line(3000, 1500.0, 80.0);
  const auto clutter = pulse_line(3000, 1900.0, 30.0);
  const auto bang = pulse_line(3000, 12.0, 120.0);  // the transmit pulse, before the window
  for (std::size_t k = 0; k < line.size(); ++k) line[k] += (clutter[k] - 128.0) + (bang[k] - 128.0);
  const Echo echo = detect_echo(line, {900, 1600}, kFormat);
  ASSERT_TRUE(echo.found());
  EXPECT_NEAR(echo.peak_sample, 1500.0, 0.1);
}

TEST(ALine, RejectionReasons) {
  const auto weak = pulse_line(3000, 1500.0, 15.0);  // below the threshold of 20
  Echo echo = detect_echo(weak, {900, 1600}, kFormat);
  EXPECT_EQ(echo.status, EchoStatus::below_threshold);
  EXPECT_NEAR(echo.amplitude, 15.0, 1.0);
  EXPECT_EQ(to_string(echo.status), "below_threshold");

  const std::vector<double> flat(3000, 128.0);
  EXPECT_EQ(detect_echo(flat, {900, 1600}, kFormat).status, EchoStatus::below_threshold);
  EXPECT_EQ(detect_echo(std::vector<double>{}, {0, 10}, kFormat).status, EchoStatus::empty_signal);

  const auto strong = pulse_line(3000, 1500.0, 80.0);
  EXPECT_EQ(detect_echo(strong, {2000, 1001}, kFormat).status, EchoStatus::window_out_of_range);
  EXPECT_EQ(detect_echo(strong, {900, 2}, kFormat).status, EchoStatus::window_out_of_range);
  // The echo straddles the window's start: its maximum inside is the first sample.
  EXPECT_EQ(detect_echo(strong, {1502, 500}, kFormat).status, EchoStatus::peak_at_window_edge);

  auto broken = strong;
  broken[1400] = std::nan("");
  EXPECT_EQ(detect_echo(broken, {900, 1600}, kFormat).status, EchoStatus::non_finite_sample);
  // A NaN outside the window and its filter margin does not matter.
  broken[1400] = 128.0;
  broken[10] = std::nan("");
  EXPECT_TRUE(detect_echo(broken, {900, 1600}, kFormat).found());
}

TEST(ALine, ThresholdIsConfigurable) {
  const auto weak = pulse_line(3000, 1500.0, 15.0);
  EchoDetectionOptions options;
  options.threshold = 10.0;
  const Echo echo = detect_echo(weak, {900, 1600}, kFormat, options);
  ASSERT_TRUE(echo.found());
  EXPECT_NEAR(echo.peak_sample, 1500.0, 0.1);
}

TEST(ALine, OtherSamplingRateAndEvenPeriod) {
  // 40 MHz with a 10 MHz carrier: a period of 4 samples (the even-length low-pass).
  ALineFormat format;
  format.sampling_rate_mhz = 40.0;
  std::vector<double> line(2000, 128.0);
  const double centre = 1000.4;
  for (std::size_t k = 0; k < line.size(); ++k) {
    const double u = static_cast<double>(k) - centre;
    line[k] += 70.0 * std::exp(-0.5 * u * u / 9.0) * std::cos(2.0 * std::numbers::pi * 0.25 * u);
  }
  const Echo echo = detect_echo(line, {500, 1000}, format);
  ASSERT_TRUE(echo.found());
  EXPECT_NEAR(echo.peak_sample, centre, 0.05);
  EXPECT_NEAR(echo.time_of_flight_us, centre / 40.0, 0.05 / 40.0);
}

}  // namespace
}  // namespace orthosim::calibration
