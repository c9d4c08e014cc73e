// The nonlinear solvers' tangent solves (sim/tangent_solver): conjugate gradients
// preconditioned with an earlier factorisation against a factorisation of the system itself.
#include <catch2/catch.hpp>
#include <filesystem>
#include <random>

#include "mesher/mesher.hpp"
#include "sim/ordering_cache.hpp"
#include "sim/sparse_solver.hpp"
#include "sim/tangent_solver.hpp"

using namespace cavsim;

namespace {

// A symmetric positive-definite matrix on a chain of `nodes` nodes with 3 DOFs each, full
// 3 × 3 node blocks between neighbours (the pattern of an assembled stiffness): the sum of
// random rank-3 "element" matrices BᵀB over each pair of neighbours, plus `shift` on the
// diagonal. Seeded.
SparseMatrix chain_matrix(int nodes, double shift, unsigned seed) {
  std::mt19937 random(seed);
  std::uniform_real_distribution<double> uniform(-1, 1);
  Eigen::MatrixXd dense = shift * Eigen::MatrixXd::Identity(3 * nodes, 3 * nodes);
  for (int e = 0; e + 1 < nodes; ++e) {
    Eigen::MatrixXd b(3, 6);
    for (int i = 0; i < b.size(); ++i) b.data()[i] = uniform(random);
    dense.block(3 * e, 3 * e, 6, 6) += b.transpose() * b;
  }
  return dense.sparseView(0.0, 0.0);
}

}  // namespace

TEST_CASE("tangent solver: CG preconditioned with an earlier factor solves the later tangent", "[solver]") {
  const int nodes = 40, n = 3 * nodes;
  const SparseMatrix k0 = chain_matrix(nodes, 0.5, 1);
  // The next tangent: the same pattern, its entries moved by a few per cent.
  SparseMatrix k1 = k0;
  const SparseMatrix change = chain_matrix(nodes, 0.5, 2);
  for (int col = 0; col < n; ++col) {
    SparseMatrix::InnerIterator a(k1, col), b(change, col);
    for (; a; ++a, ++b) a.valueRef() += 0.03 * b.value();
  }
  std::vector<bool> constrained(n, false);
  for (int dof : {0, 1, 2, 50, 119}) constrained[dof] = true;
  Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(n, 2), prescribed = Eigen::MatrixXd::Zero(n, 2);
  for (int i = 0; i < n; ++i) rhs(i, 0) = std::sin(0.3 * i);
  prescribed(50, 1) = -1;  // the second column: a unit prescribed displacement, as a depth column
  FixedPatternSolver solver(k0);
  solver.factorize(k0, constrained, 0, true);

  Eigen::MatrixXd fast;
  REQUIRE(solver.solve_preconditioned(k1, constrained, rhs, prescribed, fast, 0));
  CHECK(solver.cg_steps >= 1);
  CHECK(solver.cg_steps <= 9);
  FixedPatternSolver exact(k0);
  exact.factorize(k1, constrained, 0, true);
  const Eigen::MatrixXd slow = exact.solve(k1, rhs, prescribed);
  for (int j = 0; j < 2; ++j) {
    INFO("column " << j);
    // The constrained rows exactly prescribed; the free rows' residual within the 1e-4 of
    // the right-hand side that CG stops at.
    for (int dof = 0; dof < n; ++dof)
      if (constrained[dof]) CHECK(fast(dof, j) == prescribed(dof, j));
    Eigen::VectorXd lifted = Eigen::VectorXd::Zero(n);
    for (int dof = 0; dof < n; ++dof)
      if (constrained[dof]) lifted[dof] = prescribed(dof, j);
    Eigen::VectorXd residual = rhs.col(j) - k1 * fast.col(j);
    Eigen::VectorXd moved = rhs.col(j) - k1 * lifted;  // the right-hand side CG solves for
    for (int dof = 0; dof < n; ++dof)
      if (constrained[dof]) residual[dof] = moved[dof] = 0;
    CHECK(residual.norm() <= 1e-4 * moved.norm());
    // The slow path's exact solution: the same answer to that accuracy.
    CHECK((fast.col(j) - slow.col(j)).norm() <= 1e-3 * slow.col(j).norm());
  }
  // The factor's constraint set is part of what it preconditions: another set is refused.
  // So is a tangent that is not positive definite (CG meets negative curvature), which
  // also retires the factor, so that the caller factorises.
  std::vector<bool> other = constrained;
  other[60] = true;
  Eigen::MatrixXd untouched;
  CHECK_FALSE(solver.solve_preconditioned(k1, other, rhs, prescribed, untouched, 0));
  Eigen::MatrixXd again;
  CHECK(solver.solve_preconditioned(k1, constrained, rhs, prescribed, again, 0));  // still the preconditioner
  SparseMatrix indefinite = k1;
  for (int col = 0; col < n; ++col)
    for (SparseMatrix::InnerIterator it(indefinite, col); it; ++it)
      if (it.row() == col) it.valueRef() -= 40;
  CHECK_FALSE(solver.solve_preconditioned(indefinite, constrained, rhs, prescribed, untouched, 0));
  CHECK(untouched.size() == 0);
  CHECK_FALSE(solver.solve_preconditioned(k1, constrained, rhs, prescribed, untouched, 0));  // retired
  // A shifted factorisation never preconditions.
  solver.factorize(k0, constrained, 1e-2, true);
  CHECK_FALSE(solver.solve_preconditioned(k1, constrained, rhs, prescribed, untouched, 0));
}

