#pragma once
// A-mode signal to distance (dissertation §3.2, Fig. 3-4, eq. 3-1).
//
// An A-line is the digitised echo signal of one pulse (8-bit, 50 MHz in the dissertation; both
// configurable), sample 0 at the pulse emission. Echo detection works inside a processing window
// (start, width — the "dynamic processing window" of Fig. 3-4): the envelope of the signal is
// formed (rectify + low-pass, or the magnitude of the analytic signal), its largest value inside
// the window is the candidate echo, which must exceed a threshold (§3.2 "simple threshold
// filter"), and a parabola through the three envelope samples around it gives the sub-sample
// time of flight. A frame without an acceptable echo is rejected with its reason, never used.
#include <cstddef>
#include <span>
#include <string>
#include <vector>

namespace orthosim::calibration {

/// How the samples were digitised.
struct ALineFormat {
  double sampling_rate_mhz = 50.0;  ///< ATS850 card, §3.2
  int bits = 8;                     ///< sample values are integers in [0, 2^bits − 1]
  double baseline = 128.0;          ///< the value of a zero signal (mid-scale for unsigned 8-bit)
};

/// The processing window, in samples: [start, start + width).
struct EchoWindow {
  std::size_t start = 0;
  std::size_t width = 0;
};

enum class Envelope {
  rectify_lowpass,  ///< |x − baseline| smoothed (two one-period boxes), scaled by π/2
  analytic,         ///< |x + i·H(x)| with a windowed FIR Hilbert transformer
};

struct EchoDetectionOptions {
  Envelope envelope = Envelope::analytic;  // unbiased to ≈ 0.05 sample; rectify ≈ 0.2
  /// Echo amplitude (counts above the baseline, i.e. the carrier amplitude the envelope
  /// estimates) that the peak must exceed (§3.2, "pre-defined threshold").
  double threshold = 20.0;
  /// Transducer centre frequency (10 MHz V312-SU, §3.2): sets the low-pass length (one period).
  double carrier_mhz = 10.0;
  /// Half length of the FIR Hilbert transformer (taps = 2·half + 1).
  int hilbert_half_taps = 15;
};

enum class EchoStatus {
  found,
  empty_signal,          ///< the A-line has no samples
  window_out_of_range,   ///< the window is empty or does not fit inside the A-line
  non_finite_sample,     ///< a sample inside the window is NaN or infinite
  below_threshold,       ///< no echo above the threshold inside the window
  peak_at_window_edge,   ///< the maximum sits on the window's border: the echo may lie outside
};

/// "below_threshold", ... — the name used in JSON outputs.
std::string to_string(EchoStatus status);

struct Echo {
  EchoStatus status = EchoStatus::empty_signal;
  double peak_sample = 0.0;  ///< sub-sample index of the envelope peak
  double amplitude = 0.0;    ///< envelope value at the peak (counts above baseline)
  double time_of_flight_us = 0.0;  ///< round-trip time t of eq. 3-1
  bool found() const { return status == EchoStatus::found; }
};

/// The envelope of samples [first, last) of `samples` (values relative to `baseline`), written
/// to `out` (resized to last − first). Samples outside the A-line count as the baseline.
void envelope(std::span<const double> samples, std::size_t first, std::size_t last,
              const ALineFormat& format, const EchoDetectionOptions& options,
              std::vector<double>& out);

/// Finds the echo inside `window` (see the file comment). `scratch` avoids allocation per call.
Echo detect_echo(std::span<const double> samples, const EchoWindow& window,
                 const ALineFormat& format, const EchoDetectionOptions& options,
                 std::vector<double>& scratch);
Echo detect_echo(std::span<const double> samples, const EchoWindow& window,
                 const ALineFormat& format, const EchoDetectionOptions& options = {});

/// eq. 3-1: d = v·t/2, with v in m/s and t in µs, giving mm.
constexpr double time_of_flight_distance_mm(double speed_of_sound_m_per_s,
                                            double time_of_flight_us) {
  return speed_of_sound_m_per_s * time_of_flight_us * 1e-3 / 2.0;
}

/// The inverse of eq. 3-1: the round-trip time (µs) of an echo from `distance_mm`.
constexpr double distance_to_time_of_flight_us(double speed_of_sound_m_per_s, double distance_mm) {
  return 2.0 * distance_mm / (speed_of_sound_m_per_s * 1e-3);
}

}  // namespace orthosim::calibration
