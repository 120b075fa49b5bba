#include "orthosim/calibration/a_line.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace orthosim::calibration {
namespace {

// Low-pass of the rectified signal: a moving average over one carrier period. Rectifying a
// carrier of amplitude A leaves a mean of 2A/π plus ripple at 2·f0 and its harmonics, all of
// which a box of one period removes; the π/2 factor makes the envelope estimate A itself, the
// same quantity the analytic envelope gives, so one threshold serves both. An even period
// length uses L + 1 taps with half-weight ends: the average of two boxes one sample apart, still
// centred (no half-sample delay) and still zero at multiples of f0.
struct BoxKernel {
  int half = 0;
  double inner = 1.0;
  double end = 1.0;
};

BoxKernel box_kernel(const ALineFormat& format, const EchoDetectionOptions& options) {
  const double period = format.sampling_rate_mhz / options.carrier_mhz;
  const int length = std::max(1, static_cast<int>(std::lround(period)));
  BoxKernel k;
  if (length % 2 == 1) {
    k.half = (length - 1) / 2;
    k.inner = k.end = 1.0 / length;
  } else {
    k.half = length / 2;
    k.inner = 1.0 / length;
    k.end = 0.5 / length;
  }
  k.inner *= std::numbers::pi / 2.0;
  k.end *= std::numbers::pi / 2.0;
  return k;
}

int kernel_half_length(const ALineFormat& format, const EchoDetectionOptions& options) {
  return options.envelope == Envelope::rectify_lowpass ? box_kernel(format, options).half
                                                       : std::max(1, options.hilbert_half_taps);
}

// Signal relative to the baseline, zero outside the A-line.
inline double centred(std::span<const double> s, std::ptrdiff_t i, double baseline) {
  if (i < 0 || i >= static_cast<std::ptrdiff_t>(s.size())) return 0.0;
  return s[static_cast<std::size_t>(i)] - baseline;
}

}  // namespace

std::string to_string(EchoStatus status) {
  switch (status) {
    case EchoStatus::found: return "found";
    case EchoStatus::empty_signal: return "empty_signal";
    case EchoStatus::window_out_of_range: return "window_out_of_range";
    case EchoStatus::non_finite_sample: return "non_finite_sample";
    case EchoStatus::below_threshold: return "below_threshold";
    case EchoStatus::peak_at_window_edge: return "peak_at_window_edge";
  }
  return "unknown";
}

void envelope(std::span<const double> samples, std::size_t first, std::size_t last,
              const ALineFormat& format, const EchoDetectionOptions& options,
              std::vector<double>& out) {
  out.assign(last > first ? last - first : 0, 0.0);
  const double baseline = format.baseline;
  const auto f = static_cast<std::ptrdiff_t>(first);
  if (options.envelope == Envelope::rectify_lowpass) {
    const BoxKernel k = box_kernel(format, options);
    for (std::size_t j = 0; j < out.size(); ++j) {
      const std::ptrdiff_t c = f + static_cast<std::ptrdiff_t>(j);
      double sum = 0.0;
      for (int m = -k.half + 1; m <= k.half - 1; ++m) sum += std::abs(centred(samples, c + m, baseline));
      sum *= k.inner;
      if (k.half > 0) {
        sum += k.end * (std::abs(centred(samples, c - k.half, baseline)) +
                        std::abs(centred(samples, c + k.half, baseline)));
      } else {
        sum = k.inner * std::abs(centred(samples, c, baseline));
      }
      out[j] = sum;
    }
    return;
  }
  // Analytic signal x + i·H(x): ideal Hilbert kernel 2/(π n) on odd n, Blackman-windowed.
  const int half = std::max(1, options.hilbert_half_taps);
  std::vector<double> kernel(static_cast<std::size_t>(half) + 1, 0.0);
  for (int n = 1; n <= half; n += 2) {
    const double w = 0.42 + 0.5 * std::cos(std::numbers::pi * n / (half + 1)) +
                     0.08 * std::cos(2.0 * std::numbers::pi * n / (half + 1));
    kernel[static_cast<std::size_t>(n)] = 2.0 / (std::numbers::pi * n) * w;
  }
  for (std::size_t j = 0; j < out.size(); ++j) {
    const std::ptrdiff_t c = f + static_cast<std::ptrdiff_t>(j);
    double h = 0.0;
    for (int n = 1; n <= half; n += 2) {
      h += kernel[static_cast<std::size_t>(n)] *
           (centred(samples, c - n, baseline) - centred(samples, c + n, baseline));
    }
    const double x = centred(samples, c, baseline);
    out[j] = std::sqrt(x * x + h * h);
  }
}

Echo detect_echo(std::span<const double> samples, const EchoWindow& window,
                 const ALineFormat& format, const EchoDetectionOptions& options,
                 std::vector<double>& scratch) {
  Echo echo;
  if (samples.empty()) {
    echo.status = EchoStatus::empty_signal;
    return echo;
  }
  // Three samples are the least a sub-sample peak needs.
  if (window.width < 3 || window.start > samples.size() ||
      window.width > samples.size() - window.start) {
    echo.status = EchoStatus::window_out_of_range;
    return echo;
  }
  const std::size_t half = static_cast<std::size_t>(kernel_half_length(format, options));
  const std::size_t lo = window.start >= half ? window.start - half : 0;
  const std::size_t hi = std::min(samples.size(), window.start + window.width + half);
  for (std::size_t i = lo; i < hi; ++i) {
    if (!std::isfinite(samples[i])) {
      echo.status = EchoStatus::non_finite_sample;
      return echo;
    }
  }
  envelope(samples, window.start, window.start + window.width, format, options, scratch);
  const auto peak = std::max_element(scratch.begin(), scratch.end());
  const auto k = static_cast<std::size_t>(peak - scratch.begin());
  echo.amplitude = *peak;
  echo.peak_sample = static_cast<double>(window.start + k);
  if (!(echo.amplitude > options.threshold)) {
    echo.status = EchoStatus::below_threshold;
    return echo;
  }
  if (k == 0 || k + 1 == scratch.size()) {
    echo.status = EchoStatus::peak_at_window_edge;
    return echo;
  }
  // Parabola through (−1, y0), (0, y1), (1, y2): vertex at 0.5·(y0 − y2)/(y0 − 2·y1 + y2).
  const double y0 = scratch[k - 1];
  const double y1 = scratch[k];
  const double y2 = scratch[k + 1];
  const double curvature = y0 - 2.0 * y1 + y2;
  double offset = curvature < 0.0 ? 0.5 * (y0 - y2) / curvature : 0.0;
  offset = std::clamp(offset, -0.5, 0.5);
  echo.peak_sample += offset;
  echo.amplitude = y1 - 0.25 * (y0 - y2) * offset;
  echo.time_of_flight_us = echo.peak_sample / format.sampling_rate_mhz;
  echo.status = EchoStatus::found;
  return echo;
}

Echo detect_echo(std::span<const double> samples, const EchoWindow& window,
                 const ALineFormat& format, const EchoDetectionOptions& options) {
  std::vector<double> scratch;
  return detect_echo(samples, window, format, options, scratch);
}

}  // namespace orthosim::calibration
