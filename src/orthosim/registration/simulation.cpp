#include "orthosim/registration/simulation.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "orthosim/core/error.hpp"
#include "orthosim/core/random.hpp"
#include "orthosim/core/transform.hpp"
#include "orthosim/core/units.hpp"
#include "orthosim/geometry/rigid_fit.hpp"
#include "orthosim/registration/pattern.hpp"

namespace orthosim::registration {

double NoiseModel::combined_mm() const {
  return std::sqrt(human_mm * human_mm + segmentation_mm * segmentation_mm + tracking_mm * tracking_mm);
}

namespace {
// A standard deviation: finite and ≥ 0; the error names the field ("NoiseModel::human_mm").
void require_registration_sigma(double value, const char* field) {
  if (!(value >= 0.0) || !std::isfinite(value)) throw InputError(field, "must be finite and ≥ 0");
}
}  // namespace

void NoiseModel::validate() const {
  require_registration_sigma(point_variation_mm, "NoiseModel::point_variation_mm");
  require_registration_sigma(human_mm, "NoiseModel::human_mm");
  require_registration_sigma(segmentation_mm, "NoiseModel::segmentation_mm");
  require_registration_sigma(tracking_mm, "NoiseModel::tracking_mm");
}

void InitialRegistration::validate() const {
  require_registration_sigma(translation_mm, "InitialRegistration::translation_mm");
  require_registration_sigma(rotation_deg, "InitialRegistration::rotation_deg");
  require_registration_sigma(landmark_noise_mm, "InitialRegistration::landmark_noise_mm");
  if (!landmarks.empty()) check_registrable(landmarks, "initial landmarks");
}

void Perturbation::validate() const {
  if (!std::isfinite(delta_mm)) throw InputError("Perturbation::delta_mm", "must be finite");
  if (!std::isfinite(theta_deg)) throw InputError("Perturbation::theta_deg", "must be finite");
}

void SimulationParameters::validate() const {
  noise.validate();
  initial.validate();
  perturbation.validate();
  criteria.validate();
  if (monte_carlo < 1) {
    throw InputError("SimulationParameters::monte_carlo", "must be ≥ 1 (got " + std::to_string(monte_carlo) + ")");
  }
}

namespace {
Eigen::Vector3d gaussian3(std::mt19937_64& rng, double sigma) {
  // Always draw three numbers, even for σ = 0, so that the stream layout (and thus every later
  // draw) does not depend on which noises are switched on.
  const double x = standard_normal(rng), y = standard_normal(rng), z = standard_normal(rng);
  return sigma * Eigen::Vector3d(x, y, z);
}

Eigen::Vector3d centroid(std::span<const Eigen::Vector3d> pts) {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& p : pts) c += p;
  return c / static_cast<double>(pts.size());
}
}  // namespace

std::vector<Eigen::Isometry3d> perturbation_starts(const Perturbation& perturbation,
                                                   const Eigen::Vector3d& centre) {
  const double d = perturbation.delta_mm;
  const double t = deg_to_rad(perturbation.theta_deg);
  // Table 4-1, rows "Original" and "Perturbation 1".."8".
  const double rows[9][3] = {{0, 0, 0},  {-d, -d, t}, {-d, d, t},  {d, -d, t}, {d, d, t},
                             {-d, -d, -t}, {-d, d, -t}, {d, -d, -t}, {d, d, -t}};
  std::vector<Eigen::Isometry3d> starts;
  starts.reserve(9);
  for (const auto& r : rows) {
    Eigen::Isometry3d s = rotation_about_axis(Eigen::Vector3d::UnitZ(), r[2], centre);
    s.pretranslate(Eigen::Vector3d(r[0], r[1], 0.0));
    starts.push_back(s);
  }
  return starts;
}

std::vector<Eigen::Vector3d> digitise(const spatial::PointMeshQuery& surface,
                                      std::span<const Eigen::Vector3d> pattern, const NoiseModel& noise,
                                      std::mt19937_64& rng) {
  std::vector<Eigen::Vector3d> out;
  out.reserve(pattern.size());
  const double combined = noise.combined_mm();
  for (const auto& p : pattern) {
    const Eigen::Vector3d varied = p + gaussian3(rng, noise.point_variation_mm);
    const Eigen::Vector3d on_surface = surface.closest_point(varied).point;
    out.push_back(on_surface + gaussian3(rng, combined));
  }
  return out;
}

