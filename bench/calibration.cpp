// A-mode probe calibration (issue 7, chapter 3, appendix B): a whole 30-frame session —
// echo detection on every A-line, eq. 3-1, the phantom-centre sphere fit, the LM of appendix B
// and the verification refits — target < 2 ms; and echo-detection throughput in A-lines/s
// (counter "alines_per_s") for both envelopes. Inputs come from the session simulator with the
// defaults of `orthosim simulate us-session` (50 MHz, 8 bit, 3000 samples, 1600-sample window).
#include <benchmark/benchmark.h>

#include "orthosim/calibration/session.hpp"
#include "orthosim/phantom/us_session.hpp"

namespace {
using namespace orthosim;

const calibration::UsSession& session() {
  static const calibration::UsSession s = [] {
    phantom::UsSessionSimulation sim;  // 30 frames + 2 without echo, 0.25 mm, seed 1
    return phantom::simulate_us_session(sim);
  }();
  return s;
}

void BM_CalibrateSession30Frames(benchmark::State& state) {
  const auto& s = session();
  for (auto _ : state) {
    const calibration::SessionCalibration c = calibration::calibrate_session(s);
    // A pointer, not the double: GCC 12 with DoNotOptimize(double&) ("+m,r") corrupts the value.
    benchmark::DoNotOptimize(c.calibration.offset_mm.data());
  }
  const calibration::SessionCalibration c = calibration::calibrate_session(s);
  state.counters["frames"] = static_cast<double>(s.frames.size());
  state.counters["rms_before_mm"] = c.calibration.rms_before_mm;
  state.counters["rms_after_mm"] = c.calibration.rms_after_mm;
}
BENCHMARK(BM_CalibrateSession30Frames)->Unit(benchmark::kMicrosecond);

void BM_LevenbergMarquardtOnly(benchmark::State& state) {
  const auto& s = session();
  const auto frames = calibration::measure_frames(s, s.speed_of_sound_m_per_s);
  const auto obs = calibration::usable_observations(s, frames);
  calibration::UsCalibrationOptions options;
  options.sphere_centre_mm = calibration::calibrate_session(s).centre_mm;
  for (auto _ : state) {
    const auto r = calibration::calibrate_us_probe(obs, options);
    benchmark::DoNotOptimize(r.offset_mm.data());
  }
  state.counters["frames"] = static_cast<double>(obs.size());
}
BENCHMARK(BM_LevenbergMarquardtOnly)->Unit(benchmark::kMicrosecond);

void echo_throughput(benchmark::State& state, calibration::Envelope envelope) {
  const auto& s = session();
  calibration::EchoDetectionOptions options = s.detection;
  options.envelope = envelope;
  std::vector<double> scratch;
  std::size_t i = 0, found = 0;
  for (auto _ : state) {
    const auto& f = s.frames[i++ % s.frames.size()];
    const auto echo = calibration::detect_echo(f.samples, s.window, s.format, options, scratch);
    found += echo.found();
    benchmark::DoNotOptimize(&echo);
  }
  state.counters["alines_per_s"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["window_samples"] = static_cast<double>(s.window.width);
  benchmark::DoNotOptimize(found);
}
void BM_EchoDetectionAnalytic(benchmark::State& state) { echo_throughput(state, calibration::Envelope::analytic); }
void BM_EchoDetectionRectify(benchmark::State& state) { echo_throughput(state, calibration::Envelope::rectify_lowpass); }
BENCHMARK(BM_EchoDetectionAnalytic)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_EchoDetectionRectify)->Unit(benchmark::kMicrosecond);

void BM_SimulateSession(benchmark::State& state) {
  phantom::UsSessionSimulation sim;
  for (auto _ : state) {
    const auto s = phantom::simulate_us_session(sim);
    benchmark::DoNotOptimize(s.frames.data());
  }
}
BENCHMARK(BM_SimulateSession)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
