#pragma once
// The sparse symmetric positive-definite solver interface (factor once, solve many).
// CHOLMOD (supernodal Cholesky) is the backend; it stays behind this interface.
#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <memory>

namespace cavsim {

using SparseMatrix = Eigen::SparseMatrix<double>;  // column-major, int indices

class SparseSpdSolver {
 public:
  SparseSpdSolver();
  ~SparseSpdSolver();
  SparseSpdSolver(SparseSpdSolver&&) noexcept;
  SparseSpdSolver& operator=(SparseSpdSolver&&) noexcept;

  // Fill-reducing ordering and symbolic factorisation of A's pattern (n × n, both
  // triangles stored; the lower one is used). Reusable for matrices of the same pattern.
  void analyze_pattern(const SparseMatrix& a);
  // Numeric factorisation; throws NumericalError when A is not positive definite
  // (e.g. a body without enough supports).
  void factorize(const SparseMatrix& a);
  // analyze_pattern + factorize.
  void compute(const SparseMatrix& a);
  // Solves A X = B for n × k right-hand sides B.
  Eigen::MatrixXd solve(const Eigen::MatrixXd& b) const;
  int size() const { return size_; }

 private:
  struct Backend;
  std::unique_ptr<Backend> backend_;
  int size_ = 0;
};

}  // namespace cavsim
