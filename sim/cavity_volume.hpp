#pragma once
// Cavity volumes by the divergence theorem over the (curved, for order 2) wall triangles.
// Sign convention: a volume change is positive when the cavity grows.
#include <Eigen/Core>
#include <Eigen/SparseCore>

#include "mesher/tet_mesh.hpp"

namespace cavsim {

// Enclosed volume (mm³ = µL) of a cavity wall with the nodes at x + u. u is a 3n vector
// (mm); pass an empty vector for the reference configuration.
double cavity_volume_mm3(const TetMesh& mesh, const SurfacePatch& wall, const Eigen::VectorXd& u_mm = {});

// The derivative a (3n) of the cavity volume with respect to nodal displacements at the
// configuration x + u (u empty: the reference): dV = a·du (mm³ per mm), a_a = ∫ N_a n dA
// with n pointing into the solid. The wall rule integrates these polynomials exactly, so a
// is the exact derivative of cavity_volume_mm3. At the reference it is also the nodal load
// vector of a unit pressure (1 MPa) in the cavity.
Eigen::VectorXd cavity_volume_gradient(const TetMesh& mesh, const SurfacePatch& wall, const Eigen::VectorXd& u_mm = {});

// The Hessian H = ∂²V/∂u² (3n × 3n, mm³/mm², symmetric) at x + u. A pressure p in the
// cavity is a follower load p·a(u) whose stiffness is p·H: the tangent of the potential
// W(u) − p·V(u) is K(u) − p·H. Nonzero only between nodes of one wall triangle.
Eigen::SparseMatrix<double> cavity_volume_hessian(const TetMesh& mesh, const SurfacePatch& wall, const Eigen::VectorXd& u_mm = {});

}  // namespace cavsim
