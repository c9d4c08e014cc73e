#pragma once
// Small-strain isotropic elasticity on 4- and 10-node tetrahedra. DOF numbering: the
// displacement of node a along axis i is entry 3a + i of a 3·n_nodes vector (mm).
#include <Eigen/Core>

#include "layouts/layout.hpp"
#include "mesher/tet_mesh.hpp"
#include "sim/assembly.hpp"
#include "sim/sparse_solver.hpp"

namespace cavsim {

// Volumetric treatment of the element.
//  full: the standard displacement element (what CalculiX C3D4 / C3D10 compute);
//  mean: the volumetric strain replaced by its element mean (one condensed pressure per
//        element, a P2/P0 mixed element). Free of volumetric locking as ν → 0.5 on
//        10-node tets; on 4-node tets it is the same as full (which locks).
enum class Volumetric { full, mean };
Volumetric parse_volumetric(const std::string& name);  // "full" | "mean"

// Lamé constants (MPa) and bulk modulus.
struct ElasticConstants {
  double mu = 0, lambda = 0, kappa = 0;
};
ElasticConstants elastic_constants(const Material& material);

// Element stiffness (3·n_el × 3·n_el, N/mm) of tet t. Throws NumericalError on an
// element whose Jacobian is not positive at a quadrature point.
Eigen::MatrixXd element_stiffness(const TetMesh& mesh, int t, const ElasticConstants& c, Volumetric volumetric);

// Global stiffness K (3n × 3n, N/mm, both triangles stored), assembled in parallel.
SparseMatrix assemble_stiffness(const TetMesh& mesh, const Material& material, Volumetric volumetric);
// The same on a block pattern already built for the mesh (block_pattern(mesh)).
SparseMatrix assemble_stiffness(const TetMesh& mesh, const BlockPattern& pattern, const Material& material, Volumetric volumetric);

// Element-mean Cauchy stress (MPa) of every tet, rows xx, yy, zz, yz, xz, xy: 6 × n_tets.
using StressField = Eigen::Matrix<double, 6, Eigen::Dynamic>;
// The Voigt row of a symmetric 3 × 3 stress.
Eigen::Matrix<double, 6, 1> voigt(const Eigen::Matrix3d& stress);

// Small-strain stress field of displacement u (3n, mm) for the linear element.
StressField linear_element_stress(const TetMesh& mesh, const Material& material, Volumetric volumetric, const Eigen::VectorXd& u_mm);

}  // namespace cavsim