TEST_CASE("tangent solver: an indefinite tangent is regularised, a definite one solved exactly", "[solver]") {
  const int nodes = 20, n = 3 * nodes;
  SparseMatrix k = chain_matrix(nodes, 0.5, 3);
  std::vector<bool> constrained(n, false);
  constrained[0] = constrained[1] = constrained[2] = true;
  const Eigen::MatrixXd rhs = Eigen::MatrixXd::Ones(n, 1), prescribed = Eigen::MatrixXd::Zero(n, 1);
  FixedPatternSolver solver(k);
  const auto no_projection = [](SparseMatrix&) { FAIL("a definite tangent needs no projection"); };
  Eigen::MatrixXd solution;
  const char* how = nullptr;
  int regularisation = 0;
  REQUIRE(solve_regularised(solver, k, no_projection, rhs, prescribed, constrained, true, solution, &how, &regularisation, 0));
  CHECK(std::string(how) == "factorised");
  CHECK(regularisation == 0);
  Eigen::VectorXd residual = rhs.col(0) - k * solution.col(0);
  for (int dof = 0; dof < 3; ++dof) residual[dof] = 0;
  CHECK(residual.norm() <= 1e-10 * rhs.norm());
  // Indefinite: the exact and the shifted factorisations fail; the projection (here the
  // matrix made definite again) is factorised instead, and `regularisation` names it.
  SparseMatrix indefinite = k;
  for (int col = 0; col < n; ++col)
    for (SparseMatrix::InnerIterator it(indefinite, col); it; ++it)
      if (it.row() == col) it.valueRef() -= 30;
  int projections = 0;
  const auto project = [&](SparseMatrix& m) {
    ++projections;
    m = k;
  };
  REQUIRE(solve_regularised(solver, indefinite, project, rhs, prescribed, constrained, true, solution, &how, &regularisation, 0));
  CHECK(projections == 1);
  CHECK(std::string(how) == "factorised the projected tangent (indefinite)");
  CHECK(regularisation == 2);
  residual = rhs.col(0) - k * solution.col(0);
  for (int dof = 0; dof < 3; ++dof) residual[dof] = 0;
  CHECK(residual.norm() <= 1e-10 * rhs.norm());
}

TEST_CASE("a cached ordering factorises to the same bits, and a damaged one is not used", "[solver]") {
  // A pattern no other test orders (a chain of 211 nodes): the first analysis orders and
  // stores it, the second reads it back.
  const SparseMatrix a = chain_matrix(211, 0.5, 7);
  const SparseMatrix lower = lower_triangle(a);
  std::vector<int> group(a.rows());
  for (int row = 0; row < a.rows(); ++row) group[row] = row / 3;
  const OrderingKey key = grouped_ordering_key(lower, group);
  const int n = static_cast<int>(a.rows());
  const std::string file = cache_dir() + "/ordering-" + key.hex() + ".bin";
  std::filesystem::remove(file);
  const Eigen::VectorXd b = Eigen::VectorXd::LinSpaced(a.rows(), -1, 1);
  const auto solve = [&] {
    SparseSpdSolver solver;
    solver.analyze_pattern(lower, group);
    solver.factorize(lower);
    return Eigen::VectorXd(solver.solve(b));
  };
  const Eigen::VectorXd computed = solve();
  REQUIRE(std::filesystem::exists(file));
  const auto stored = cached_ordering(key, n);
  REQUIRE(stored);
  CHECK(solve() == computed);  // the same ordering, so the same factor, to the last bit
  CHECK((a * computed - b).norm() < 1e-10 * b.norm());
  // The solver reads what is stored: another valid ordering (rows in their own order)
  // rounds differently, and still solves.
  std::vector<int> identity(n);
  for (int row = 0; row < n; ++row) identity[row] = row;
  store_ordering(key, identity);
  const Eigen::VectorXd reordered = solve();
  CHECK(reordered != computed);
  CHECK((a * reordered - b).norm() < 1e-10 * b.norm());
  // A file that is not a permutation (a row twice) is not used: the ordering is computed.
  std::vector<int> broken = *stored;
  broken[1] = broken[0];
  store_ordering(key, broken);
  CHECK(!cached_ordering(key, n));
  CHECK(!cached_ordering(key, n + 3));  // nor one of another size
  CHECK(solve() == computed);
  std::filesystem::remove(file);
}