PerturbedIcpResult icp_with_perturbations(const spatial::PointMeshQuery& surface,
                                          std::span<const Eigen::Vector3d> points,
                                          const Eigen::Isometry3d& initial,
                                          const Perturbation& perturbation, const IcpCriteria& criteria,
                                          IcpWorkspace& workspace) {
  const Eigen::Vector3d start_centre = initial * centroid(points);
  const std::vector<Eigen::Isometry3d> starts = perturbation_starts(perturbation, start_centre);
  PerturbedIcpResult out;
  out.best.rms = std::numeric_limits<double>::infinity();
  for (std::size_t k = 0; k < starts.size(); ++k) {
    const IcpResult r = icp(surface, points, starts[k] * initial, criteria, workspace);
    out.total_iterations += r.iterations;
    out.total_correspondence_passes += r.correspondence_passes;
    if (r.rms < out.best.rms) {
      out.best = r;
      out.best_start = static_cast<int>(k);
    }
  }
  return out;
}

RegistrationTrial simulate_trial(const spatial::PointMeshQuery& surface,
                                 std::span<const Eigen::Vector3d> pattern,
                                 std::span<const Eigen::Vector3d> targets,
                                 const SimulationParameters& parameters, std::uint64_t iteration,
                                 IcpWorkspace& workspace) {
  std::mt19937_64 rng = make_stream_rng(parameters.seed, iteration);
  // The closest-point answers do not depend on the caches' state, to the last bit (ties go to
  // the lower slot on every path); starting every iteration from empty caches also keeps its
  // work (not only its numbers) independent of which iterations a thread ran before.
  for (auto& c : workspace.neighbourhoods) c.clear();
  // b) Point digitisation. The gold standard is the identity, so the digitised points are
  // "camera" points that the identity maps onto the model.
  const std::vector<Eigen::Vector3d> points = digitise(surface, pattern, parameters.noise, rng);
  const Eigen::Vector3d centre = centroid(points);

  // c) Initial registration (model_from_camera estimate).
  Eigen::Isometry3d initial = Eigen::Isometry3d::Identity();
  const InitialRegistration& init = parameters.initial;
  if (!init.landmarks.empty()) {
    std::vector<Eigen::Vector3d> digitised;
    for (const auto& l : init.landmarks) digitised.push_back(l + gaussian3(rng, init.landmark_noise_mm));
    initial = geometry::fit_rigid(digitised, init.landmarks, {}, "initial landmarks").target_from_source;
  } else {
    const Eigen::Vector3d t = gaussian3(rng, init.translation_mm);
    const Eigen::Vector3d r = gaussian3(rng, deg_to_rad(init.rotation_deg));
    initial.linear() = euler_xyz_to_matrix(r);
    initial.translation() = centre - initial.linear() * centre + t;
  }

  // d) ICP from the original start and the eight perturbations; keep the lowest RMS.
  const PerturbedIcpResult r =
      icp_with_perturbations(surface, points, initial, parameters.perturbation, parameters.criteria, workspace);
  RegistrationTrial trial;
  trial.transformation = r.best.transformation;
  trial.rms = r.best.rms;
  trial.best_start = r.best_start;
  trial.icp_iterations = r.total_iterations;
  trial.correspondence_passes = r.total_correspondence_passes;
  trial.converged = r.best.converged;
  // Errors against the identity gold standard.
  trial.translation_error_mm = trial.transformation.translation();
  const Eigen::Vector3d e = matrix_to_euler_xyz(trial.transformation.linear());
  trial.rotation_error_deg = Eigen::Vector3d(rad_to_deg(e.x()), rad_to_deg(e.y()), rad_to_deg(e.z()));
  trial.tre_mm.reserve(targets.size());
  for (const auto& t : targets) trial.tre_mm.push_back((trial.transformation * t - t).norm());
  return trial;
}

