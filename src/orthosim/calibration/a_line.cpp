#include "orthosim/calibration/a_line.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace orthosim::calibration {
namespace {

// Low-pass of the rectified signal: a box of one carrier period applied twice (a triangle two
// periods long). Rectifying a carrier of amplitude A leaves a mean of 2A/π plus ripple at 2·f0
// and its harmonics; a one-period box has zeros at every multiple of f0, and applying it twice
// makes them double zeros, which also suppresses the ripple of a short (Gaussian-enveloped) echo,
// whose spectrum spreads around 2·f0. The π/2 factor makes the envelope estimate A itself, the
// quantity the analytic envelope gives, so one threshold serves both. An even period length uses
// L + 1 taps with half-weight ends (the mean of two boxes one sample apart: still centred, still
// zero at multiples of f0). The kernel is symmetric, so the envelope has no delay.
std::vector<double> lowpass_kernel(const ALineFormat& format, const EchoDetectionOptions& options) {
  const double period = format.sampling_rate_mhz / options.carrier_mhz;
  const int length = std::max(1, static_cast<int>(std::lround(period)));
  std::vector<double> box;
  if (length % 2 == 1) {
    box.assign(static_cast<std::size_t>(length), 1.0 / length);
  } else {
    box.assign(static_cast<std::size_t>(length) + 1, 1.0 / length);
    box.front() = box.back() = 0.5 / length;
  }
  std::vector<double> kernel(2 * box.size() - 1, 0.0);
  for (std::size_t i = 0; i < box.size(); ++i) {
    for (std::size_t j = 0; j < box.size(); ++j) kernel[i + j] += box[i] * box[j] * std::numbers::pi / 2.0;
  }
  return kernel;  // odd length, centred
}

int kernel_half_length(const ALineFormat& format, const EchoDetectionOptions& options) {
  return options.envelope == Envelope::rectify_lowpass
             ? static_cast<int>(lowpass_kernel(format, options).size() / 2)
             : std::max(1, options.hilbert_half_taps) +
                   (std::max(1, static_cast<int>(std::lround(format.sampling_rate_mhz / options.carrier_mhz))) | 1) / 2;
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
  // The signal relative to the baseline over the window plus the filters' support (zero outside
  // the A-line), so that the loops below index without bounds tests.
  const auto support = static_cast<std::ptrdiff_t>(kernel_half_length(format, options));
  thread_local std::vector<double> pad;
  pad.resize(out.size() + 2 * static_cast<std::size_t>(support));
  const auto origin = static_cast<std::ptrdiff_t>(first) - support;
  for (std::size_t j = 0; j < pad.size(); ++j) pad[j] = centred(samples, origin + static_cast<std::ptrdiff_t>(j), baseline);

  if (options.envelope == Envelope::rectify_lowpass) {
    const std::vector<double> kernel = lowpass_kernel(format, options);
    for (double& v : pad) v = std::abs(v);
    for (std::size_t j = 0; j < out.size(); ++j) {
      const double* x = pad.data() + j;  // x[support] is sample first + j
      double sum = 0.0;
      for (std::size_t m = 0; m < kernel.size(); ++m) sum += kernel[m] * x[m];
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
  // The magnitude is then averaged over one carrier period (a symmetric box, no delay): the
  // FIR Hilbert transformer passes broadband noise with the wrong phase, and near the top of an
  // echo that jitter, not the echo, would pick the maximum.
  const int box = std::max(1, static_cast<int>(std::lround(format.sampling_rate_mhz / options.carrier_mhz)) | 1);
  const std::ptrdiff_t bh = box / 2;
  thread_local std::vector<double> raw;
  raw.resize(out.size() + 2 * static_cast<std::size_t>(bh));
  for (std::size_t j = 0; j < raw.size(); ++j) {
    // raw[j] is sample first − bh + j, i.e. pad index j + support − bh (≥ half).
    const double* x = pad.data() + j + static_cast<std::size_t>(support - bh);
    double h = 0.0;
    for (int n = 1; n <= half; n += 2) h += kernel[static_cast<std::size_t>(n)] * (x[-n] - x[n]);
    raw[j] = std::sqrt(x[0] * x[0] + h * h);
  }
  double sum = 0.0;
  for (std::ptrdiff_t m = 0; m < box; ++m) sum += raw[static_cast<std::size_t>(m)];
  for (std::size_t j = 0; j < out.size(); ++j) {
    out[j] = sum / box;  // running sum of raw[j .. j + box)
    if (j + 1 < out.size()) sum += raw[j + static_cast<std::size_t>(box)] - raw[j];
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
  // Sub-sample peak: a least-squares parabola y = a + b·j + c·j² through the envelope samples
  // j = −m..m around the maximum, vertex at −b/(2c). m is half a carrier period (at least 1, the
  // classic three-point parabola): near its top an echo's envelope is flat over a period, so
  // three samples alone would follow the noise rather than the echo.
  const int period = std::max(1, static_cast<int>(std::lround(format.sampling_rate_mhz / options.carrier_mhz)));
  int m = std::max(1, period / 2);
  m = std::min<int>({m, static_cast<int>(k), static_cast<int>(scratch.size() - 1 - k)});
  double sjy = 0.0, sj2 = 0.0, sj4 = 0.0, sy = 0.0, sj2y = 0.0;
  for (int j = -m; j <= m; ++j) {
    const double y = scratch[static_cast<std::size_t>(static_cast<int>(k) + j)];
    sy += y;
    sjy += j * y;
    sj2y += j * j * y;
    sj2 += j * j;
    sj4 += j * j * j * j;
  }
  const double count = 2.0 * m + 1.0;
  const double b = sjy / sj2;
  const double c = (sj2y - sj2 * sy / count) / (sj4 - sj2 * sj2 / count);
  const double a = (sy - c * sj2) / count;
  double offset = c < 0.0 ? -b / (2.0 * c) : 0.0;
  offset = std::clamp(offset, -0.5, 0.5);
  echo.peak_sample += offset;
  echo.amplitude = c < 0.0 ? a + b * offset + c * offset * offset : scratch[k];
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
