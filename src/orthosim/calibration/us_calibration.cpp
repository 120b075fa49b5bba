#include "orthosim/calibration/us_calibration.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include <Eigen/Dense>

#include "orthosim/calibration/probe_model.hpp"
#include "orthosim/core/error.hpp"

namespace orthosim::calibration {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Layout of the unknowns: t (3), then C (3) if estimated, then s (1) if estimated.
struct Layout {
  bool centre = false;
  bool scale = false;
  int size() const { return 3 + (centre ? 3 : 0) + (scale ? 1 : 0); }
  int centre_at() const { return 3; }
  int scale_at() const { return centre ? 6 : 3; }
};

struct Model {
  const std::vector<UsObservation>& obs;
  Layout layout;
  Eigen::Vector3d fixed_centre;
  double radius;

  Eigen::Vector3d offset(const Eigen::VectorXd& x) const { return x.head<3>(); }
  Eigen::Vector3d centre(const Eigen::VectorXd& x) const {
    return layout.centre ? Eigen::Vector3d(x.segment<3>(layout.centre_at())) : fixed_centre;
  }
  double scale(const Eigen::VectorXd& x) const { return layout.scale ? x(layout.scale_at()) : 1.0; }

  // Errors E_i = R − D_i (eq. 3-6) and, when `jacobian` is given, J_ij = ∂D_i/∂x_j.
  void evaluate(const Eigen::VectorXd& x, Eigen::VectorXd& errors, Eigen::MatrixXd* jacobian) const {
    const auto n = static_cast<Eigen::Index>(obs.size());
    errors.resize(n);
    if (jacobian) jacobian->resize(n, layout.size());
    const Eigen::Vector3d t = offset(x);
    const Eigen::Vector3d c = centre(x);
    const double s = scale(x);
    for (Eigen::Index i = 0; i < n; ++i) {
      const UsObservation& o = obs[static_cast<std::size_t>(i)];
      const Eigen::Vector3d p = us_surface_point(o.camera_from_marker, t, s * o.distance_mm);
      const Eigen::Vector3d v = p - c;
      const double d = v.norm();
      errors(i) = radius - d;
      if (!jacobian) continue;
      // ∂D/∂P = u = v/|v| (zero at the centre, where D has no derivative).
      const Eigen::Vector3d u = d > 0.0 ? Eigen::Vector3d(v / d) : Eigen::Vector3d::Zero();
      const Eigen::Matrix3d& rot = o.camera_from_marker.linear();
      // P = R·(t + s·d·ẑ) + o:  ∂D/∂t = Rᵀu,  ∂D/∂C = −u,  ∂D/∂s = d·u·(R ẑ).
      jacobian->row(i).head<3>() = (rot.transpose() * u).transpose();
      if (layout.centre) jacobian->row(i).segment<3>(layout.centre_at()) = -u.transpose();
      if (layout.scale) {
        (*jacobian)(i, layout.scale_at()) = o.distance_mm * u.dot(rot * beam_axis_marker());
      }
    }
  }
};

std::string format_vector(const Eigen::VectorXd& v) {
  std::ostringstream s;
  s.precision(3);
  s << "(";
  for (Eigen::Index i = 0; i < v.size(); ++i) s << (i ? ", " : "") << v(i);
  s << ")";
  return s.str();
}

}  // namespace

std::vector<double> us_errors(const std::vector<UsObservation>& observations,
                              const Eigen::Vector3d& offset_mm, const Eigen::Vector3d& centre_mm,
                              double radius_mm, double speed_scale) {
  std::vector<double> errors;
  errors.reserve(observations.size());
  for (const auto& o : observations) {
    errors.push_back(sphere_error(
        us_surface_point(o.camera_from_marker, offset_mm, speed_scale * o.distance_mm), centre_mm,
        radius_mm));
  }
  return errors;
}

double us_rms(const std::vector<UsObservation>& observations, const Eigen::Vector3d& offset_mm,
              const Eigen::Vector3d& centre_mm, double radius_mm, double speed_scale) {
  if (observations.empty()) return 0.0;
  double sum = 0.0;
  for (double e : us_errors(observations, offset_mm, centre_mm, radius_mm, speed_scale)) sum += e * e;
  return std::sqrt(sum / static_cast<double>(observations.size()));
}

