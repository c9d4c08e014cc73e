#include "sim/inverse.hpp"

#include <Eigen/Cholesky>
#include <Eigen/QR>
#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>

#include "layouts/errors.hpp"
#include "layouts/layouts.hpp"

namespace cavsim {

namespace {

Eigen::VectorXd inverse_variance(const Eigen::VectorXd& volumes, const VolumeNoise& noise) {
  const Eigen::ArrayXd sigma = noise.relative * volumes.array().abs() + noise.floor_uL;
  return sigma.square().inverse().matrix();
}

// 99.9 % quantile of χ² with k >= 1 degrees of freedom, tabulated once for the usual k.
double chi2_limit(int k) {
  constexpr int kTabulated = 64;
  static const std::array<double, kTabulated + 1> table = [] {
    std::array<double, kTabulated + 1> limits{};
    for (int dof = 1; dof <= kTabulated; ++dof) limits[dof] = chi_square_quantile(0.999, dof);
    return limits;
  }();
  const int dof = std::max(k, 1);
  return dof <= kTabulated ? table[dof] : chi_square_quantile(0.999, dof);
}

double weighted_best_force(const Eigen::VectorXd& s, const Eigen::VectorXd& v, const Eigen::VectorXd& w) {
  const double den = (s.array().square() * w.array()).sum();
  return den > 0 ? std::max(0.0, (s.array() * v.array() * w.array()).sum() / den) : 0.0;
}

// The force >= 0 that best explains v at a point of a table: closed form for a linear table;
// for a load-dependent one, Gauss–Newton on F with dV/dF = r + F·dr/dF from that start. The
// response is piecewise linear in F between the table's levels, so a whole step can jump
// across a level and back: steps are halved until the misfit does not grow.
// total: fit the summed volume change instead (paper Eq. 5: v, r and w of one summed reading).
double best_force_at(const ResponseTable& table, const Vec2& at, const Eigen::VectorXd& readings, const Eigen::VectorXd& weights, bool total) {
  const Eigen::VectorXd v = total ? Eigen::VectorXd::Constant(1, readings.sum()) : readings;
  const Eigen::VectorXd w = total ? Eigen::VectorXd::Ones(1) : weights;
  const auto response = [&](double f) {
    InterpolatedResponse r = interpolate(table, at, f);
    if (total) r.value = Eigen::VectorXd::Constant(1, r.value.sum()), r.d_dF = Eigen::VectorXd::Constant(1, r.d_dF.sum());
    return r;
  };
  double force = weighted_best_force(response(0).value, v, w);
  if (!table.load_dependent()) return force;
  const auto misfit = [&](double f) { return ((v - f * response(f).value).array().square() * w.array()).sum(); };
  constexpr int kUpdates = 100;
  double current = misfit(force);  // at `force`: carried from the accepted trial
  for (int it = 0; it < kUpdates && force > 0; ++it) {
    const InterpolatedResponse r = response(force);
    const Eigen::VectorXd slope = r.value + force * r.d_dF;
    const double curvature = (slope.array().square() * w.array()).sum();
    if (!(curvature > 0)) return force;
    double step = (slope.array() * (v - force * r.value).array() * w.array()).sum() / curvature;
    double trial = misfit(std::max(0.0, force + step));
    int cuts = 0;
    while (trial > current && ++cuts <= 40) step *= 0.5, trial = misfit(std::max(0.0, force + step));
    if (cuts > 40) return force;  // no descent left: a minimum to round-off
    const double next = std::max(0.0, force + step);
    const bool settled = std::abs(next - force) <= 1e-12 * std::max(1.0, force);
    force = next, current = trial;
    if (settled) return force;
  }
  if (force == 0) return force;
  throw NumericalError("force at a point: Gauss-Newton on the load-dependent response did not settle in " + std::to_string(kUpdates) + " updates");
}

Inversion finish(const Vec2& at, double force, const Eigen::VectorXd& response, const Eigen::VectorXd& v, const Eigen::VectorXd& w, int unknowns) {
  Inversion out;
  out.at_mm = at;
  out.force_N = force;
  out.predicted_uL = force * response;
  const Eigen::VectorXd r = v - out.predicted_uL;
  out.residual_uL = r.norm();
  out.chi2 = (r.array().square() * w.array()).sum();
  out.degrees_of_freedom = static_cast<int>(v.size()) - unknowns;
  if (out.degrees_of_freedom > 0) out.consistent = out.chi2 <= chi2_limit(out.degrees_of_freedom);
  return out;
}

// The Cramér–Rao bound of the force alone (the point known): 1/sqrt of the Fisher
// information Σ (dV_i/dF / σ_i)², σ from the predicted volumes.
ErrorBound force_only_bound(const Eigen::VectorXd& slope_uL_per_N, const Eigen::VectorXd& predicted_uL, const VolumeNoise& noise) {
  const double information = (slope_uL_per_N.array().square() * inverse_variance(predicted_uL, noise).array()).sum();
  ErrorBound bound;
  if (information > 0 && std::isfinite(information)) bound.identifiable = true, bound.force_N = 1 / std::sqrt(information);
  return bound;
}

}  // namespace

Eigen::VectorXd nonnegative_least_squares(const Eigen::MatrixXd& a, const Eigen::VectorXd& b) {
  const int n = static_cast<int>(a.cols());
  Eigen::VectorXd x = Eigen::VectorXd::Zero(n);
  std::vector<bool> passive(n, false);
  const double tolerance = 1e-12 * std::max(1.0, (a.transpose() * b).cwiseAbs().maxCoeff());
  const auto solve_passive = [&](Eigen::VectorXd& z) {
    std::vector<int> p;
    for (int j = 0; j < n; ++j)
      if (passive[j]) p.push_back(j);
    Eigen::MatrixXd ap(a.rows(), p.size());
    for (size_t k = 0; k < p.size(); ++k) ap.col(k) = a.col(p[k]);
    const Eigen::VectorXd zp = ap.colPivHouseholderQr().solve(b);
    z = Eigen::VectorXd::Zero(n);
    for (size_t k = 0; k < p.size(); ++k) z[p[k]] = zp[k];
  };
  // A column whose least-squares coefficient comes out <= 0 the moment it enters (round-off
  // in nearly collinear columns) would leave at once and enter again without end: it is
  // kept out from then on (Lawson and Hanson's guard).
  std::vector<bool> refused(n, false);
  for (int outer = 0; outer < 3 * n + 10; ++outer) {
    const Eigen::VectorXd gradient = a.transpose() * (b - a * x);
    int enter = -1;
    for (int j = 0; j < n; ++j)
      if (!passive[j] && !refused[j] && gradient[j] > tolerance && (enter < 0 || gradient[j] > gradient[enter])) enter = j;
    if (enter < 0) return x;
    passive[enter] = true;
    {
      Eigen::VectorXd z;
      solve_passive(z);
      if (!(z[enter] > 0)) {
        passive[enter] = false, refused[enter] = true;
        continue;
      }
    }
    for (int inner = 0; inner < 3 * n + 10; ++inner) {
      Eigen::VectorXd z;
      solve_passive(z);
      bool feasible = true;
      for (int j = 0; j < n; ++j) feasible = feasible && (!passive[j] || z[j] > 0);
      if (feasible) {
        x = z;
        break;
      }
      // Step from x towards z until the first passive variable reaches zero.
      double alpha = 1;
      for (int j = 0; j < n; ++j)
        if (passive[j] && z[j] <= 0) alpha = std::min(alpha, x[j] / (x[j] - z[j]));
      x += alpha * (z - x);
      for (int j = 0; j < n; ++j)
        if (passive[j] && x[j] <= 1e-15 * std::max(1.0, x.cwiseAbs().maxCoeff())) passive[j] = false, x[j] = 0;
    }
  }
  throw NumericalError("non-negative least squares: the active set did not settle in " + std::to_string(3 * n + 10) + " passes");
}

Inversion force_at(const ResponseTable& table, const Vec2& at, const Eigen::VectorXd& v, const VolumeNoise& noise, ForceFit fit) {
  const Eigen::VectorXd w = inverse_variance(v, noise);
  const double force = best_force_at(table, at, v, w, fit == ForceFit::total);
  const InterpolatedResponse r = interpolate(table, at, force);
  Inversion out = finish(at, force, r.value, v, w, 1);
  out.bound = force_only_bound(r.value + force * r.d_dF, out.predicted_uL, noise);
  return out;
}

Inversion score_estimate(const ResponseTable& table, const Vec2& at, double force, const Eigen::VectorXd& v, const VolumeNoise& noise, int unknowns) {
  return finish(at, force, interpolate(table, at, force).value, v, inverse_variance(v, noise), unknowns);
}

Inversion force_at_nonlinear(PressPath& path, const Vec2& at, const Eigen::VectorXd& v, const VolumeNoise& noise, double start_force, IndentResult* press,
                             int unknowns) {
  if (!(start_force > 0) || !std::isfinite(start_force)) throw NumericalError("nonlinear inversion: the start force must be positive and finite");
  const Eigen::VectorXd w = inverse_variance(v, noise);
  double force = start_force;
  for (int iteration = 1; iteration <= 30; ++iteration) {
    IndentResult state = path.press_to({IndentControl::Kind::force, force});
    const Eigen::VectorXd predicted = Eigen::Map<const Eigen::VectorXd>(state.volume_change_uL.data(), v.size());
    const Eigen::VectorXd rate = path.volume_rate_uL_per_N();
    const double curvature = (rate.array().square() * w.array()).sum();
    if (!(curvature > 0)) throw NumericalError("nonlinear inversion: no cavity responds to the force at the point");
    const double step = (rate.array() * (v - predicted).array() * w.array()).sum() / curvature;
    if (std::abs(step) <= 1e-6 * force) {
      Inversion out = finish(at, force, predicted / force, v, w, unknowns);
      out.iterations = iteration;
      out.bound = force_only_bound(rate, predicted, noise);
      if (press) *press = std::move(state);
      return out;
    }
    // The force stays positive: a step past zero is cut to a tenth of the current force.
    force = std::max(0.1 * force, force + step);
  }
  throw NumericalError("nonlinear inversion: the force did not settle in 30 updates (last " + std::to_string(force) + " N)");
}

ContactForces forces_at(const ResponseTable& table, const std::vector<Vec2>& at, const Eigen::VectorXd& v, const VolumeNoise& noise) {
  const Eigen::VectorXd w = inverse_variance(v, noise), root_w = w.cwiseSqrt();
  Eigen::MatrixXd s(v.size(), at.size());
  for (size_t k = 0; k < at.size(); ++k) s.col(k) = interpolate(table, at[k]).value;
  ContactForces out;
  out.force_N = nonnegative_least_squares(root_w.asDiagonal() * s, root_w.cwiseProduct(v));
  out.predicted_uL = s * out.force_N;
  const Eigen::VectorXd r = v - out.predicted_uL;
  out.residual_uL = r.norm();
  out.chi2 = (r.array().square() * w.array()).sum();
  out.degrees_of_freedom = static_cast<int>(v.size()) - static_cast<int>(at.size());
  if (out.degrees_of_freedom > 0) out.consistent = out.chi2 <= chi2_limit(out.degrees_of_freedom);
  return out;
}

Inversion locate(const ResponseTable& table, const Layout& layout, const Eigen::VectorXd& v, const VolumeNoise& noise) {
  const Eigen::VectorXd w = inverse_variance(v, noise);
  const auto misfit = [&](const Eigen::VectorXd& s, double f) { return ((v - f * s).array().square() * w.array()).sum(); };
  // Global search over the lattice: the optimal force at each point is closed-form for a
  // linear table; a load-dependent one takes three fixed-point updates F <- best F for r(F).
  int best_i = -1, best_j = -1;
  double best = 1e300, force = 0;
  Eigen::VectorXd s(v.size());
  for (int j = 0; j < table.ny; ++j)
    for (int i = 0; i < table.nx; ++i) {
      if (!table.on_body[j * table.nx + i]) continue;
      s = table.at(i, j);
      double f = weighted_best_force(s, v, w);
      for (int update = 0; update < 3 && table.load_dependent(); ++update) {
        response_at_lattice(table, i, j, f, s);
        f = weighted_best_force(s, v, w);
      }
      if (table.load_dependent()) response_at_lattice(table, i, j, f, s);
      const double m = misfit(s, f);
      if (m < best) best = m, best_i = i, best_j = j, force = f;
    }
  if (best_i < 0) return finish(table.origin_mm, 0, Eigen::VectorXd::Zero(v.size()), v, w, 3);  // no finite misfit anywhere
  Vec2 at = table.point_mm(best_i, best_j);
  // Levenberg–Marquardt on (x, y, F) with the C¹ interpolant; a step is taken only if it
  // lowers the misfit and stays on the surface and in the region.
  double damping = 1e-3;
  const Eigen::ArrayXd root_w = w.array().sqrt();
  for (int it = 0; it < 50; ++it) {
    const InterpolatedResponse r = interpolate(table, at, force);
    Eigen::MatrixXd j(v.size(), 3);
    j.col(0) = (root_w * (force * r.d_dx).array()).matrix();
    j.col(1) = (root_w * (force * r.d_dy).array()).matrix();
    j.col(2) = (root_w * (r.value + force * r.d_dF).array()).matrix();
    const Eigen::VectorXd residual = (root_w * (v - force * r.value).array()).matrix();
    const double current = residual.squaredNorm();
    const Eigen::Matrix3d normal = j.transpose() * j;
    const Eigen::Vector3d g = j.transpose() * residual;
    bool improved = false;
    for (int attempt = 0; attempt < 12 && !improved; ++attempt) {
      Eigen::Matrix3d damped = normal;
      damped.diagonal() *= 1 + damping;
      const Eigen::Vector3d step = damped.ldlt().solve(g);
      Vec2 next{at[0] + step[0], at[1] + step[1]};
      for (int k = 0; k < 2; ++k) next[k] = std::clamp(next[k], table.origin_mm[k], table.origin_mm[k] + table.size_mm[k]);
      const double next_force = std::max(0.0, force + step[2]);
      if (on_touch_surface(layout, next) && misfit(interpolate(table, next, next_force).value, next_force) < current) {
        const double moved = std::hypot(next[0] - at[0], next[1] - at[1]);
        at = next;
        force = next_force;
        damping = std::max(1e-9, damping / 3);
        improved = true;
        if (moved < 1e-7 && std::abs(step[2]) < 1e-10 * std::max(1.0, force)) it = 50;
      } else {
        damping *= 10;
      }
    }
    if (!improved) break;
  }
  const InterpolatedResponse r = interpolate(table, at, force);
  Inversion out = finish(at, force, r.value, v, w, 3);
  Eigen::MatrixXd jacobian(v.size(), 3);
  jacobian << force * r.d_dx, force * r.d_dy, r.value + force * r.d_dF;
  out.bound = cramer_rao_bound(jacobian, out.predicted_uL, noise);
  return out;
}

ErrorSummary summarize_errors(const std::vector<ScoredPress>& presses, double lo, double hi) {
  std::vector<double> position, force, relative, position_bound_squared, force_bound;
  for (const ScoredPress& p : presses) {
    if (!(p.true_force_N > 0) || p.true_force_N < lo || p.true_force_N > hi) continue;
    position.push_back(std::hypot(p.estimated_at_mm[0] - p.true_at_mm[0], p.estimated_at_mm[1] - p.true_at_mm[1]));
    force.push_back(std::abs(p.estimated_force_N - p.true_force_N));
    relative.push_back(100 * force.back() / p.true_force_N);
    if (p.bound && p.bound->identifiable) {
      position_bound_squared.push_back(p.bound->position_mm * p.bound->position_mm);
      force_bound.push_back(100 * p.bound->force_N / p.true_force_N);
    }
  }
  const auto mean = [](const std::vector<double>& v) {
    double sum = 0;
    for (double x : v) sum += x;
    return v.empty() ? 0.0 : sum / v.size();
  };
  const auto deviation = [&](const std::vector<double>& v) {
    const double m = mean(v);
    double sum = 0;
    for (double x : v) sum += (x - m) * (x - m);
    return v.size() > 1 ? std::sqrt(sum / (v.size() - 1)) : 0.0;
  };
  ErrorSummary out{static_cast<int>(position.size()), mean(position), deviation(position), mean(relative), mean(force), deviation(force)};
  out.bounded_points = static_cast<int>(force_bound.size());
  out.position_bound_rms_mm = std::sqrt(mean(position_bound_squared));
  out.force_bound_percent = mean(force_bound);
  out.position_rms_mm = std::sqrt(std::inner_product(position.begin(), position.end(), position.begin(), 0.0) / std::max<size_t>(1, position.size()));
  return out;
}

ModulusFit fit_modulus(const ResponseTable& table, const std::vector<PressReading>& presses, const VolumeNoise& noise) {
  if (table.load_dependent()) throw InputError("modulus fit: needs a linear response table (a load-dependent one does not scale as 1/E at a given force)");
  // Each reading v = m·a with m = F·s (the table's prediction) and a = E_table/E.
  std::vector<double> model, measured, weight;
  for (const PressReading& p : presses) {
    const Eigen::VectorXd s = interpolate(table, p.at_mm).value;
    for (size_t c = 0; c < p.volume_uL.size(); ++c) {
      if (!std::isfinite(p.volume_uL[c])) continue;
      const double sigma = p.volume_std_uL[c] > 0 ? p.volume_std_uL[c] : noise.relative * std::abs(p.volume_uL[c]) + noise.floor_uL;
      model.push_back(p.force_N * s[c]);
      measured.push_back(p.volume_uL[c]);
      weight.push_back(1 / (sigma * sigma));
    }
  }
  ModulusFit fit;
  fit.readings = static_cast<int>(model.size());
  double wmv = 0, wmm = 0;
  for (int k = 0; k < fit.readings; ++k) wmv += weight[k] * model[k] * measured[k], wmm += weight[k] * model[k] * model[k];
  if (!(wmm > 0) || !(wmv > 0)) return fit;  // no usable reading, or volumes of the wrong sign
  const double a = wmv / wmm;
  for (int k = 0; k < fit.readings; ++k) fit.chi2 += weight[k] * std::pow(measured[k] - a * model[k], 2);
  // Standard error of a, inflated by the observed scatter when it exceeds the stated stds.
  const double scatter = fit.readings > 1 ? std::max(1.0, fit.chi2 / (fit.readings - 1)) : 1.0;
  const double a_error = std::sqrt(scatter / wmm);
  fit.youngs_modulus_MPa = table.youngs_modulus_MPa / a;
  fit.standard_error_MPa = fit.youngs_modulus_MPa * a_error / a;
  // An error estimated from the scatter of few readings is itself uncertain: t, not z.
  const double quantile = scatter > 1 ? student_t_quantile(0.975, fit.readings - 1) : 1.959964;
  fit.interval_95_MPa = {fit.youngs_modulus_MPa - quantile * fit.standard_error_MPa, fit.youngs_modulus_MPa + quantile * fit.standard_error_MPa};
  return fit;
}

double chi_square_quantile(double p, int degrees_of_freedom) {
  if (!(p > 0 && p < 1) || degrees_of_freedom < 1) throw InputError("chi_square_quantile: needs 0 < p < 1 and at least one degree of freedom");
  // The upper tail Q(k/2, x/2) in closed form for whole and half-whole shapes: with y = x/2,
  // e^(−y) Σ_{j<k/2} y^j / j! for even k, erfc(√y) + e^(−y) Σ_{j<(k−1)/2} y^(j+1/2) / Γ(j + 3/2)
  // for odd k. It falls monotonically from 1 to 0: the quantile by bisection.
  const int k = degrees_of_freedom;
  const auto upper_tail = [k](double x) {
    const double y = x / 2;
    double sum = 0;
    if (k % 2 == 0) {
      double term = 1;
      for (int j = 0; j < k / 2; ++j) sum += term, term *= y / (j + 1);
      return std::exp(-y) * sum;
    }
    double term = std::sqrt(y) / std::tgamma(1.5);
    for (int j = 0; j < (k - 1) / 2; ++j) sum += term, term *= y / (j + 1.5);
    return std::erfc(std::sqrt(y)) + std::exp(-y) * sum;
  };
  double lo = 0, hi = k + 10 * std::sqrt(2.0 * k) + 60;  // far in the tail for any p used here
  while (upper_tail(hi) > 1 - p) hi *= 2;
  for (int it = 0; it < 200 && hi - lo > 1e-13 * hi; ++it) {
    const double mid = 0.5 * (lo + hi);
    (upper_tail(mid) > 1 - p ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

double student_t_quantile(double p, int degrees_of_freedom) {
  if (!(p >= 0.5 && p < 1) || degrees_of_freedom < 1) throw InputError("student_t_quantile: needs 0.5 <= p < 1 and at least one degree of freedom");
  const double nu = degrees_of_freedom;
  // With t = √ν tan θ the density times dt is C cos^(ν−1) θ dθ on [0, π/2): smooth and
  // bounded for every t, so Simpson's rule with 2 000 panels gives the distribution
  // function to about 1e-12; the angle is then found by bisection.
  const double scale = std::sqrt(nu) * std::exp(std::lgamma((nu + 1) / 2) - std::lgamma(nu / 2) - 0.5 * std::log(nu * M_PI));
  const auto probability_to = [&](double angle) {
    constexpr int panels = 2000;
    const double h = angle / panels;
    const auto g = [&](double theta) { return std::pow(std::cos(theta), nu - 1); };
    double sum = g(0) + g(angle);
    for (int k = 1; k < panels; ++k) sum += (k % 2 ? 4 : 2) * g(k * h);
    return 0.5 + scale * sum * h / 3;
  };
  double lo = 0, hi = M_PI / 2;
  for (int it = 0; it < 60; ++it) {
    const double mid = 0.5 * (lo + hi);
    (probability_to(mid) < p ? lo : hi) = mid;
  }
  return std::sqrt(nu) * std::tan(0.5 * (lo + hi));
}

}  // namespace cavsim
