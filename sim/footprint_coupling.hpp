#pragma once
// The weak (mortar) form of a rigid flat face pressed on the touch surface over a disk D
// that the mesh does not follow: the gap constraint ∫_D φ_i (u_z + δ) dA = 0 for the nodes i
// that lie mostly under the face, with the contact pressure p = Σ λ_i φ_i. The contact area
// is the exact disk; the rim is resolved to about an element, so forces carry an O(h/a)
// error (README: sweep accuracy) while volume per force is much less affected. Units: mm, mm².
#include <Eigen/Core>
#include <vector>

#include "layouts/layout.hpp"
#include "mesher/tet_mesh.hpp"

namespace cavsim {

struct FootprintCoupling {
  std::vector<int> multiplier_nodes;  // R: nodes carrying a pressure unknown
  std::vector<int> surface_nodes;     // J: every touch node whose shape function overlaps D
  Eigen::MatrixXd coupling_mm2;       // |R| × |J|: ∫_D φ_i φ_j dA
  Eigen::VectorXd gap_mm2;            // |R|: ∫_D φ_i dA
  double area_mm2 = 0;                // area of D on the touch surface
};

// Integrates over the disk of radius_mm at center_mm (cut triangles by recursive
// subdivision to 1/32 of their size). Nodes on the fixed bottom are left out. A node carries
// a pressure unknown when at least half of its weight ∫φ_i² over its support lies in D.
FootprintCoupling footprint_coupling(const TetMesh& mesh, const Vec2& center_mm, double radius_mm);

// Nodal z forces on the surface nodes J (N per mm of depth; negative: pressing down) that
// press them to the punch face in the weak sense, given their compliance (|J| × |J|, mm/N,
// u_z response to z forces with everything else free): with f = Mᵀλ, M C Mᵀ λ = -gap.
// Throws NumericalError when the contact problem is singular.
Eigen::VectorXd weak_punch_forces(const FootprintCoupling& coupling, const Eigen::MatrixXd& surface_compliance_mm_per_N);

}  // namespace cavsim
