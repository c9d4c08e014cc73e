#pragma once
// The linear solves of the nonlinear solvers (sim/nonlinear_static.cpp): tangent systems
// whose constrained DOF set changes between calls, on one sparsity pattern, factorised
// (CHOLMOD, behind SparseSpdSolver) or solved by conjugate gradients preconditioned with
// the last factorisation, and regularised when the tangent is not positive definite.
#include <Eigen/Core>
#include <functional>
#include <vector>

#include "sim/sparse_solver.hpp"

namespace cavsim {

// Solves tangent systems whose constrained DOF set changes between calls, on one sparsity
// pattern: constrained rows and columns are replaced by the identity (their entries kept
// as explicit zeros), so the symbolic factorisation is computed once. A factorisation
// also serves later tangents of the same constraint set as the preconditioner of
// conjugate gradients: within a load step the tangent changes little, and a few
// triangular solves cost far less than a new numeric factorisation.
class FixedPatternSolver {
 public:
  // Analyses the pattern of `pattern` (n × n, n = 3 × nodes: DOFs grouped by node for the
  // ordering); every later matrix must have this pattern.
  explicit FixedPatternSolver(const SparseMatrix& pattern);

  int factorizations = 0;  // numeric factorisations so far
  int cg_steps = 0;        // conjugate-gradient steps of the last solve_preconditioned

  // Factorises K + shift·diag|K| with the rows and columns of constrained DOFs (size n)
  // replaced by the identity. A positive shift regularises an indefinite tangent; `exact`
  // says that the factorised matrix is the tangent itself (no shift, no projection), so
  // that it may precondition later tangents. Throws NumericalError when the matrix is not
  // positive definite.
  void factorize(const SparseMatrix& k, const std::vector<bool>& constrained, double shift, bool exact);

  // Solves the factorised system for each column of rhs (n × m), the constrained DOFs fixed to
  // the matching column of prescribed (n × m); k: the matrix last given to factorize (its
  // off-diagonal entries move the prescribed values to the free rows).
  Eigen::MatrixXd solve(const SparseMatrix& k, const Eigen::MatrixXd& rhs, const Eigen::MatrixXd& prescribed) const;

  // Solves the system of tangent k (same constraint set as the factorisation) by conjugate
  // gradients preconditioned with the last exact factorisation, from zero, to a residual of
  // 1e-4 of the free rows' right-hand side per column (N, after the prescribed values have
  // been moved there; the constrained rows hold mm): an inexact Newton step, which still cuts the
  // residual by about that factor per iteration (measured: the same iteration counts as
  // exact steps), while the convergence test stays on the nonlinear residual. The first
  // column (the residual's) may stop at a tenth of newton_target (N, the residual Newton
  // converges at; 0: none) instead: a linear residual that small is as good as an exact
  // step, and the last iteration, which only measures the increment of a residual already
  // below the target, then costs one solve. Every column not exactly zero takes
  // one step at least, so that the step is a measure of the distance to the solution.
  // False, solution untouched, when there is no such factorisation, the curvature along a
  // search direction is not positive (k is not positive definite), or kMaxSteps (16) do not
  // suffice; the factor is then stale, and the caller factorises k instead. A solve that
  // needed over kRefreshAfter (9) steps succeeds but retires the factor too: the next tangent
  // is factorised afresh.
  bool solve_preconditioned(const SparseMatrix& k, const std::vector<bool>& constrained, const Eigen::MatrixXd& rhs, const Eigen::MatrixXd& prescribed,
                            Eigen::MatrixXd& solution, double newton_target);

  // Makes the next solve factorise: the first iteration of a load step moves the
  // constraints and the predicted state far from where the factor was made, and
  // conjugate gradients would take nearly a factorisation's time to get there.
  void retire_preconditioner() { preconditioner_ready_ = false; }

 private:
  // The right-hand side of the identity-replaced system: the prescribed values moved over
  // to the free rows (rhs − K_fc p_c) and set on the constrained ones.
  Eigen::MatrixXd constrained_rhs(const SparseMatrix& k, Eigen::MatrixXd rhs, const Eigen::MatrixXd& prescribed) const;

  SparseMatrix lower_;  // the lower triangle of the pattern: the matrix factorised
  SparseSpdSolver solver_;
  std::vector<bool> constrained_;
  bool preconditioner_ready_ = false;  // the factor is of an exact tangent with constrained_
};

// How solve_regularised names a solve by conjugate gradients (compared by address: one
// definition, in tangent_solver.cpp, so that every file sees the same pointer).
extern const char* const kPreconditionedCg;

// Solves the tangent system for the columns of rhs (n × m; prescribed: n × m, the values of
// the constrained DOFs). With reuse, conjugate gradients preconditioned by the last
// factorisation come first. When `tangent` is not positive definite, a diagonal shift of
// 1e-2 is tried first (the direction stays close to Newton's; smaller shifts, 1e-6 and
// 1e-4, never factorised where the plain tangent failed in the pad presses of
// `cavsim_bench nonlinear 1.5 neohookean 9.42 / 15`, 0 of 69 times, and cost a failed
// factorisation each; 9.42 N: 24 -> 18 factorisations, 18.0 -> 17.0 s), then the positive
// semi-definite approximation that `project` writes into `tangent` (a descent direction
// for the potential however indefinite the exact tangent), plain and shifted.
// `regularisation`, when given, is the attempt to start from (0: the exact tangent, as
// above) and returns the one that solved. `how`, when given, returns the name of the
// solve (kPreconditionedCg or the factorisation's), for logs. newton_target: the residual
// (N) Newton converges at, for conjugate gradients' stop
// (FixedPatternSolver::solve_preconditioned). False when nothing factorises.
bool solve_regularised(FixedPatternSolver& solver, SparseMatrix& tangent, const std::function<void(SparseMatrix&)>& project, const Eigen::MatrixXd& rhs,
                       const Eigen::MatrixXd& prescribed, const std::vector<bool>& constrained, bool reuse, Eigen::MatrixXd& solution,
                       const char** how, int* regularisation, double newton_target);

}  // namespace cavsim
