#include "sim/assembly.hpp"

#include <algorithm>
#include <exception>
#include <string>

#include "layouts/errors.hpp"

namespace cavsim {

BlockPattern block_pattern(const TetMesh& mesh) {
  const int n_el = mesh.nodes_per_tet(), n_nodes = mesh.node_count();
  BlockPattern p;
  p.neighbours.resize(n_nodes);
  for (int t = 0; t < mesh.tet_count(); ++t)
    for (int a = 0; a < n_el; ++a)
      for (int b = 0; b < n_el; ++b) p.neighbours[mesh.tets(b, t)].push_back(mesh.tets(a, t));
  p.col_start.assign(3 * n_nodes + 1, 0);
  for (int node = 0; node < n_nodes; ++node) {
    auto& list = p.neighbours[node];
    std::sort(list.begin(), list.end());
    list.erase(std::unique(list.begin(), list.end()), list.end());
    for (int j = 0; j < 3; ++j) p.col_start[3 * node + j + 1] = p.col_start[3 * node + j] + 3 * static_cast<int>(list.size());
  }
  // Assembly then adds each element block without searching the row lists.
  p.block_offsets.resize(static_cast<size_t>(n_el) * n_el * mesh.tet_count());
  for (int t = 0; t < mesh.tet_count(); ++t)
    for (int b = 0; b < n_el; ++b) {
      const auto& rows = p.neighbours[mesh.tets(b, t)];
      for (int a = 0; a < n_el; ++a)
        p.block_offsets[(static_cast<size_t>(t) * n_el + b) * n_el + a] =
            3 * static_cast<int>(std::lower_bound(rows.begin(), rows.end(), mesh.tets(a, t)) - rows.begin());
    }
  // Greedy colouring in tet order: the smallest group none of whose tets touches this one.
  std::vector<std::vector<int>> node_colors(n_nodes);
  std::vector<char> taken;
  for (int t = 0; t < mesh.tet_count(); ++t) {
    taken.assign(p.colors.size() + 1, 0);
    for (int a = 0; a < n_el; ++a)
      for (int c : node_colors[mesh.tets(a, t)]) taken[c] = 1;
    const int color = static_cast<int>(std::find(taken.begin(), taken.end(), 0) - taken.begin());
    if (color == static_cast<int>(p.colors.size())) p.colors.emplace_back();
    p.colors[color].push_back(t);
    for (int a = 0; a < n_el; ++a) node_colors[mesh.tets(a, t)].push_back(color);
  }
  return p;
}

namespace {
void shape_matrix(const BlockPattern& p, SparseMatrix& k) {
  const int n = static_cast<int>(p.col_start.size()) - 1;
  if (k.rows() == n && k.nonZeros() == p.col_start.back()) return;  // already has the pattern
  k.resize(n, n);
  k.resizeNonZeros(p.col_start.back());
  std::copy(p.col_start.begin(), p.col_start.end(), k.outerIndexPtr());
  for (int node = 0; node < n / 3; ++node)
    for (int j = 0; j < 3; ++j) {
      int pos = p.col_start[3 * node + j];
      for (int row_node : p.neighbours[node])
        for (int i = 0; i < 3; ++i) k.innerIndexPtr()[pos++] = 3 * row_node + i;
    }
}
}  // namespace

void assemble(const TetMesh& mesh, const BlockPattern& pattern, const ElementKernel& kernel, SparseMatrix* matrix, Eigen::VectorXd* vector) {
  const int n_el = mesh.nodes_per_tet();
  if (matrix) {
    shape_matrix(pattern, *matrix);
    std::fill(matrix->valuePtr(), matrix->valuePtr() + matrix->nonZeros(), 0.0);
  }
  if (vector) vector->setZero(3 * mesh.node_count());
  double* values = matrix ? matrix->valuePtr() : nullptr;
  // An exception must not leave the parallel region: the one of the lowest tet is kept
  // (a message that does not depend on the threads' timing) and thrown after it.
  std::exception_ptr failure;
  int failed_tet = mesh.tet_count();
#pragma omp parallel
  {
    Eigen::MatrixXd ke(matrix ? 3 * n_el : 0, matrix ? 3 * n_el : 0);
    Eigen::VectorXd fe(vector ? 3 * n_el : 0);
    for (const std::vector<int>& group : pattern.colors) {
#pragma omp for schedule(dynamic, 64)
      for (size_t i = 0; i < group.size(); ++i) {
        const int t = group[i];
        try {
          kernel(t, ke, fe);
        } catch (...) {
#pragma omp critical
          if (t < failed_tet) failure = std::current_exception(), failed_tet = t;
          continue;
        }
        // No other tet of the group shares a node with t: the writes below are disjoint.
        for (int b = 0; b < n_el; ++b) {
          const int nb = mesh.tets(b, t);
          if (vector)
            for (int j = 0; j < 3; ++j) (*vector)[3 * nb + j] += fe[3 * b + j];
          if (!matrix) continue;
          const int* offsets = pattern.block_offsets.data() + (static_cast<size_t>(t) * n_el + b) * n_el;
          for (int a = 0; a < n_el; ++a) {
            const int offset = offsets[a];
            for (int j = 0; j < 3; ++j) {
              double* column = values + pattern.col_start[3 * nb + j] + offset;
              for (int i2 = 0; i2 < 3; ++i2) column[i2] += ke(3 * a + i2, 3 * b + j);
            }
          }
        }
      }
    }
  }
  if (!failure) return;
  try {
    std::rethrow_exception(failure);
  } catch (const NumericalError& e) {
    throw NumericalError(std::string("assembly: ") + e.what());
  }
}

}  // namespace cavsim
