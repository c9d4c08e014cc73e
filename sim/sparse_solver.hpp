#pragma once
// The sparse symmetric positive-definite solver interface (factor once, solve many).
// CHOLMOD (supernodal Cholesky, METIS ordering) is the backend; it stays behind this
// interface, in sim/sparse_solver_cholmod.cpp.
#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <memory>
#include <vector>

#include "sim/ordering_cache.hpp"

namespace cavsim {

using SparseMatrix = Eigen::SparseMatrix<double>;  // column-major, int indices

class SparseSpdSolver {
 public:
  SparseSpdSolver();
  ~SparseSpdSolver();
  SparseSpdSolver(SparseSpdSolver&&) noexcept;
  SparseSpdSolver& operator=(SparseSpdSolver&&) noexcept;

  // Fill-reducing ordering and symbolic factorisation of A's pattern (n × n; the lower
  // triangle is read, the upper ignored). group_of_row (size n, optional) names rows that
  // share one sparsity pattern, e.g. the DOFs of one mesh node: the ordering is computed on
  // the compressed graph of groups, which is several times cheaper and as good.
  // trailing_rows (optional, distinct) are ordered after all other rows, so that the last
  // block of the factor is the Cholesky factor of their Schur complement.
  void analyze_pattern(const SparseMatrix& a, const std::vector<int>& group_of_row = {}, const std::vector<int>& trailing_rows = {});
  // Numeric factorisation of a matrix with the analysed pattern; throws NumericalError
  // when A is not positive definite (e.g. a body without enough supports).
  void factorize(const SparseMatrix& a);
  // Solves A X = B for n × k right-hand sides B. Not safe to call from two threads at once
  // (on this solver or another): CHOLMOD's common state and the BLAS thread count it sets
  // are shared; a many-right-hand-side solve is the parallel path.
  Eigen::MatrixXd solve(const Eigen::MatrixXd& b) const;
  // The block of A⁻¹ on the trailing rows t (m × m, in the order given to analyze_pattern),
  // from the last block L_tt of the factor: (A⁻¹)_tt = S⁻¹ = L_tt⁻ᵀ L_tt⁻¹, where S is the
  // Schur complement A_tt - A_to A_oo⁻¹ A_ot. Costs O(m³), no sparse solve.
  Eigen::MatrixXd trailing_inverse() const;
  int size() const { return size_; }

 private:
  struct Backend;
  std::unique_ptr<Backend> backend_;
  int size_ = 0;
  std::vector<int> trailing_rows_;
};

// What analyze_pattern's grouped ordering of a (the lower triangle it reads) depends on, the
// key it is cached under (sim/ordering_cache.hpp): the pattern, the groups, the library.
OrderingKey grouped_ordering_key(const SparseMatrix& a, const std::vector<int>& group_of_row);

// The lower triangle of a (n × n), the matrix SparseSpdSolver reads, written in place
// (counted first, no copy). kept_index (size n, optional) restricts it to the rows and
// columns whose entry is not −1 and renumbers them to it: the kept entries must be exactly
// 0, 1, …, m − 1 in row order (the result is m × m). Empty: every row, as numbered.
SparseMatrix lower_triangle(const SparseMatrix& a, const std::vector<int>& kept_index = {});

// Threads of the BLAS that the factorisations and dense condensation run on (process-wide;
// OpenBLAS, else no effect). Callers that run solvers on several threads set 1 here so
// that threads × BLAS threads stays within the cores.
void set_blas_threads(int threads);

}  // namespace cavsim
