#pragma once
// Detection of a collapsing cavity: the deformed wall of a cavity meeting itself. cavsim
// does not model self-contact; a state where a wall passes through another part of the
// same wall is not a solution of the model, and the analyses that find one stop there.
#include <Eigen/Core>

#include "mesher/tet_mesh.hpp"

namespace cavsim {

struct WallSelfContact {
  int cavity = -1;                       // index into mesh.cavities; -1: no wall meets itself
  Eigen::Vector3d at_mm = Eigen::Vector3d::Zero();  // a point where two wall facets cross (deformed frame)
};

// The first cavity whose wall, moved by u_mm (3n, mm), intersects itself. A quadratic wall
// triangle is checked as its four flat sub-triangles (corners and edge midpoints), so a
// fold thinner than one sub-triangle may be missed. Uses CGAL's exact predicates.
WallSelfContact find_wall_self_contact(const TetMesh& mesh, const Eigen::VectorXd& u_mm);

}  // namespace cavsim