namespace {
double sample_sd(const std::vector<double>& v) {
  if (v.size() < 2) return 0.0;
  double m = 0;
  for (double x : v) m += x;
  m /= static_cast<double>(v.size());
  double s = 0;
  for (double x : v) s += (x - m) * (x - m);
  return std::sqrt(s / static_cast<double>(v.size() - 1));
}

Consistency consistency(const std::vector<RegistrationTrial>& trials, bool rotation) {
  Consistency c;
  double variance_sum = 0;
  for (int k = 0; k < 3; ++k) {
    std::vector<double> v;
    for (const auto& t : trials) v.push_back(rotation ? t.rotation_error_deg[k] : t.translation_error_mm[k]);
    const double sd = sample_sd(v);
    c.axis_2sd[k] = 2.0 * sd;
    variance_sum += sd * sd;
  }
  c.all_2sd = 2.0 * std::sqrt(variance_sum / 3.0);
  return c;
}

// Mean, 95th percentile (linear interpolation between order statistics) and maximum.
Distribution distribution_of(std::vector<double> values) {
  Distribution d;
  if (values.empty()) return d;
  std::sort(values.begin(), values.end());
  double sum = 0;
  for (double x : values) sum += x;
  d.mean = sum / static_cast<double>(values.size());
  const double pos = 0.95 * static_cast<double>(values.size() - 1);
  const std::size_t lo = static_cast<std::size_t>(std::floor(pos));
  const std::size_t hi = std::min(lo + 1, values.size() - 1);
  d.p95 = values[lo] + (pos - static_cast<double>(lo)) * (values[hi] - values[lo]);
  d.max = values.back();
  return d;
}
}  // namespace

SimulationSummary summarise(std::vector<RegistrationTrial> trials) {
  SimulationSummary s;
  const double n = static_cast<double>(trials.size());
  std::vector<double> rms, tre;
  for (const auto& t : trials) {
    rms.push_back(t.rms);
    s.accuracy_rms_mm += t.rms / n;
    s.mean_icp_iterations += t.icp_iterations / n;
    s.mean_correspondence_passes += t.correspondence_passes / n;
    s.converged += t.converged ? 1 : 0;
    if (t.best_start >= 0 && t.best_start < 9) s.best_start_counts[static_cast<std::size_t>(t.best_start)]++;
    tre.insert(tre.end(), t.tre_mm.begin(), t.tre_mm.end());
  }
  s.rms_sd_mm = sample_sd(rms);
  s.translation_mm = consistency(trials, false);
  s.rotation_deg = consistency(trials, true);
  s.tre_mm = distribution_of(std::move(tre));
  const std::size_t targets = trials.empty() ? 0 : trials.front().tre_mm.size();
  for (std::size_t k = 0; k < targets; ++k) {
    std::vector<double> v;
    v.reserve(trials.size());
    for (const auto& t : trials) {
      if (k < t.tre_mm.size()) v.push_back(t.tre_mm[k]);
    }
    s.tre_by_target_mm.push_back(distribution_of(std::move(v)));
  }
  s.trials = std::move(trials);
  return s;
}

SimulationSummary run_simulation(const spatial::PointMeshQuery& surface,
                                 std::span<const Eigen::Vector3d> pattern,
                                 std::span<const Eigen::Vector3d> targets,
                                 const SimulationParameters& p, const std::string& pattern_source) {
  check_registrable(pattern, pattern_source);
  p.validate();

  // Make the candidate grid's frame (if ICP uses it) before the loop rather than inside it;
  // the cells' lists fill in as the iterations visit them.
  if (p.criteria.candidate_grid) surface.prepare_grid();
  std::vector<RegistrationTrial> trials(static_cast<std::size_t>(p.monte_carlo));
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, trials.size()),
                    [&](const tbb::blocked_range<std::size_t>& range) {
                      IcpWorkspace ws;
                      for (std::size_t i = range.begin(); i != range.end(); ++i) {
                        trials[i] = simulate_trial(surface, pattern, targets, p, i, ws);
                      }
                    });
  return summarise(std::move(trials));
}

}  // namespace orthosim::registration
