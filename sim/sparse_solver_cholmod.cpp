// CHOLMOD backend of SparseSpdSolver, through Eigen's CholmodSupport module.
#include <Eigen/CholmodSupport>

#include "layouts/errors.hpp"
#include "sim/sparse_solver.hpp"

namespace cavsim {

struct SparseSpdSolver::Backend {
  Eigen::CholmodSupernodalLLT<SparseMatrix, Eigen::Lower> llt;
};

SparseSpdSolver::SparseSpdSolver() : backend_(std::make_unique<Backend>()) {}
SparseSpdSolver::~SparseSpdSolver() = default;
SparseSpdSolver::SparseSpdSolver(SparseSpdSolver&&) noexcept = default;
SparseSpdSolver& SparseSpdSolver::operator=(SparseSpdSolver&&) noexcept = default;

void SparseSpdSolver::analyze_pattern(const SparseMatrix& a) {
  size_ = static_cast<int>(a.rows());
  backend_->llt.analyzePattern(a);
  if (backend_->llt.info() != Eigen::Success) throw NumericalError("solver: CHOLMOD could not analyse the stiffness pattern");
}

void SparseSpdSolver::factorize(const SparseMatrix& a) {
  backend_->llt.factorize(a);
  if (backend_->llt.info() != Eigen::Success)
    throw NumericalError("solver: the stiffness matrix is not positive definite (singular or unsupported body, or inverted elements)");
}

void SparseSpdSolver::compute(const SparseMatrix& a) {
  analyze_pattern(a);
  factorize(a);
}

Eigen::MatrixXd SparseSpdSolver::solve(const Eigen::MatrixXd& b) const {
  Eigen::MatrixXd x = backend_->llt.solve(b);
  if (!x.allFinite()) throw NumericalError("solver: the solution is not finite (ill-conditioned stiffness)");
  return x;
}

}  // namespace cavsim
