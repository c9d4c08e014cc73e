#pragma once
// Parallel assembly of element matrices and vectors into global 3n-DOF arrays. DOF 3a + i
// is the displacement of node a along axis i.
#include <Eigen/Core>
#include <functional>
#include <vector>

#include "mesher/tet_mesh.hpp"
#include "sim/sparse_solver.hpp"

namespace cavsim {

// The block sparsity of a stiffness matrix on a mesh: a dense 3×3 block for every pair of
// nodes sharing a tet. Build once per mesh, reuse for every assembly.
struct BlockPattern {
  std::vector<std::vector<int>> neighbours;  // per node: sorted adjacent nodes, itself included
  std::vector<int> col_start;                // CSC column starts of the 3n × 3n matrix
  // Tets in groups that share no node. Assembly sums one group at a time, each tet of a
  // group in parallel without atomics: every entry is summed in the same order whatever
  // the thread count, so results are reproducible to the last bit.
  std::vector<std::vector<int>> colors;
  // Per tet t and node pair (a, b) of it, at N² t + N b + a (N nodes per tet): where the
  // rows of node a start in the columns of node b, relative to the column start.
  std::vector<int> block_offsets;
};
BlockPattern block_pattern(const TetMesh& mesh);

// Writes tet t's element matrix ke (3N × 3N) and/or element vector fe (3N), N = nodes per
// tet; a kernel may leave either untouched when the caller did not ask for it (ke.size()
// or fe.size() is 0 then). Throws NumericalError for an element it cannot evaluate.
using ElementKernel = std::function<void(int t, Eigen::Ref<Eigen::MatrixXd> ke, Eigen::Ref<Eigen::VectorXd> fe)>;

// Sums element contributions in parallel (group by group, deterministic): into *matrix (3n × 3n, pattern `pattern`, values
// overwritten) when matrix is not null, into *vector (3n, overwritten) when not null. A
// kernel's exception is rethrown after the loop, that of the lowest tet that threw
// (NumericalError with "assembly: " before its message).
void assemble(const TetMesh& mesh, const BlockPattern& pattern, const ElementKernel& kernel, SparseMatrix* matrix, Eigen::VectorXd* vector);

}  // namespace cavsim
