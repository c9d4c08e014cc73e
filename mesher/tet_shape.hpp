#pragma once
// Reference-tetrahedron shape functions of order 1 (4 nodes) and 2 (10 nodes), in the
// node order of TetMesh::tets. Reference coordinates ξ = (ξ1, ξ2, ξ3) with barycentric
// L0 = 1 - ξ1 - ξ2 - ξ3, L1 = ξ1, L2 = ξ2, L3 = ξ3.
#include <Eigen/Core>

#include "mesher/tet_mesh.hpp"

namespace cavsim {

// Shape function values N (n_nodes) at ξ.
Eigen::VectorXd tet_shape_values(int order, const Eigen::Vector3d& xi);

// Shape function gradients with respect to ξ: n_nodes × 3.
Eigen::MatrixXd tet_shape_gradients(int order, const Eigen::Vector3d& xi);

// Reference coordinates of the element's nodes: 3 × n_nodes.
Eigen::Matrix3Xd tet_reference_nodes(int order);

// A quadrature rule on the reference tetrahedron (weights sum to 1/6).
struct TetQuadrature {
  Eigen::Matrix3Xd points;
  Eigen::VectorXd weights;
};
// Rule exact for polynomials of the given degree (1 or 2; 2 is the 4-point rule).
TetQuadrature tet_quadrature(int degree);

}  // namespace cavsim
