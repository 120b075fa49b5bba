#include "orthosim/calibration/repeatability.hpp"

#include <cmath>

#include "orthosim/core/error.hpp"

namespace orthosim::calibration {

MeanSd mean_sd(const std::vector<double>& values) {
  MeanSd r;
  if (values.empty()) return r;
  for (double v : values) r.mean += v;
  r.mean /= static_cast<double>(values.size());
  if (values.size() > 1) {
    double sum = 0.0;
    for (double v : values) sum += (v - r.mean) * (v - r.mean);
    r.sd = std::sqrt(sum / static_cast<double>(values.size() - 1));
  }
  return r;
}

Repeatability summarize_sessions(const std::vector<SessionSummary>& sessions) {
  if (sessions.empty()) throw InputError("repeatability", "no sessions to summarise");
  Repeatability r;
  r.sessions = sessions;
  for (int k = 0; k < 3; ++k) {
    std::vector<double> column;
    for (const auto& s : sessions) column.push_back(s.offset_mm(k));
    const MeanSd m = mean_sd(column);
    r.offset_mean_mm(k) = m.mean;
    r.offset_sd_mm(k) = m.sd;
  }
  std::vector<double> before, after, fit;
  bool all_fit = true;
  for (const auto& s : sessions) {
    before.push_back(s.rms_before_mm);
    after.push_back(s.rms_after_mm);
    if (s.centre_fit_rms_mm) fit.push_back(*s.centre_fit_rms_mm); else all_fit = false;
  }
  r.rms_before_mm = mean_sd(before);
  r.rms_after_mm = mean_sd(after);
  if (all_fit) r.centre_fit_rms_mm = mean_sd(fit);
  return r;
}

}  // namespace orthosim::calibration