UsCalibrationResult calibrate_us_probe(const std::vector<UsObservation>& observations,
                                       const UsCalibrationOptions& options) {
  const Layout layout{options.estimate_centre, options.estimate_speed_scale};
  const auto p = layout.size();
  const std::size_t needed =
      std::max(options.min_observations, static_cast<std::size_t>(p) + 1);
  if (observations.size() < needed) {
    throw InputError(options.source, "calibration needs at least " + std::to_string(needed) +
                                         " usable frames, got " +
                                         std::to_string(observations.size()));
  }
  if (!(options.sphere_radius_mm > 0.0) || !std::isfinite(options.sphere_radius_mm)) {
    throw InputError(options.source, "sphere radius must be positive and finite");
  }
  if (!options.initial_offset_mm.allFinite() || !options.sphere_centre_mm.allFinite()) {
    throw InputError(options.source, "initial offset and sphere centre must be finite");
  }
  for (std::size_t i = 0; i < observations.size(); ++i) {
    if (!observations[i].camera_from_marker.matrix().allFinite() ||
        !std::isfinite(observations[i].distance_mm)) {
      throw InputError(options.source, "frame " + std::to_string(i) + " is not finite");
    }
  }

  const Model model{observations, layout, options.sphere_centre_mm, options.sphere_radius_mm};
  Eigen::VectorXd x(p);
  x.head<3>() = options.initial_offset_mm;
  if (layout.centre) x.segment<3>(layout.centre_at()) = options.sphere_centre_mm;
  if (layout.scale) x(layout.scale_at()) = 1.0;

  UsCalibrationResult result;
  result.parameter_names = {"tx", "ty", "tz"};
  if (layout.centre) result.parameter_names.insert(result.parameter_names.end(), {"cx", "cy", "cz"});
  if (layout.scale) result.parameter_names.push_back("speed_scale");

  Eigen::VectorXd errors;
  Eigen::MatrixXd jacobian;
  model.evaluate(x, errors, &jacobian);
  const double n = static_cast<double>(observations.size());
  result.errors_before_mm.assign(errors.data(), errors.data() + errors.size());
  result.total_error_before = errors.norm();  // appendix B step 9: E_0 = (Σ ε_i²)^½
  result.rms_before_mm = result.total_error_before / std::sqrt(n);

  double total = result.total_error_before;
  double lambda = options.initial_lambda;
  Eigen::VectorXd trial_errors;
  const Eigen::MatrixXd identity = Eigen::MatrixXd::Identity(p, p);
  result.stop_reason = "iteration limit";
  for (int it = 0; it < options.max_iterations; ++it) {
    ++result.iterations;
    // Step 12: (JᵀJ + λI)·δ = Jᵀ·E.
    const Eigen::MatrixXd jtj = jacobian.transpose() * jacobian;
    const Eigen::VectorXd delta = (jtj + lambda * identity).ldlt().solve(jacobian.transpose() * errors);
    if (!delta.allFinite()) {
      result.stop_reason = "non-finite step";
      break;
    }
    // Steps 13 to 15: the new offset and its total error E_N.
    const Eigen::VectorXd trial = x + delta;
    model.evaluate(trial, trial_errors, nullptr);
    const double trial_total = trial_errors.norm();
    const bool accepted = trial_total < total;
    if (options.record_trace) result.trace.push_back({lambda, delta, total, trial_total, accepted});
    const double step = delta.norm();
    if (accepted) {
      // Step 16: keep the step, λ ÷ 10, E_0 ← E_N.
      const double reduction = total - trial_total;
      const double previous = total;
      x = trial;
      total = trial_total;
      lambda /= 10.0;
      ++result.accepted_steps;
      model.evaluate(x, errors, &jacobian);
      if (step <= options.step_tolerance) {
        result.converged = true;
        result.stop_reason = "step below tolerance";
        break;
      }
      if (reduction <= options.error_tolerance * previous) {
        result.converged = true;
        result.stop_reason = "error change below tolerance";
        break;
      }
    } else {
      // Else branch of step 16: λ × 10, offset unchanged.
      lambda *= 10.0;
      if (step <= options.step_tolerance) {
        result.converged = true;
        result.stop_reason = "step below tolerance";
        break;
      }
      if (lambda > 1e20) {  // even a vanishing gradient step does not lower E: a minimum
        result.converged = true;
        result.stop_reason = "no further decrease";
        break;
      }
    }
  }

  result.offset_mm = model.offset(x);
  result.centre_mm = model.centre(x);
  result.speed_scale = model.scale(x);
  result.errors_after_mm.assign(errors.data(), errors.data() + errors.size());
  result.total_error_after = total;
  result.rms_after_mm = total / std::sqrt(n);

  // Conditioning: singular values of J with unit-norm columns (units drop out).
  Eigen::VectorXd norms = jacobian.colwise().norm().transpose();
  Eigen::MatrixXd scaled = jacobian;
  for (int j = 0; j < p; ++j) {
    if (norms(j) > 0.0) scaled.col(j) /= norms(j);
  }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(scaled, Eigen::ComputeThinV);
  const Eigen::VectorXd sv = svd.singularValues();
  result.condition_number = sv(p - 1) > 0.0 ? sv(0) / sv(p - 1) : std::numeric_limits<double>::infinity();
  result.weakest_direction = svd.matrixV().col(p - 1);

  // Covariance σ̂²·(JᵀJ)⁻¹ through the SVD of the scaled J (a singular direction gives NaN).
  const double dof = n - p;
  const double sigma2 = dof > 0 ? total * total / dof : kNaN;
  result.covariance = Eigen::MatrixXd::Constant(p, p, kNaN);
  if (sv(p - 1) > 1e-12 * sv(0) && (norms.array() > 0.0).all()) {
    const Eigen::MatrixXd v = svd.matrixV();
    const Eigen::VectorXd inv2 = sv.array().square().inverse();
    Eigen::MatrixXd cov_scaled = v * inv2.asDiagonal() * v.transpose();
    result.covariance = sigma2 * norms.asDiagonal().inverse() * cov_scaled * norms.asDiagonal().inverse();
  }
  const Eigen::VectorXd se = result.covariance.diagonal().cwiseSqrt();
  result.offset_std_mm = se.head<3>();
  if (layout.centre) result.centre_std_mm = Eigen::Vector3d(se.segment<3>(layout.centre_at()));
  if (layout.scale) result.speed_scale_std = se(layout.scale_at());

  if (!(result.condition_number <= options.condition_warning)) {
    std::ostringstream w;
    w.precision(3);
    w << "poorly constraining poses: condition number " << result.condition_number
      << " of the normalised Jacobian exceeds " << options.condition_warning
      << "; the weakest direction over (" ;
    for (std::size_t k = 0; k < result.parameter_names.size(); ++k) {
      w << (k ? ", " : "") << result.parameter_names[k];
    }
    w << ") is " << format_vector(result.weakest_direction)
      << " (vary the probe orientations and the beam's incidence on the sphere)";
    result.warnings.push_back(w.str());
  }
  if (!result.converged) {
    result.warnings.push_back("Levenberg-Marquardt stopped without converging: " + result.stop_reason);
  }
  return result;
}

}  // namespace orthosim::calibration
