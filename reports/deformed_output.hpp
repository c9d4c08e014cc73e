#pragma once
// The deformed mesh with its fields, for ParaView (.vtu) and gmsh (.msh).
#include <Eigen/Core>
#include <string>

#include "mesher/tet_mesh.hpp"
#include "sim/elasticity.hpp"

namespace cavsim {

// Von Mises equivalent stress (MPa) of each column of a stress field: n_tets.
Eigen::VectorXd von_mises(const StressField& stress_MPa);

// Writes the mesh with nodes at x + u (mm), the point field "displacement_mm" (3 per node)
// and the cell fields "stress_MPa" (Cauchy, element mean), "von_mises_MPa" and
// "smallest_node_J" (smallest_node_jacobians: not positive where an element folds). The format
// follows the extension: .vtu (VTK XML, ASCII) or .msh (gmsh 2.2 ASCII with node and
// element data views). Atomic; throws InputError naming the path for another extension,
// NumericalError when a field (displacement, stress or von Mises) is not finite.
void write_deformed_mesh(const std::string& path, const TetMesh& mesh, const Eigen::VectorXd& u_mm, const StressField& stress_MPa);

}  // namespace cavsim
