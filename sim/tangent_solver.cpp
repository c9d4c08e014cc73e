#include "sim/tangent_solver.hpp"

#include <algorithm>
#include <cmath>
#include <iterator>

#include "layouts/errors.hpp"

namespace cavsim {

const char* const kPreconditionedCg = "preconditioned CG";

FixedPatternSolver::FixedPatternSolver(const SparseMatrix& pattern) : lower_(lower_triangle(pattern)) {
  std::vector<int> group(lower_.rows());
  for (size_t dof = 0; dof < group.size(); ++dof) group[dof] = static_cast<int>(dof / 3);
  solver_.analyze_pattern(lower_, group);
}

void FixedPatternSolver::factorize(const SparseMatrix& k, const std::vector<bool>& constrained, double shift, bool exact) {
  const int n = static_cast<int>(k.rows());
  preconditioner_ready_ = false;
  for (int col = 0; col < n; ++col) {
    double* value = lower_.valuePtr() + lower_.outerIndexPtr()[col];
    SparseMatrix::InnerIterator it(k, col);
    while (it && it.row() < col) ++it;
    for (int p = lower_.outerIndexPtr()[col]; p < lower_.outerIndexPtr()[col + 1]; ++p, ++it, ++value) {
      const int row = lower_.innerIndexPtr()[p];
      *value = constrained[row] || constrained[col] ? (row == col ? 1.0 : 0.0) : it.value() + (row == col ? shift * std::abs(it.value()) : 0.0);
    }
  }
  ++factorizations;
  solver_.factorize(lower_);
  constrained_ = constrained;
  preconditioner_ready_ = exact && shift == 0;
}

Eigen::MatrixXd FixedPatternSolver::solve(const SparseMatrix& k, const Eigen::MatrixXd& rhs, const Eigen::MatrixXd& prescribed) const {
  return solver_.solve(constrained_rhs(k, rhs, prescribed));
}

bool FixedPatternSolver::solve_preconditioned(const SparseMatrix& k, const std::vector<bool>& constrained, const Eigen::MatrixXd& rhs,
                                              const Eigen::MatrixXd& prescribed, Eigen::MatrixXd& solution, double newton_target) {
  constexpr int kMaxSteps = 16, kRefreshAfter = 9;
  if (!preconditioner_ready_ || constrained != constrained_) return false;
  const auto give_up = [&] {
    preconditioner_ready_ = false;
    return false;
  };
  const Eigen::MatrixXd b = constrained_rhs(k, rhs, prescribed);
  const auto apply = [&](const Eigen::MatrixXd& y) {
    Eigen::MatrixXd free_y = y;
    for (size_t dof = 0; dof < constrained.size(); ++dof)
      if (constrained[dof]) free_y.row(dof).setZero();
    Eigen::MatrixXd out = k * free_y;
    for (size_t dof = 0; dof < constrained.size(); ++dof)
      if (constrained[dof]) out.row(dof) = y.row(dof);
    return out;
  };
  const Eigen::Index columns = b.cols();
  // The constrained rows exact from the start (their residual stays zero: the
  // preconditioner's identity rows leave them out of every search direction).
  Eigen::MatrixXd x = Eigen::MatrixXd::Zero(b.rows(), columns), r = b;
  for (size_t dof = 0; dof < constrained.size(); ++dof)
    if (constrained[dof]) {
      x.row(dof) = b.row(dof);
      r.row(dof).setZero();
    }
  // The goal is relative to the free rows' load (N) alone: the constrained rows of b are
  // displacements (mm), and a force-control column prescribes one on every contact DOF.
  Eigen::ArrayXd goal = 1e-4 * r.colwise().norm().array();
  goal[0] = std::max(goal[0], 0.1 * newton_target);
  std::vector<bool> done(columns);
  for (Eigen::Index j = 0; j < columns; ++j) done[j] = r.col(j).squaredNorm() == 0;
  cg_steps = 0;
  const auto all_done = [&] { return std::all_of(done.begin(), done.end(), [](bool d) { return d; }); };
  if (all_done()) {
    solution = std::move(x);
    return true;
  }
  Eigen::MatrixXd z = solver_.solve(r), p = z;
  Eigen::ArrayXd rz = (r.array() * z.array()).colwise().sum();
  for (int step = 0; step < kMaxSteps; ++step) {
    if (all_done()) {
      solution = std::move(x);
      preconditioner_ready_ = step <= kRefreshAfter;
      return true;
    }
    ++cg_steps;
    const Eigen::MatrixXd q = apply(p);
    const Eigen::ArrayXd curvature = (p.array() * q.array()).colwise().sum();
    for (Eigen::Index j = 0; j < columns; ++j) {
      if (done[j]) continue;
      if (!(curvature[j] > 0)) return give_up();
      const double alpha = rz[j] / curvature[j];
      x.col(j) += alpha * p.col(j);
      r.col(j) -= alpha * q.col(j);
      done[j] = r.col(j).norm() <= goal[j];
    }
    if (all_done()) continue;  // the last step needs no preconditioner
    z = solver_.solve(r);
    const Eigen::ArrayXd rz_next = (r.array() * z.array()).colwise().sum();
    for (Eigen::Index j = 0; j < columns; ++j)
      if (!done[j]) p.col(j) = z.col(j) + (rz[j] > 0 ? rz_next[j] / rz[j] : 0.0) * p.col(j);
    rz = rz_next;
  }
  if (!all_done()) return give_up();
  solution = std::move(x);
  preconditioner_ready_ = false;
  return true;
}

Eigen::MatrixXd FixedPatternSolver::constrained_rhs(const SparseMatrix& k, Eigen::MatrixXd rhs, const Eigen::MatrixXd& prescribed) const {
  const int n = static_cast<int>(k.rows());
  for (int col = 0; col < n; ++col) {
    if (!constrained_[col]) continue;
    for (SparseMatrix::InnerIterator it(k, col); it; ++it)
      if (!constrained_[it.row()]) rhs.row(it.row()) -= it.value() * prescribed.row(col);
  }
  for (int dof = 0; dof < n; ++dof)
    if (constrained_[dof]) rhs.row(dof) = prescribed.row(dof);
  return rhs;
}

bool solve_regularised(FixedPatternSolver& solver, SparseMatrix& tangent, const std::function<void(SparseMatrix&)>& project, const Eigen::MatrixXd& rhs,
                       const Eigen::MatrixXd& prescribed, const std::vector<bool>& constrained, bool reuse, Eigen::MatrixXd& solution,
                       const char** how, int* regularisation, double newton_target) {
  const int start = regularisation ? *regularisation : 0;
  if (start == 0 && reuse && solver.solve_preconditioned(tangent, constrained, rhs, prescribed, solution, newton_target)) {
    if (how) *how = kPreconditionedCg;
    return true;
  }
  struct Attempt {
    bool use_projection;
    double shift;
    const char* name;
  };
  const Attempt attempts[] = {{false, 0.0, "factorised"},
                              {false, 1e-2, "factorised with shift 1e-2 (indefinite tangent)"},
                              {true, 0.0, "factorised the projected tangent (indefinite)"},
                              {true, 1e-6, "factorised the projected tangent with shift 1e-6 (indefinite)"},
                              {true, 1e-2, "factorised the projected tangent with shift 1e-2 (indefinite)"}};
  const int count = static_cast<int>(std::size(attempts));
  bool projected = false;
  for (int a = std::clamp(start, 0, count - 1); a < count; ++a) {
    const Attempt& attempt = attempts[a];
    try {
      if (attempt.use_projection && !projected) {
        project(tangent);
        projected = true;
      }
      solver.factorize(tangent, constrained, attempt.shift, !projected);
      solution = solver.solve(tangent, rhs, prescribed);
      if (how) *how = attempt.name;
      if (regularisation) *regularisation = a;
      return true;
    } catch (const NumericalError&) {
    }
  }
  return false;
}

}  // namespace cavsim
