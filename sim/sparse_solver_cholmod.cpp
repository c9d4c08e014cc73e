// CHOLMOD backend of SparseSpdSolver: the only file that includes cholmod.h.
#include <cholmod.h>
#include <dlfcn.h>

#include <Eigen/Core>
#include <algorithm>
#include <cstddef>

#include "layouts/errors.hpp"
#include "sim/ordering_cache.hpp"
#include "sim/sparse_solver.hpp"

// LAPACK (OpenBLAS on Debian, the same library CHOLMOD's supernodes run on): inverse of a
// symmetric positive-definite matrix from its Cholesky factor, multithreaded and blocked.
// Fortran passes the length of a character argument as a hidden trailing argument.
extern "C" void dpotri_(const char* uplo, const int* n, double* a, const int* lda, int* info, std::size_t uplo_length);

namespace cavsim {

struct SparseSpdSolver::Backend {
  cholmod_common common;
  cholmod_factor* factor = nullptr;
  Backend() {
    cholmod_start(&common);
    common.supernodal = CHOLMOD_SUPERNODAL;
    common.print = 0;
    // Coarser supernodes than CHOLMOD's defaults (4, 16, 48): a little more fill, larger
    // BLAS-3 blocks; measured 10-15 % faster on the pad's quadratic meshes.
    common.nrelax[0] = 16;
    common.nrelax[1] = 64;
    common.nrelax[2] = 192;
  }
  ~Backend() {
    if (factor) cholmod_free_factor(&factor, &common);
    cholmod_finish(&common);
  }
};

namespace {

// OpenBLAS's thread controls, looked up at run time: the BLAS is whichever libblas.so.3
// Debian's alternatives select (null for another BLAS: then thread counts are left alone).
struct BlasThreadControls {
  int (*get)() = nullptr;
  void (*set)(int) = nullptr;
};
const BlasThreadControls& blas_thread_controls() {
  static const BlasThreadControls controls{reinterpret_cast<int (*)()>(::dlsym(RTLD_DEFAULT, "openblas_get_num_threads")),
                                           reinterpret_cast<void (*)(int)>(::dlsym(RTLD_DEFAULT, "openblas_set_num_threads"))};
  return controls;
}

// The process's BLAS set to one thread for a scope (when `active`; process-wide, as
// set_blas_threads). A triangular solve for a few right-hand sides is one small BLAS call
// per supernode, each of which wakes the second thread and waits for it: on this
// machine's virtual CPUs the wake-ups cost more than the thread saves (a Coulomb press of
// the CLI test's layout under a rounded rim, 7 383 nodes: 62 s instead of 76 s), and on
// the pad's 30 406 nodes one thread solves up to eight right-hand sides as fast as two.
class OneBlasThread {
 public:
  explicit OneBlasThread(bool active) {
    const BlasThreadControls& blas = blas_thread_controls();
    if (!active || !blas.get || !blas.set) return;
    threads_ = blas.get();
    if (threads_ > 1) blas.set(1);
  }
  ~OneBlasThread() {
    if (threads_ > 1) blas_thread_controls().set(threads_);
  }
  OneBlasThread(const OneBlasThread&) = delete;
  OneBlasThread& operator=(const OneBlasThread&) = delete;

