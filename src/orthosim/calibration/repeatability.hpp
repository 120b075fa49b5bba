#pragma once
// Repeatability over several calibration sessions (dissertation §3.3): the Table 3-3 analogue
// (each session's calibrated offset, their mean and SD), the Table 3-2 analogue (RMS before and
// after calibration, mean and SD) and the Table 3-1 analogue (the mechanical probe's sphere-fit
// RMS). SD is the sample standard deviation (n − 1), which reproduces the tables' SD rows.
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace orthosim::calibration {

struct SessionSummary {
  std::string name;
  Eigen::Vector3d offset_mm = Eigen::Vector3d::Zero();
  double rms_before_mm = 0.0;
  double rms_after_mm = 0.0;
  std::optional<double> centre_fit_rms_mm;  ///< Table 3-1, sphere-fitting RMS
};

struct MeanSd {
  double mean = 0.0;
  double sd = 0.0;  ///< sample SD; 0 for a single value
};

struct Repeatability {
  std::vector<SessionSummary> sessions;
  Eigen::Vector3d offset_mean_mm = Eigen::Vector3d::Zero();
  Eigen::Vector3d offset_sd_mm = Eigen::Vector3d::Zero();
  MeanSd rms_before_mm;
  MeanSd rms_after_mm;
  std::optional<MeanSd> centre_fit_rms_mm;  ///< when every session has one
};

MeanSd mean_sd(const std::vector<double>& values);

/// Summarises `sessions` (at least one).
Repeatability summarize_sessions(const std::vector<SessionSummary>& sessions);

}  // namespace orthosim::calibration
