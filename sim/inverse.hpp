#pragma once
// The inverse-solve core: the contact force, and its location, that best explain measured
// cavity volume changes under a precomputed response, linear or load-dependent (paper Sec.
// IV-B, Eq. 5, and its stated next step: the location as an unknown), or through a
// finite-strain press. Units: mm, N, µL.
#include <Eigen/Core>
#include <array>
#include <optional>
#include <vector>

#include "layouts/layout.hpp"
#include "sim/nonlinear_static.hpp"
#include "sim/response_table.hpp"
#include "sim/sensor_model.hpp"

namespace cavsim {

// min ‖A x − b‖₂ subject to x >= 0 (Lawson–Hanson active set); A is m × n.
Eigen::VectorXd nonnegative_least_squares(const Eigen::MatrixXd& a, const Eigen::VectorXd& b);

struct Inversion {
  Vec2 at_mm{0, 0};
  double force_N = 0;
  Eigen::VectorXd predicted_uL;  // per cavity: F·s(x, y)
  double residual_uL = 0;        // ‖measured − predicted‖₂
  double chi2 = 0;               // Σ ((measured − predicted)/σ)² with the noise model
  int degrees_of_freedom = 0;    // cavities − unknowns
  // chi2 within the 99.9 % quantile of its distribution; empty when no degree of freedom is
  // left to test (as many unknowns as readings, or more).
  std::optional<bool> consistent;
  int iterations = 0;            // force updates of an iterated (nonlinear) inversion; 0 otherwise
  // Cramér–Rao bound at the estimate under the noise model (the σ of the predicted volumes):
  // what an unbiased estimate's error would be if the model were exact. position_mm is 0 when
  // the point was given (force only).
  ErrorBound bound;
};

// What a force at a known point is fitted to: every cavity's reading (noise-weighted least
// squares), or, as the paper's Eq. 5 (its Opti and Transfer scenarios), their sum.
enum class ForceFit { cavities, total };

// The force F >= 0 at a known contact point that best explains the readings, predicted
// F·r(x, y, F): min Σ((v_i − F r_i)/σ_i)² over the cavities, or (ForceFit::total, Eq. 5)
// min (Σv_i − F Σr_i)²; closed form for a linear table, Gauss–Newton on F for a
// load-dependent one. The misfit, consistency and bound are judged over every cavity.
Inversion force_at(const ResponseTable& table, const Vec2& at_mm, const Eigen::VectorXd& volumes_uL, const VolumeNoise& noise,
                   ForceFit fit = ForceFit::cavities);

// The force at a known point through a nonlinear forward model (paper Eq. 5 with the W of
// the current state, iterated to consistency): Gauss–Newton on F >= 0 for the noise-weighted
// misfit of every cavity, W = dΔV/dF from path.volume_rate_uL_per_N() at each equilibrium,
// each forward solve warm-started from the last along `path`. Stops when the force step is
// below 1e-6 of the force; start_force_N > 0 (e.g. the linear answer). The predicted
// volumes are those of the nonlinear press at the force returned, which path then holds
// (press: its result, when not null). unknowns: counted against the readings in the
// degrees of freedom (3 when at_mm was located from the same volumes). Throws
// NumericalError when 30 updates do not settle, or where the volume rate is not defined
// (PressPath::volume_rate_uL_per_N).
Inversion force_at_nonlinear(PressPath& path, const Vec2& at_mm, const Eigen::VectorXd& volumes_uL, const VolumeNoise& noise, double start_force_N,
                             IndentResult* press = nullptr, int unknowns = 1);

// The misfit of a given estimate (a point and a force, e.g. a network's) against the
// measured volumes, with the table's prediction F·r(x, y, F); unknowns as above.
Inversion score_estimate(const ResponseTable& table, const Vec2& at_mm, double force_N, const Eigen::VectorXd& volumes_uL, const VolumeNoise& noise,
                         int unknowns);

// Several simultaneous contacts at known points: one force each (>= 0), by noise-weighted
// NNLS over every cavity's reading (superposition: the table's small-load response, its
// first level). predicted_uL = Σ_k F_k s(x_k, y_k); misfit and consistency as Inversion's,
// with as many unknowns as contacts.
struct ContactForces {
  Eigen::VectorXd force_N;       // per contact, in the order given
  Eigen::VectorXd predicted_uL;  // per cavity
  double residual_uL = 0, chi2 = 0;
  int degrees_of_freedom = 0;
  std::optional<bool> consistent;
};
ContactForces forces_at(const ResponseTable& table, const std::vector<Vec2>& at_mm, const Eigen::VectorXd& volumes_uL, const VolumeNoise& noise);

// Model-based location and force: the best lattice point of the table (with its optimal
// force), refined by damped Gauss–Newton on the interpolated prediction F·r(x, y, F) over
// (x, y, F), staying on the touch surface and in the sampling region.
Inversion locate(const ResponseTable& table, const Layout& layout, const Eigen::VectorXd& volumes_uL, const VolumeNoise& noise);

// Localization and force errors over a set of presses (Tables III/IV of the paper).
struct ScoredPress {
  Vec2 true_at_mm{0, 0}, estimated_at_mm{0, 0};
  double true_force_N = 0, estimated_force_N = 0;
  std::optional<ErrorBound> bound;  // the estimate's Cramér–Rao bound, when the estimator gives one
};
struct ErrorSummary {
  int points = 0;
  double position_mean_mm = 0, position_std_mm = 0;  // Euclidean distance
  double force_percent = 0;                          // mean of |ΔF|/F
  double force_mean_N = 0, force_std_N = 0;          // of |ΔF|
  // Over the presses whose estimate carries an identifiable bound (bounded_points of them):
  // the root mean square of the position bounds (mm; an efficient estimator's RMS position
  // error) and the mean of σ_F/F (%).
  int bounded_points = 0;
  double position_bound_rms_mm = 0, force_bound_percent = 0;
  double position_rms_mm = 0;                        // RMS of the distance, beside the bound
};
// Over the presses whose true force (> 0) lies in [min_force_N, max_force_N]; std with n − 1.
ErrorSummary summarize_errors(const std::vector<ScoredPress>& presses, double min_force_N, double max_force_N);

// Young's modulus that makes the linear model (a linear table) explain recorded presses at known points:
// each reading v = F·s(x, y)·E_table/E, so 1/E is a weighted linear least-squares fit in
// closed form. Readings are weighted by their stated std (or the noise model where none).
struct ModulusFit {
  double youngs_modulus_MPa = 0;
  double standard_error_MPa = 0;  // from the fit's residual scatter (χ²/dof) and the weights
  // 95 % interval (MPa, lo and hi): ± 1.96 standard errors while the stated stds explain the
  // scatter, Student's t with readings − 1 degrees of freedom once the scatter sets the error.
  std::array<double, 2> interval_95_MPa{0, 0};
  double chi2 = 0;
  int readings = 0;
};
// presses: per press x, y (mm), force (N), and volumes per cavity (NaN: not measured) with stds.
struct PressReading {
  Vec2 at_mm{0, 0};
  double force_N = 0;
  std::vector<double> volume_uL, volume_std_uL;
};
// The p-quantile (0.5 <= p < 1) of Student's t distribution with `degrees_of_freedom` >= 1.
double student_t_quantile(double p, int degrees_of_freedom);
// The p-quantile (0 < p < 1) of the χ² distribution with `degrees_of_freedom` >= 1 (an
// inversion is judged inconsistent when its χ² exceeds the 0.999 quantile).
double chi_square_quantile(double p, int degrees_of_freedom);

ModulusFit fit_modulus(const ResponseTable& table, const std::vector<PressReading>& presses, const VolumeNoise& noise);

}  // namespace cavsim