 private:
  int threads_ = 1;
};

// A non-owning CHOLMOD view of the lower triangle of an Eigen matrix (stype = -1).
cholmod_sparse view_lower(const SparseMatrix& a) {
  cholmod_sparse s{};
  s.nrow = static_cast<size_t>(a.rows());
  s.ncol = static_cast<size_t>(a.cols());
  s.nzmax = static_cast<size_t>(a.nonZeros());
  s.p = const_cast<int*>(a.outerIndexPtr());
  s.i = const_cast<int*>(a.innerIndexPtr());
  s.x = const_cast<double*>(a.valuePtr());
  s.stype = -1;
  s.itype = CHOLMOD_INT;
  s.xtype = CHOLMOD_REAL;
  s.dtype = CHOLMOD_DOUBLE;
  s.sorted = 1;
  s.packed = 1;
  return s;
}

// Nested-dissection order of the groups' graph, expanded to rows (group members stay together).
std::vector<int> grouped_ordering(const SparseMatrix& a, const std::vector<int>& group_of_row, cholmod_common* common) {
  const int n_groups = *std::max_element(group_of_row.begin(), group_of_row.end()) + 1;
  std::vector<std::vector<int>> members(n_groups), adjacent(n_groups);
  for (int row = 0; row < a.rows(); ++row) members[group_of_row[row]].push_back(row);
  for (int col = 0; col < a.outerSize(); ++col)
    for (SparseMatrix::InnerIterator it(a, col); it; ++it) {
      const int gi = group_of_row[it.row()], gj = group_of_row[col];
      if (gi >= gj) adjacent[gj].push_back(gi);
    }
  SparseMatrix graph(n_groups, n_groups);
  std::vector<Eigen::Triplet<double>> entries;
  for (int g = 0; g < n_groups; ++g) {
    auto& list = adjacent[g];
    std::sort(list.begin(), list.end());
    list.erase(std::unique(list.begin(), list.end()), list.end());
    for (int other : list) entries.emplace_back(other, g, 1.0);
  }
  graph.setFromTriplets(entries.begin(), entries.end());
  cholmod_sparse view = view_lower(graph);
  std::vector<int> group_perm(n_groups);
  if (!cholmod_metis(&view, nullptr, 0, 1, group_perm.data(), common)) throw NumericalError("solver: METIS ordering failed");
  std::vector<int> perm;
  perm.reserve(a.rows());
  for (int g : group_perm) perm.insert(perm.end(), members[g].begin(), members[g].end());
  return perm;
}

}  // namespace

OrderingKey grouped_ordering_key(const SparseMatrix& a, const std::vector<int>& group_of_row) {
  // The library's version too: another METIS may order the same pattern otherwise; and the
  // version of grouped_ordering above, to be raised whenever it orders differently.
  constexpr int kGroupedOrderingVersion = 1;
  const int version[] = {CHOLMOD_MAIN_VERSION, CHOLMOD_SUB_VERSION, CHOLMOD_SUBSUB_VERSION, kGroupedOrderingVersion};
  const int n = static_cast<int>(a.rows());
  OrderingKey key;
  key.add(version, 4).add(&n, 1).add(a.outerIndexPtr(), a.outerSize() + 1).add(a.innerIndexPtr(), a.nonZeros()).add(group_of_row.data(), group_of_row.size());
  return key;
}

SparseSpdSolver::SparseSpdSolver() : backend_(std::make_unique<Backend>()) {}
SparseSpdSolver::~SparseSpdSolver() = default;
SparseSpdSolver::SparseSpdSolver(SparseSpdSolver&&) noexcept = default;
SparseSpdSolver& SparseSpdSolver::operator=(SparseSpdSolver&&) noexcept = default;

void SparseSpdSolver::analyze_pattern(const SparseMatrix& a, const std::vector<int>& group_of_row, const std::vector<int>& trailing_rows) {
  cholmod_common* common = &backend_->common;
  size_ = static_cast<int>(a.rows());
  trailing_rows_ = trailing_rows;
  if (backend_->factor) cholmod_free_factor(&backend_->factor, common);
  cholmod_sparse view = view_lower(a);
  if ((!group_of_row.empty() || !trailing_rows.empty()) && size_ > 0) {
    std::vector<int> perm(size_);
    if (group_of_row.empty()) {
      if (!cholmod_metis(&view, nullptr, 0, 1, perm.data(), common)) throw NumericalError("solver: METIS ordering failed");
    } else {
      // The grouped ordering depends on the pattern and the groups alone: cached.
      const OrderingKey key = grouped_ordering_key(a, group_of_row);
      if (auto cached = cached_ordering(key, size_)) {
        perm = std::move(*cached);
      } else {
        perm = grouped_ordering(a, group_of_row, common);
        store_ordering(key, perm);
      }
    }
    if (!trailing_rows.empty()) {
      // Moving rows to the end keeps the relative order of the rest, so the fill among
      // them cannot grow; the trailing block itself becomes dense.
      std::vector<bool> is_trailing(size_, false);
      for (int row : trailing_rows) is_trailing[row] = true;
      perm.erase(std::remove_if(perm.begin(), perm.end(), [&](int row) { return is_trailing[row]; }), perm.end());
      perm.insert(perm.end(), trailing_rows.begin(), trailing_rows.end());
    }
    common->nmethods = 1;
    common->method[0].ordering = CHOLMOD_GIVEN;
    backend_->factor = cholmod_analyze_p(&view, perm.data(), nullptr, 0, common);
  } else {
    common->nmethods = 1;
    common->method[0].ordering = CHOLMOD_METIS;
    backend_->factor = cholmod_analyze(&view, common);
  }
  if (!backend_->factor || common->status < CHOLMOD_OK) throw NumericalError("solver: CHOLMOD could not analyse the stiffness pattern");
}

void SparseSpdSolver::factorize(const SparseMatrix& a) {
  cholmod_common* common = &backend_->common;
  cholmod_sparse view = view_lower(a);
  cholmod_factorize(&view, backend_->factor, common);
  if (common->status == CHOLMOD_NOT_POSDEF)
    throw NumericalError("solver: the stiffness matrix is not positive definite (singular or unsupported body, or inverted elements)");
  if (common->status < CHOLMOD_OK) throw NumericalError("solver: CHOLMOD factorisation failed (status " + std::to_string(common->status) + ")");
}

Eigen::MatrixXd SparseSpdSolver::trailing_inverse() const {
  const cholmod_factor* l = backend_->factor;
  const int m = static_cast<int>(trailing_rows_.size()), first = size_ - m;
  if (m == 0) return Eigen::MatrixXd();  // nothing condensed (LAPACK would reject lda = 0)
  if (!l || !l->is_super || l->minor < l->n) throw NumericalError("solver: no supernodal factorisation to condense");
  // The etree postorder may have moved rows; the trailing block is usable only if the last m
  // factor positions still hold exactly the trailing rows.
  const int* perm = static_cast<const int*>(l->Perm);
  std::vector<int> slot_of_row(size_, -1);
  for (int j = 0; j < m; ++j) slot_of_row[trailing_rows_[j]] = j;
  std::vector<int> slot_of_position(m);
  for (int p = first; p < size_; ++p) {
    slot_of_position[p - first] = slot_of_row[perm[p]];
    if (slot_of_position[p - first] < 0) throw NumericalError("solver: the factor ordering did not keep the condensed rows last");
  }
  // Supernode s holds columns super[s]..super[s+1]-1 as a column-major block of nsrow rows
  // (row indices s[pi[s]..]) starting at x[px[s]].
  const int* super = static_cast<const int*>(l->super);
  const int* pi = static_cast<const int*>(l->pi);
  const int* px = static_cast<const int*>(l->px);
  const int* rows = static_cast<const int*>(l->s);
  const double* x = static_cast<const double*>(l->x);
  Eigen::MatrixXd lower = Eigen::MatrixXd::Zero(m, m);
  for (size_t sn = 0; sn < l->nsuper; ++sn) {
    if (super[sn + 1] <= first) continue;
    const int nsrow = pi[sn + 1] - pi[sn];
    for (int col = std::max(super[sn], first); col < super[sn + 1]; ++col)
      for (int r = 0; r < nsrow; ++r) {
        const int row = rows[pi[sn] + r];
        if (row >= col) lower(row - first, col - first) = x[px[sn] + r + (col - super[sn]) * nsrow];
      }
  }
  // S⁻¹ = L⁻ᵀ L⁻¹ in place on the lower triangle (2m³/3 flops in BLAS-3 kernels).
  int info = 0;
  const char uplo = 'L';
  dpotri_(&uplo, &m, lower.data(), &m, &info, 1);
  if (info != 0) throw NumericalError("solver: the condensed block is singular (LAPACK dpotri info " + std::to_string(info) + ")");
  Eigen::MatrixXd out(m, m);
  for (int b = 0; b < m; ++b)
    for (int a = 0; a < m; ++a) out(slot_of_position[a], slot_of_position[b]) = a >= b ? lower(a, b) : lower(b, a);
  return out;
}

Eigen::MatrixXd SparseSpdSolver::solve(const Eigen::MatrixXd& b) const {
  const OneBlasThread one_thread(b.cols() <= 8);
  cholmod_common* common = &backend_->common;
  cholmod_dense rhs{};
  rhs.nrow = static_cast<size_t>(b.rows());
  rhs.ncol = static_cast<size_t>(b.cols());
  rhs.nzmax = rhs.d = rhs.nrow;
  rhs.nzmax *= rhs.ncol;
  rhs.x = const_cast<double*>(b.data());
  rhs.xtype = CHOLMOD_REAL;
  rhs.dtype = CHOLMOD_DOUBLE;
  cholmod_dense* x = cholmod_solve(CHOLMOD_A, backend_->factor, &rhs, common);
  if (!x) throw NumericalError("solver: CHOLMOD solve failed");
  Eigen::MatrixXd out = Eigen::Map<Eigen::MatrixXd>(static_cast<double*>(x->x), b.rows(), b.cols());
  cholmod_free_dense(&x, common);
  if (!out.allFinite()) throw NumericalError("solver: the solution is not finite (ill-conditioned stiffness)");
  return out;
}

SparseMatrix lower_triangle(const SparseMatrix& a, const std::vector<int>& kept_index) {
  const int n = static_cast<int>(a.rows());
  const auto index = [&](int row) { return kept_index.empty() ? row : kept_index[row]; };
  std::vector<int> kept_cols;
  for (int col = 0; col < n; ++col)
    if (index(col) >= 0) kept_cols.push_back(col);
  const int m = static_cast<int>(kept_cols.size());
  SparseMatrix lower(m, m);
  int* outer = lower.outerIndexPtr();
  outer[0] = 0;
  for (int f = 0; f < m; ++f) {
    int count = 0;
    for (SparseMatrix::InnerIterator it(a, kept_cols[f]); it; ++it) count += index(it.row()) >= f;  // dropped rows are -1
    outer[f + 1] = outer[f] + count;
  }
  lower.resizeNonZeros(outer[m]);
  for (int f = 0; f < m; ++f) {
    int p = outer[f];
    for (SparseMatrix::InnerIterator it(a, kept_cols[f]); it; ++it)
      if (index(it.row()) >= f) {
        lower.innerIndexPtr()[p] = index(it.row());
        lower.valuePtr()[p++] = it.value();
      }
  }
  return lower;
}

void set_blas_threads(int threads) {
  if (const auto set = blas_thread_controls().set) set(threads < 1 ? 1 : threads);
}

}  // namespace cavsim
